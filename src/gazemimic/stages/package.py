"""`gazemimic package`: the robot runtime image with one exported model (params `package`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from gazemimic.errors import GazemimicError
from gazemimic.stages.options import params

HELP = "build the robot runtime image (docker, podman or buildah) with one exported model"


def _image_extras(text: str) -> tuple[str, ...]:
    from gazemimic.packaging.extras import parse_extras  # standard library only

    try:
        return parse_extras(text)
    except GazemimicError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


_image_extras.__name__ = "extras"  # argparse names the type in its messages


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", help="scenario whose model goes in (default: params package.scenario)")
    p.add_argument(
        "--model",
        help="champion (the registry's, models/registry.json) or a model folder, e.g. lstm "
        "(default: params package.model)",
    )
    p.add_argument(
        "--out",
        required=True,
        help="output folder: <scenario>.oci.tar (<scenario>-ros2.oci.tar for the ros2 variant), image.json, build.log",
    )
    p.add_argument(
        "--models", default="models", help="folder with registry.json and <scenario>/<model>/ (default: %(default)s)"
    )
    p.add_argument(
        "--base-image",
        help="base image (default: params package.base_image; auto: python:3.11-slim "
        "when a registry answers, else the local Debian base)",
    )
    p.add_argument(
        "--base-dir", default="build/base", help="where the local base's tarball is kept (default: %(default)s)"
    )
    p.add_argument("--tag-prefix", help="image name (default: params package.tag_prefix)")
    p.add_argument(
        "--extras",
        type=_image_extras,
        default="runtime",
        help="the pyproject extras the image installs, a comma list with runtime among them: runtime,ros2 "
        "is the ROS 2 variant (Cyclone DDS; docs/ros2.md), tagged <prefix>:<version>-<scenario>-ros2 "
        "(default: %(default)s)",
    )


def run(args: argparse.Namespace) -> None:
    from gazemimic.packaging.stage import run_package

    run_package(
        params(args),
        Path(args.out),
        scenario=args.scenario,
        model=args.model,
        models_dir=Path(args.models),
        base_image=args.base_image,
        base_dir=Path(args.base_dir),
        tag_prefix=args.tag_prefix,
        extras=args.extras,
    )
