"""Which of pyproject's extras go into the runtime image (`gazemimic package --extras`, the Dockerfile's
EXTRAS build arg): `runtime` always (libqi, onnxruntime), `ros2` for the ROS 2 variant (Cyclone DDS:
`gazemimic robot --perception ros2: --robot ros2:`, docs/ros2.md).

The other extras never go in: `pipeline` (torch, Lightning, MLflow), the DVC remotes, `kinect` (the
Windows PC beside the Kinect) and `dev`. A variant other than the default gets its own tag and archive
name (`<prefix>:<version>-<scenario>-ros2`, `<scenario>-ros2.oci.tar`), so that it never overwrites
the default image. Standard library only: `gazemimic package`'s argument parsing imports it.
"""

from __future__ import annotations

from collections.abc import Iterable

from gazemimic.errors import GazemimicError

IMAGE_EXTRAS = ("runtime", "ros2")  # pyproject's runtime-side extras, in the order they are written
DEFAULT_EXTRAS = ("runtime",)
LABEL_EXTRAS = "io.gazemimic.extras"  # the Dockerfile's label of the EXTRAS build arg


def parse_extras(value: str | Iterable[str]) -> tuple[str, ...]:
    """`runtime,ros2` (or a sequence of names) -> the extras in IMAGE_EXTRAS order; GazemimicError with
    one line for an empty name, an unknown or repeated one, or a list without `runtime`."""
    text = value if isinstance(value, str) else ",".join(value)
    names = [name.strip() for name in text.split(",")]
    if not text.strip() or any(not name for name in names):
        raise GazemimicError(f"{text!r}: expected a comma list of extras without empty names, e.g. runtime,ros2")
    unknown = [name for name in names if name not in IMAGE_EXTRAS]
    if unknown:
        raise GazemimicError(
            f"{text!r}: {', '.join(unknown)}: not {'an extra' if len(unknown) == 1 else 'extras'} of "
            f"the runtime image (its extras: {', '.join(IMAGE_EXTRAS)}; runtime required)"
        )
    twice = sorted({name for name in names if names.count(name) > 1})
    if twice:
        raise GazemimicError(f"{text!r}: {', '.join(twice)} given twice")
    if "runtime" not in names:
        raise GazemimicError(
            f"{text!r}: runtime is required (the robot runtime itself: onnxruntime, libqi), e.g. runtime,ros2"
        )
    return tuple(name for name in IMAGE_EXTRAS if name in names)


def extras_arg(extras: Iterable[str]) -> str:
    """The EXTRAS build arg and the io.gazemimic.extras label: `runtime,ros2`."""
    return ",".join(extras)


def variant_suffix(extras: Iterable[str]) -> str:
    """'' for the default image, else `-` + the extras beyond it (`-ros2`): tag and archive name."""
    extra = [name for name in extras if name not in DEFAULT_EXTRAS]
    return "".join(f"-{name}" for name in extra)
