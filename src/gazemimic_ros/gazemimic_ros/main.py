"""`ros2 run gazemimic_ros gazemimic_node --model MODEL.onnx [gazemimic robot options] [--ros-args ...]`:
`gazemimic robot` with the perception and the robot as one rclpy lifecycle node (transport=rclpy), its
settings from ROS parameters (`--ros-args --params-file`, as the launch file passes them)."""

from __future__ import annotations

import sys

NODE_DEFAULTS = (("--perception", "ros2:transport=rclpy"), ("--robot", "ros2:transport=rclpy"))


def robot_argv(argv: list[str]) -> list[str]:
    """`gazemimic robot`'s arguments: the node's defaults for --perception and --robot where not given
    (before --ros-args, which takes the rest)."""
    ours = argv[: argv.index("--ros-args")] if "--ros-args" in argv else argv
    given = {a.split("=", 1)[0] for a in ours}
    extra = [x for flag, value in NODE_DEFAULTS if flag not in given for x in (flag, value)]
    return ["robot", *ours, *extra, *argv[len(ours) :]]


def main(argv: list[str] | None = None) -> int:
    from gazemimic.cli import main as gazemimic

    return gazemimic(robot_argv(sys.argv[1:] if argv is None else list(argv)))


if __name__ == "__main__":
    sys.exit(main())
