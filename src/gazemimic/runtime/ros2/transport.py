"""What the `ros2:` source and robot need from a ROS 2 middleware, and the two that provide it.

* `rclpy` (`transport=rclpy`, the default where rclpy imports): one rclpy lifecycle node per process,
  named `gazemimic` (`ros2 node list`), from a ROS installation (`source /opt/ros/<distro>/setup.bash`)
  or the ros-* wheels. Its settings are ROS parameters (`ros2 param`, `--ros-args -p` or
  `--params-file`), and deactivating it stops the head commands (`ros2 lifecycle set`). `node.py`.
* `cyclonedds` (`transport=cyclonedds`, the default where rclpy is not there): Cyclone DDS's Python
  binding speaking rmw's wire format (`dds.py`, `types.py`). Kept for installs without ROS: pip
  has wheels of rclpy but none of hri_msgs, tf2_msgs or naoqi_bridge_msgs, so a pip-only install and
  the runtime image have no ROS node to run; the endpoints then show as `_CREATED_BY_BARE_DDS_APP_`.

Both carry the same source and robot (`source.py`, `robot.py`): a reader's `take`, a writer's `write`,
the message classes by their ROS names (`messages`), the other endpoints' types on a topic, the
parameters and the lifecycle's active flag. The messages are built with keyword fields only, which
both kinds of class take.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from typing import Any, Protocol

from gazemimic.errors import GazemimicError


class Reader(Protocol):
    def take(self, n: int) -> list: ...

    def close(self) -> None: ...


class Writer(Protocol):
    def write(self, msg: Any) -> None: ...

    def subscribers(self) -> int: ...

    def flush(self, timeout_s: float) -> None: ...

    def close(self) -> None: ...


class Transport(Protocol):
    name: str

    @property
    def messages(self) -> Any: ...  # the message classes by their ROS names (IdsList, TFMessage, JointState, ...)

    def reader(self, topic: str, kind: type, depth: int, *, latched: bool = False, cached: bool = True) -> Reader: ...

    def writer(self, topic: str, kind: type, depth: int = 10) -> Writer: ...

    def type_name(self, kind: type) -> str: ...

    def now(self) -> float: ...  # ROS time, s: what header stamps are compared with and written in

    def endpoint_types(self, topic: str) -> set[str]: ...

    def parameters(
        self, prefix: str, values: dict[str, Any], live: set[str], on_change: Callable[[dict[str, str]], str | None]
    ) -> dict[str, str]: ...

    def active(self) -> bool: ...

    def on_activate(self, callback: Callable[[], None]) -> None: ...

    def on_shutdown(self, callback: Callable[[], None]) -> None: ...

    def release(self) -> None: ...


def resolve(kind: str) -> str:
    """`transport=` (checked by the spec's parser) -> the one to use: auto takes rclpy where it imports,
    else Cyclone DDS."""
    if kind != "auto":
        return kind
    return "rclpy" if importlib.util.find_spec("rclpy") is not None else "cyclonedds"


def acquire(
    kind: str, domain: int, config: str, ros_args: tuple[str, ...] = (), flag: str = "--perception"
) -> Transport:
    """The process's transport of `kind` (auto resolved) on `domain`, shared by the source and the robot
    (each `release`s its own); `flag`: whose spec asks, for the error line."""
    either = "a ROS 2 installation's rclpy (source its setup.bash) or Cyclone DDS (pip install 'gazemimic[ros2]')"
    if resolve(kind) == "rclpy":
        try:
            from gazemimic.runtime.ros2 import node
        except ImportError as exc:
            raise GazemimicError(f"{flag} ros2: needs rclpy and hri_msgs ({exc}; transport={kind}): {either}") from None
        return node.acquire(domain, ros_args)
    if ros_args:
        raise GazemimicError("--ros-args: only a ROS 2 node takes them (transport=rclpy), not bare Cyclone DDS")
    try:
        from gazemimic.runtime.ros2 import dds, types  # noqa: F401 - types: the IDL structs, cyclonedds's too
    except ImportError as exc:
        raise GazemimicError(f"{flag} ros2: needs Cyclone DDS ({exc}; transport={kind}): {either}") from None
    return dds.CycloneTransport(domain, config)
