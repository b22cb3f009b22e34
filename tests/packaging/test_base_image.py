"""The base image choice and the local Debian base's recipe, without a builder or debootstrap."""

from __future__ import annotations

from pathlib import Path

import pytest

from gazemimic.errors import GazemimicError
from gazemimic.packaging import base_image as bi
from gazemimic.packaging.builders import Builder


class Store:
    """A fake builder image store: `exists` answers from a set; imports are recorded."""

    def __init__(self, images=()):
        self.images = set(images)
        self.calls = []

    def __call__(self, argv, timeout=None):
        self.calls.append(list(argv))
        if argv[1:3] == ["image", "exists"]:
            return (0 if argv[3] in self.images else 1), "", ""
        if argv[1] == "import":
            self.images.add(argv[-1])
        return 0, "", ""


def test_registry_hosts():
    assert bi.registry_host("python:3.11-slim") == "registry-1.docker.io"
    assert bi.registry_host("docker.io/library/python:3.11-slim") == "registry-1.docker.io"
    assert bi.registry_host("ghcr.io/lab/base:1") == "ghcr.io"
    assert bi.registry_host("localhost:5000/x") == "localhost:5000"
    assert bi.registry_host("lab/python") == "registry-1.docker.io"
    assert bi.is_local_ref(bi.LOCAL_BASE) and not bi.is_local_ref("python:3.11-slim")
    assert bi.registry_answers("localhost/x:1")[0] is False


def test_debootstrap_recipe():
    argv = bi.debootstrap_cmd(Path("/b/rootfs"), "http://deb.debian.org/debian")
    assert argv == [
        "debootstrap",
        "--variant=minbase",
        "--include=python3,python3-venv,python3-pip,ca-certificates",
        "bookworm",
        "/b/rootfs",
        "http://deb.debian.org/debian",
    ]
    assert bi.tarball_name() == "gazemimic-base-bookworm.tar"


def test_trim_removes_the_pep668_marker_and_caches(tmp_path):
    root = tmp_path / "rootfs"
    marker = root / bi.PEP668_MARKER
    marker.parent.mkdir(parents=True)
    marker.write_text("externally managed")
    (root / "usr/lib/python3.11/os.py").write_text("")
    for rel in ("var/lib/apt/lists/deb_x", "usr/share/doc/python3/copyright", "var/cache/apt/pkgcache.bin"):
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text("x")
    bi.trim_rootfs(root)
    assert not marker.exists() and (root / "usr/lib/python3.11/os.py").exists()
    assert (root / "var/lib/apt/lists").is_dir() and not any((root / "var/lib/apt/lists").iterdir())
    assert not any((root / "usr/share/doc").iterdir())


def test_debian_mirror_from_apt_sources(tmp_path):
    apt = tmp_path / "apt"
    (apt / "sources.list.d").mkdir(parents=True)
    (apt / "sources.list.d" / "debian.sources").write_text(
        "Types: deb\nURIs: http://mirror.example/debian/\nSuites: bookworm bookworm-updates\nComponents: main\n\n"
        "Types: deb\nURIs: http://mirror.example/debian-security\nSuites: bookworm-security\nComponents: main\n"
    )
    assert bi.debian_mirror(apt) == "http://mirror.example/debian"
    other = tmp_path / "apt2"
    other.mkdir()
    (other / "sources.list").write_text("deb [arch=amd64] http://old.example/debian bookworm main\n")
    assert bi.debian_mirror(other) == "http://old.example/debian"
    assert bi.debian_mirror(tmp_path / "none") == bi.DEFAULT_MIRROR


def test_auto_prefers_python_slim_when_a_registry_answers(tmp_path):
    store = Store()
    ref, how = bi.resolve_base_image("auto", Builder("podman"), tmp_path, runner=store, answers=lambda r: (True, ""))
    assert ref == bi.DEFAULT_BASE and "answers" in how
    store = Store({bi.DEFAULT_BASE})
    ref, how = bi.resolve_base_image(
        "auto", Builder("podman"), tmp_path, runner=store, answers=lambda r: pytest.fail("no probe needed")
    )
    assert ref == bi.DEFAULT_BASE and "store" in how


def test_auto_offline_reuses_the_local_base(tmp_path):
    store = Store({bi.LOCAL_BASE})
    lines = []
    ref, how = bi.resolve_base_image(
        "auto", Builder("podman"), tmp_path, runner=store, answers=lambda r: (False, "no DNS"), echo=lines.append
    )
    assert ref == bi.LOCAL_BASE and "no registry (no DNS)" in how
    assert not any(c[1] == "import" for c in store.calls) and any("reused" in ln for ln in lines)


def test_offline_with_a_kept_tarball_imports_without_debootstrap(tmp_path):
    (tmp_path / bi.tarball_name()).write_bytes(b"tar")
    store = Store()
    ref, _ = bi.resolve_base_image(
        "auto", Builder("podman"), tmp_path, runner=store, answers=lambda r: (False, "offline"), echo=lambda s: None
    )
    assert ref == bi.LOCAL_BASE
    imports = [c for c in store.calls if c[1] == "import"]
    assert imports == [
        [
            "podman",
            "import",
            "--change",
            'CMD ["python3"]',
            "--change",
            "ENV LANG=C.UTF-8",
            str(tmp_path / bi.tarball_name()),
            bi.LOCAL_BASE,
        ]
    ]
    assert (tmp_path / "base-image.json").is_file()


def test_explicit_bases(tmp_path):
    store = Store()
    assert bi.resolve_base_image("python:3.12-slim", Builder("podman"), tmp_path, runner=store) == (
        "python:3.12-slim",
        "params",
    )
    with pytest.raises(GazemimicError, match="never pulled"):
        bi.resolve_base_image("localhost/other:1", Builder("podman"), tmp_path, runner=store)


def test_debootstrap_needs_the_tool_and_root(tmp_path, monkeypatch):
    import shutil

    monkeypatch.setattr(shutil, "which", lambda name: None)
    with pytest.raises(GazemimicError, match="debootstrap is not installed"):
        bi.make_rootfs(tmp_path / "rootfs", bi.DEFAULT_MIRROR, echo=lambda s: None)
