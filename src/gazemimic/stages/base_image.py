"""`gazemimic base-image`: the local Debian base image (debootstrap bookworm, python3)."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "make the local Debian base image (debootstrap bookworm, python3) and import it"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, help="folder for its root filesystem tarball and base-image.json")
    p.add_argument("--ref", help="image name (default: localhost/gazemimic-base:bookworm)")
    p.add_argument("--mirror", help="Debian mirror (default: this machine's apt mirror, else deb.debian.org)")
    p.add_argument("--rebuild", action="store_true", help="debootstrap again even when the image or tarball exists")


def run(args: argparse.Namespace) -> None:
    from gazemimic.packaging.base_image import LOCAL_BASE, make_base_image
    from gazemimic.packaging.builders import find_builder

    make_base_image(
        find_builder(), Path(args.out), ref=args.ref or LOCAL_BASE, mirror=args.mirror, rebuild=args.rebuild
    )
