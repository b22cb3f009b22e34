"""`gazemimic robot`: perception -> ONNX -> head commands, every step (the runtime image's entry point)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from gazemimic.stages.options import POSITIVE, number, setting_number

HELP = "run the gaze model on a robot: perception -> ONNX -> NAO head yaw, every step"

# flags that default to an environment variable when it is set (the runtime image's
# ENTRYPOINT ["gazemimic", "robot"] then runs with no arguments; flags given still win)
ROBOT_ENV_DEFAULTS = {
    "--model": "MODEL",
    "--perception": "PERCEPTION",
    "--robot": "NAO_URL",
    "--bind": "BIND",
    "--status-file": "STATUS_FILE",
    "--log": "LOG_FILE",
    "--log-max-mb": "LOG_MAX_MB",
}


def _env_option(p: argparse.ArgumentParser, flag: str, *, help: str, required: bool = False, type=None) -> None:
    """A flag whose default is its environment variable (ROBOT_ENV_DEFAULTS), required only when that is unset
    (argparse checks a default from the environment with `type` as it checks the flag's own value)."""
    var = ROBOT_ENV_DEFAULTS[flag]
    value = os.environ.get(var) or None
    kw = {} if type is None else {"type": type}
    p.add_argument(flag, default=value, required=required and value is None, help=f"{help} [env {var}]", **kw)


def add_arguments(p: argparse.ArgumentParser) -> None:
    _env_option(p, "--model", required=True, help="model.onnx with its model.json card beside it (sha256 checked)")
    _env_option(
        p,
        "--perception",
        required=True,
        help="replay: (the model card's scenario), replay:SCENARIO.yaml (that scenario's timeline), "
        "udp://127.0.0.1:5005 (Kinect bridge, schema v1) or ros2:[KEY=VALUE,...] (ROS4HRI: a ROS 2 node; docs/ros2.md)",
    )
    _env_option(
        p,
        "--robot",
        required=True,
        help="sim (in process), nao://HOST[:PORT] (a NAO over libqi, port 9559) "
        "or ros2:[KEY=VALUE,...] (the head joint to naoqi_driver or a ros2_control controller; docs/ros2.md)",
    )
    p.add_argument(
        "--hz", type=setting_number("runtime.hz"), help="decisions per second (default: params runtime.hz, 10)"
    )
    p.add_argument(
        "--duration",
        type=number(float, high=1e7, **POSITIVE),
        help="stop after this many seconds of loop time (default: the replay's length, or until SIGTERM / Ctrl-C)",
    )
    p.add_argument(
        "--top-k",
        type=number(int, low=1, high=64),
        default=1,
        help="k > 1: of the k most probable classes, turn to the one "
        "nearest the head's heading (default: %(default)s, the most probable)",
    )
    p.add_argument(
        "--aim",
        choices=("entity", "class"),
        help="entity: the head goes to the attended entity's live direction (a model with attention, the pointer); "
        "class: to the predicted class's centre (default: params runtime.aim, entity)",
    )
    _env_option(p, "--log", help="JSON lines, one per step: features, probabilities, class, yaw, latencies")
    _env_option(
        p,
        "--log-max-mb",
        type=number(float, low=0.001, high=1e6),
        help="a --log that reaches this size (MB) is kept as <log>.1 and begun anew, and so is one already there at "
        "start (default: no limit)",
    )
    p.add_argument(
        "--max-speed",
        type=setting_number("runtime.max_speed_deg_s"),
        help="head speed limit, deg/s (default: params runtime.max_speed_deg_s)",
    )
    _env_option(p, "--bind", help="address the UDP listener binds (default: 127.0.0.1)")
    _env_option(
        p,
        "--status-file",
        help="JSON status of the last step, for a HEALTHCHECK (python -m gazemimic.runtime.health PATH)",
    )
    p.add_argument(
        "--speed",
        type=number(float, high=1000.0, **POSITIVE),
        default=1.0,
        help="replay only: run this many times faster than real time",
    )
    p.add_argument(
        "--ros-args",
        nargs=argparse.REMAINDER,
        default=[],
        metavar="ARG",
        help="last: the ROS 2 node's own arguments (ros2: with transport=rclpy), e.g. --ros-args --params-file "
        "gazemimic.yaml -p robot.limit:=90.0 -r __node:=head_gaze",
    )


def _path(value: str | None) -> Path | None:
    return Path(value) if value else None


def run(args: argparse.Namespace) -> int:
    from gazemimic.runtime.app import RobotOptions, run_robot  # numpy, onnxruntime, qi: never the training stack

    return run_robot(
        RobotOptions(
            model=Path(args.model),
            perception=args.perception,
            robot=args.robot,
            params_path=_path(args.params),
            hz=args.hz,
            duration_s=args.duration,
            top_k=args.top_k,
            aim=args.aim,
            log_path=_path(args.log),
            log_max_mb=args.log_max_mb,
            max_speed_deg_s=args.max_speed,
            bind=args.bind,
            status_path=_path(args.status_file),
            speed=args.speed,
            ros_args=tuple(a for a in args.ros_args if a != "--"),
        )
    )
