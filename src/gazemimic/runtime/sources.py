"""The perception sources by their `--perception` spec: the one place that lists them.

`replay:` and `udp://` are `gazemimic.runtime.perception`'s; `ros2:` is `gazemimic.runtime.ros2.source`'s,
imported only for a ros2: spec (it needs rclpy, or the ros2 extra's Cyclone DDS: ros2/transport.py).
"""

from __future__ import annotations

from gazemimic.config import RuntimeParams
from gazemimic.data.scenario import Scenario
from gazemimic.errors import GazemimicError
from gazemimic.runtime.endpoints import parse_endpoint
from gazemimic.runtime.perception import LOOPBACK, ReplaySource, UdpSource


def listen_address(spec: str, bind: str | None) -> tuple[str, int]:
    """(address, port) the listener of `--perception udp://HOST:PORT` binds: loopback unless `bind`."""
    host, port = parse_endpoint(
        spec, "udp", option="--perception", example="udp://127.0.0.1:5005", default_host="127.0.0.1", any_port=True
    )
    if bind:
        return bind, port
    if host not in LOOPBACK:
        raise GazemimicError(
            f"--perception {spec}: the listener binds loopback only unless --bind names the "
            f"address to listen on (e.g. --bind {host} or --bind 0.0.0.0)"
        )
    return host if host in ("::1",) else "127.0.0.1", port


def open_perception(
    spec: str,
    scenario: Scenario,
    feature_names: list[str],
    params: RuntimeParams,
    bind: str | None = None,
    ros_args: tuple[str, ...] = (),
):
    if spec in ("replay", "replay:"):
        return ReplaySource(scenario, feature_names)
    if spec.startswith("replay:"):
        return ReplaySource(spec[len("replay:") :], feature_names)
    if spec.startswith("udp://"):
        host, port = listen_address(spec, bind)
        return UdpSource(host, port, scenario, params)
    if spec == "ros2" or spec.startswith("ros2:"):
        from gazemimic.runtime.ros2.source import Ros2Source  # its middleware is imported when it starts
        from gazemimic.runtime.ros2.spec import parse_perception

        return Ros2Source(parse_perception(spec), scenario, params, ros_args)
    raise GazemimicError(
        f"--perception {spec}: expected replay:, replay:SCENARIO.yaml, udp://HOST:PORT or ros2:[KEY=VALUE,...]"
    )
