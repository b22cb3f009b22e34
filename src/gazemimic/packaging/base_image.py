"""The base image the runtime Dockerfile builds on.

`package.base_image: auto` (the default) takes `python:3.11-slim` when the builder already has it or
its registry answers, and otherwise a local Debian base, `localhost/gazemimic-base:bookworm`, made once
by `gazemimic base-image` and reused:

1. debootstrap --variant=minbase bookworm with python3, python3-venv, python3-pip and ca-certificates
   from this machine's Debian mirror (the only network it needs; no container registry);
2. the PEP 668 marker (EXTERNALLY-MANAGED) removed so that pip may install into it, apt lists, caches,
   docs, man pages and locales removed (about 160 MB);
3. packed as a tarball (`<out>/gazemimic-base-bookworm.tar`, kept: a second builder store imports it
   without debootstrap) and imported into the builder's image store.

Any other value of `package.base_image` is used as it is (the builder pulls it when it must).
debootstrap needs root.
"""

from __future__ import annotations

import logging
import os
import re
import shutil
import time
import urllib.error
import urllib.request
from collections.abc import Callable
from pathlib import Path
from typing import Any

from gazemimic.artifacts import write_json
from gazemimic.errors import GazemimicError
from gazemimic.packaging.builders import Builder, Runner, check, image_exists, last_line, run, stream

log = logging.getLogger("gazemimic.package")

DEFAULT_BASE = "python:3.11-slim"
LOCAL_BASE = "localhost/gazemimic-base:bookworm"
SUITE = "bookworm"
DEFAULT_MIRROR = "http://deb.debian.org/debian"
PACKAGES = ("python3", "python3-venv", "python3-pip", "ca-certificates")
PEP668_MARKER = "usr/lib/python3.11/EXTERNALLY-MANAGED"
TRIM = (
    "var/cache/apt",
    "var/lib/apt/lists",
    "usr/share/doc",
    "usr/share/man",
    "usr/share/info",
    "usr/share/locale",
    "var/log",
)
CHANGES = ('CMD ["python3"]', "ENV LANG=C.UTF-8")
REGISTRY_TIMEOUT_S = 5.0


def tarball_name(ref: str = LOCAL_BASE) -> str:
    name = ref.rsplit("/", 1)[-1].replace(":", "-")
    return f"{name}.tar"


def registry_host(ref: str) -> str:
    """The registry an image reference pulls from (docker.io for short names)."""
    first, sep, _ = ref.partition("/")
    if sep and ("." in first or ":" in first or first == "localhost"):
        return "registry-1.docker.io" if first in ("docker.io", "index.docker.io") else first
    return "registry-1.docker.io"


def is_local_ref(ref: str) -> bool:
    return ref.split("/", 1)[0] == "localhost"


def registry_answers(ref: str, timeout: float = REGISTRY_TIMEOUT_S) -> tuple[bool, str]:
    """(True, "") when the image's registry answers its /v2/ endpoint (any HTTP status: 401 is the
    usual answer), else (False, why)."""
    host = registry_host(ref)
    if host == "localhost":
        return False, "a localhost/ image is never pulled"
    url = f"https://{host}/v2/"
    try:
        with urllib.request.urlopen(url, timeout=timeout):
            return True, ""
    except urllib.error.HTTPError:
        return True, ""  # it answered
    except (urllib.error.URLError, OSError) as exc:
        reason = getattr(exc, "reason", exc)
        return False, f"{url}: {reason}"


def debian_mirror(sources_dir: Path = Path("/etc/apt")) -> str:
    """The host's Debian mirror (deb822 .sources or sources.list), else deb.debian.org."""
    candidates = []
    for path in (
        sorted((sources_dir / "sources.list.d").glob("*.sources")) if (sources_dir / "sources.list.d").is_dir() else []
    ):
        text = path.read_text(encoding="utf-8", errors="replace")
        for block in re.split(r"\n\s*\n", text):
            if re.search(rf"^Suites:.*\b{SUITE}\b", block, re.M) and not re.search(
                r"^Enabled:\s*no", block, re.M | re.I
            ):
                m = re.search(r"^URIs:\s*(\S+)", block, re.M)
                if m and "security" not in m.group(1):
                    candidates.append(m.group(1))
    lists = [sources_dir / "sources.list"]
    if (sources_dir / "sources.list.d").is_dir():
        lists += sorted((sources_dir / "sources.list.d").glob("*.list"))
    for path in lists:
        if path.is_file():
            for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
                m = re.match(rf"^deb\s+(?:\[[^\]]*\]\s+)?(\S+)\s+{SUITE}\s", line.strip() + " ")
                if m and "security" not in m.group(1):
                    candidates.append(m.group(1))
    return candidates[0].rstrip("/") if candidates else DEFAULT_MIRROR


def debootstrap_cmd(
    rootfs: Path, mirror: str = DEFAULT_MIRROR, suite: str = SUITE, packages: tuple[str, ...] = PACKAGES
) -> list[str]:
    return ["debootstrap", "--variant=minbase", f"--include={','.join(packages)}", suite, str(rootfs), mirror]


def trim_rootfs(rootfs: Path) -> None:
    """Drop the PEP 668 marker and what a runtime base never needs (apt can fetch lists again)."""
    (rootfs / PEP668_MARKER).unlink(missing_ok=True)
    for rel in TRIM:
        d = rootfs / rel
        if d.is_dir():
            for child in d.iterdir():
                if child.is_dir() and not child.is_symlink():
                    shutil.rmtree(child)
                else:
                    child.unlink()


def pack_rootfs(rootfs: Path, tar_path: Path) -> None:
    """rootfs as a tarball with numeric owners; /dev, /proc and /sys left empty (the runtime mounts them)."""
    part = tar_path.with_name(tar_path.name + ".part")
    argv = [
        "tar",
        "--numeric-owner",
        "--exclude=./dev/*",
        "--exclude=./proc/*",
        "--exclude=./sys/*",
        "-C",
        str(rootfs),
        "-cf",
        str(part),
        ".",
    ]
    rc, out, err = run(argv, 600)
    if rc != 0:
        part.unlink(missing_ok=True)
        raise GazemimicError(f"packing {rootfs} failed (rc {rc}: {last_line(err or out)})")
    os.replace(part, tar_path)


def make_rootfs(rootfs: Path, mirror: str, echo: Callable[[str], None]) -> None:
    if not shutil.which("debootstrap"):
        raise GazemimicError(
            "debootstrap is not installed (as root: apt-get install -y debootstrap); "
            f"or set package.base_image to an image the builder can pull, e.g. {DEFAULT_BASE}"
        )
    if hasattr(os, "geteuid") and os.geteuid() != 0:
        raise GazemimicError(
            "debootstrap needs root: run gazemimic base-image as root, "
            f"or set package.base_image to an image the builder can pull, e.g. {DEFAULT_BASE}"
        )
    if rootfs.exists():
        shutil.rmtree(rootfs)
    argv = debootstrap_cmd(rootfs, mirror)
    echo(f"base image: {' '.join(argv)}")
    log_path = rootfs.with_name("debootstrap.log")
    rc = stream(argv, log_path)
    if rc != 0:
        raise GazemimicError(
            f"debootstrap of {SUITE} from {mirror} failed (rc {rc}: "
            f"{last_line(log_path.read_text(errors='replace'))}); full log: {log_path}"
        )
    trim_rootfs(rootfs)


def make_base_image(
    builder: Builder,
    out_dir: Path,
    *,
    ref: str = LOCAL_BASE,
    mirror: str | None = None,
    rebuild: bool = False,
    runner: Runner = run,
    echo: Callable[[str], None] = print,
) -> dict:
    """Make (or reuse) the local Debian base `ref` in builder's store; returns its description, also
    written to out_dir/base-image.json.

    Reuse, unless rebuild: the image already in the store; else the tarball in out_dir; else debootstrap."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tar_path = out_dir / tarball_name(ref)
    info_path = out_dir / "base-image.json"
    if not rebuild and image_exists(builder, ref, runner):
        echo(f"base image: {ref} already in {builder.name}'s store: reused")
        return {"ref": ref, "made": False, "builder": builder.name}
    t0 = time.monotonic()
    mirror = mirror or debian_mirror()
    if rebuild or not tar_path.exists():
        rootfs = out_dir / "rootfs"
        make_rootfs(rootfs, mirror, echo)
        pack_rootfs(rootfs, tar_path)
        shutil.rmtree(rootfs)
    else:
        echo(f"base image: {tar_path} exists: imported without debootstrap")
    for argv in builder.import_cmds(tar_path, ref, CHANGES, work=f"gazemimic-base-import-{os.getpid()}"):
        check(argv, f"{builder.name} import of {tar_path}", timeout=600, runner=runner)
    info: dict[str, Any] = {
        "ref": ref,
        "made": True,
        "builder": builder.name,
        "suite": SUITE,
        "mirror": mirror,
        "packages": list(PACKAGES),
        "tarball": str(tar_path),
        "tarball_bytes": tar_path.stat().st_size,
        "seconds": round(time.monotonic() - t0, 1),
    }
    write_json(info_path, info)
    echo(
        f"base image: {ref} imported into {builder.name}'s store ({info['tarball_bytes'] / 1e6:.0f} MB, "
        f"{info['seconds']:.0f} s)"
    )
    return info


def resolve_base_image(
    setting: str,
    builder: Builder,
    base_dir: Path,
    *,
    runner: Runner = run,
    answers: Callable[[str], tuple[bool, str]] = registry_answers,
    echo: Callable[[str], None] = print,
) -> tuple[str, str]:
    """(image reference, how it was chosen) for package.base_image."""
    setting = (setting or "auto").strip()
    if setting == "auto":
        if image_exists(builder, DEFAULT_BASE, runner):
            return DEFAULT_BASE, f"auto: {DEFAULT_BASE} is in {builder.name}'s store"
        ok, why = answers(DEFAULT_BASE)
        if ok:
            return DEFAULT_BASE, f"auto: {registry_host(DEFAULT_BASE)} answers"
        echo(f"base image: no registry ({why}): the local Debian base {LOCAL_BASE}")
        make_base_image(builder, base_dir, ref=LOCAL_BASE, runner=runner, echo=echo)
        return LOCAL_BASE, f"auto: no registry ({why}); local Debian base"
    if is_local_ref(setting):
        if not image_exists(builder, setting, runner):
            if not setting.startswith("localhost/gazemimic-base:"):  # LOCAL_BASE or another tag of it
                raise GazemimicError(
                    f"package.base_image {setting}: not in {builder.name}'s store, and a localhost/ "
                    "image is never pulled"
                )
            make_base_image(builder, base_dir, ref=setting, runner=runner, echo=echo)
        return setting, "params"
    return setting, "params"
