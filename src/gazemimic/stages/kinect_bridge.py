"""`gazemimic kinect-bridge`: Kinect v2 bodies and audio beam sent to the robot PC."""

from __future__ import annotations

import argparse

from gazemimic.stages.options import POSITIVE, number

HELP = "send Kinect v2 bodies and audio beam to the robot PC (Windows, pykinect2)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--send", required=True, metavar="URL", help="where to send, e.g. udp://ROBOT_PC:5005")
    p.add_argument(
        "--hz",
        type=number(float, high=1000.0, **POSITIVE),
        default=30.0,
        help="messages per second (default: %(default)s)",
    )


def run(args: argparse.Namespace) -> None:
    from gazemimic.runtime.kinect_bridge import send_loop

    send_loop(args.send, "kinect", hz=args.hz)
