"""Helpers of the packaging tests that run images (the pipeline builds and saves images, never runs one)."""

from __future__ import annotations

import shutil
from collections.abc import Callable

from gazemimic.errors import GazemimicError
from gazemimic.packaging.builders import Builder


def image_runner(builder: Builder, which: Callable[[str], str | None] | None = None) -> Builder:
    """A builder that can also run images: itself, or podman beside buildah (they share storage)."""
    which = which or shutil.which
    if builder.name != "buildah":
        return builder
    if not which("podman"):
        raise GazemimicError("buildah builds but runs no images: install podman to run them")
    return Builder(
        "podman",
        exe=which("podman") or "podman",
        storage_driver=builder.storage_driver,
        runtime=builder.runtime,
        ulimits=builder.ulimits,
    )
