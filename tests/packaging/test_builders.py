"""Builder detection and command construction, without any builder installed (fake `which` and runner)."""

from __future__ import annotations

import io
import json
import tarfile
from pathlib import Path

import pytest
from image_helpers import image_runner

from gazemimic.errors import GazemimicError
from gazemimic.packaging.builders import (
    Builder,
    BuildSpec,
    find_builder,
    last_line,
    oci_archive_info,
    probe,
)

ULIMITS = (("nofile", 20000), ("nproc", 32768))
SPEC = BuildSpec(
    context=Path("/ctx"),
    tag="gazemimic-runtime:0.1.0-scenario2",
    build_args={"BASE_IMAGE": "localhost/gazemimic-base:bookworm", "MODEL_SHA256": "ab" * 32},
    secrets={"ca_bundle": Path("/etc/ssl/certs/ca-certificates.crt"), "pip_conf": Path("/tmp/s/pip.conf")},
)


def fake_which(installed):
    return lambda name: f"/usr/bin/{name}" if name in installed else None


class FakeRunner:
    """Answers by the command's first words; records every call."""

    def __init__(self, answers):
        self.answers = answers
        self.calls = []

    def __call__(self, argv, timeout=None):
        self.calls.append(list(argv))
        for prefix, answer in self.answers.items():
            if " ".join(argv).startswith(prefix):
                return answer
        return 0, "", ""


def test_podman_build_command():
    b = Builder("podman", runtime="runc", ulimits=ULIMITS)
    argv = b.build_cmd(SPEC)
    assert argv[:4] == ["podman", "--runtime", "runc", "build"]
    assert argv[argv.index("--format") + 1] == "docker"  # keeps HEALTHCHECK
    assert "nofile=20000:20000" in argv and "nproc=32768:32768" in argv
    assert argv[argv.index("--file") + 1] == "/ctx/Dockerfile" and argv[-1] == "/ctx"
    assert "id=ca_bundle,src=/etc/ssl/certs/ca-certificates.crt" in argv
    assert "id=pip_conf,src=/tmp/s/pip.conf" in argv
    assert "BASE_IMAGE=localhost/gazemimic-base:bookworm" in argv
    assert "--network" not in argv
    assert b.build_env() == {}


def test_buildah_build_command_takes_the_runtime_per_command_and_a_storage_driver():
    b = Builder("buildah", storage_driver="vfs", runtime="runc", ulimits=ULIMITS)
    argv = b.build_cmd(BuildSpec(context=Path("/ctx"), tag="t:1", network="host"))
    assert argv[:4] == ["buildah", "--storage-driver", "vfs", "build"]
    assert argv[argv.index("--runtime") + 1] == "runc"
    assert argv[argv.index("--network") + 1] == "host"
    assert b.save_cmd("t:1", Path("/o/x.oci.tar")) == [
        "buildah",
        "--storage-driver",
        "vfs",
        "push",
        "t:1",
        "oci-archive:/o/x.oci.tar:t:1",
    ]
    assert b.inspect_cmd("t:1")[-4:] == ["inspect", "--type", "image", "t:1"]


def test_docker_build_uses_buildkit_and_no_podman_options():
    b = Builder("docker")
    argv = b.build_cmd(SPEC)
    assert argv[:2] == ["docker", "build"]
    assert "--format" not in argv and "--ulimit" not in argv
    assert "id=ca_bundle,src=/etc/ssl/certs/ca-certificates.crt" in argv
    assert b.build_env() == {"DOCKER_BUILDKIT": "1"}
    assert b.save_cmd("t:1", Path("/o/x.tar")) == ["docker", "save", "--output", "/o/x.tar", "t:1"]


def test_save_inspect_import_and_run_commands():
    p = Builder("podman", ulimits=ULIMITS)
    assert p.save_cmd("t:1", Path("/o/a.tar")) == [
        "podman",
        "save",
        "--format",
        "oci-archive",
        "--output",
        "/o/a.tar",
        "t:1",
    ]
    assert p.exists_cmd("t:1") == ["podman", "image", "exists", "t:1"]
    assert p.import_cmds(Path("/b.tar"), "localhost/b:1", ['CMD ["python3"]']) == [
        ["podman", "import", "--change", 'CMD ["python3"]', "/b.tar", "localhost/b:1"]
    ]
    run = p.run_cmd("t:1", ["--duration", "5"], network="none", volumes=["/h:/out"], env={"NAO_URL": "sim"})
    assert run[:2] == ["podman", "run"] and "nofile=20000:20000" in run
    assert run[-3:] == ["t:1", "--duration", "5"] and run[run.index("--network") + 1] == "none"
    assert "NAO_URL=sim" in run and "/h:/out" in run and "--rm" in run
    assert p.healthcheck_cmd("c") == ["podman", "healthcheck", "run", "c"]
    with pytest.raises(GazemimicError):
        Builder("docker").healthcheck_cmd("c")
    cmds = Builder("buildah").import_cmds(
        Path("/b.tar"), "localhost/b:1", ['CMD ["python3"]', "ENV LANG=C.UTF-8"], work="w"
    )
    assert cmds[0] == ["buildah", "from", "--name", "w", "scratch"]
    assert ["buildah", "add", "w", "/b.tar", "/"] in cmds
    assert ["buildah", "config", "--env", "LANG=C.UTF-8", "w"] in cmds
    assert cmds[-1] == ["buildah", "commit", "--rm", "--format", "docker", "w", "localhost/b:1"]
    with pytest.raises(GazemimicError):
        Builder("buildah").run_cmd("t:1")


def test_docker_without_a_daemon_falls_through_to_podman():
    runner = FakeRunner(
        {
            "/usr/bin/docker version": (
                1,
                "",
                "Cannot connect to the Docker daemon at unix:///var/run/docker.sock. Is the docker daemon running?\n",
            )
        }
    )
    b = find_builder(which=fake_which({"docker", "podman", "runc"}), runner=runner, env={})
    assert b.name == "podman" and b.runtime == "runc"
    assert any(c[0].endswith("docker") for c in runner.calls)


def test_no_builder_is_one_line_naming_each_one_and_why():
    runner = FakeRunner(
        {
            "/usr/bin/docker": (1, "", "Cannot connect to the Docker daemon\n"),
            "/usr/bin/podman": (125, "", 'Error: kernel does not support overlay fs: "overlay" is not supported\n'),
        }
    )
    with pytest.raises(GazemimicError) as exc:
        find_builder(which=fake_which({"docker", "podman"}), runner=runner, env={})
    msg = str(exc.value)
    assert "\n" not in msg
    assert "docker: the daemon does not answer (Cannot connect to the Docker daemon)" in msg
    assert "podman: Error: kernel does not support overlay" in msg and "with vfs storage" in msg
    assert "buildah: not installed" in msg
    assert "apt-get install -y buildah podman runc debootstrap" in msg


def test_overlay_failure_retries_with_vfs():
    def runner(argv, timeout=None):
        return (0, "vfs\n", "") if "vfs" in argv else (125, "", "overlay: driver not supported")

    b, why = probe("podman", which=fake_which({"podman"}), runner=runner, env={})
    assert b is not None and b.storage_driver == "vfs" and why == ""


def test_forced_builder_and_overrides():
    runner = FakeRunner({})
    b = find_builder(
        which=fake_which({"docker", "podman", "buildah", "runc"}),
        runner=runner,
        env={"GAZEMIMIC_BUILDER": "buildah", "GAZEMIMIC_STORAGE_DRIVER": "overlay", "GAZEMIMIC_OCI_RUNTIME": "crun"},
    )
    assert (b.name, b.storage_driver, b.runtime) == ("buildah", "overlay", "crun")
    with pytest.raises(GazemimicError, match="GAZEMIMIC_BUILDER=kaniko"):
        find_builder(which=fake_which({"docker"}), runner=runner, env={"GAZEMIMIC_BUILDER": "kaniko"})
    ru = image_runner(b, which=fake_which({"podman"}))
    assert ru.name == "podman" and ru.storage_driver == "overlay"


def test_parse_inspect_of_each_builder():
    podman = json.dumps(
        [
            {
                "Id": "abc",
                "Size": 318_000_000,
                "Config": {"User": "10001:10001", "Labels": {"a": "1"}},
                "Healthcheck": {"Test": ["CMD-SHELL", "python -m gazemimic.runtime.health x"]},
            }
        ]
    )
    got = Builder("podman").parse_inspect(podman)
    assert got == {
        "id": "sha256:abc",
        "size": 318_000_000,
        "healthcheck": ["CMD-SHELL", "python -m gazemimic.runtime.health x"],
        "labels": {"a": "1"},
        "user": "10001:10001",
    }
    docker = json.dumps(
        [{"Id": "sha256:def", "Size": 5, "Config": {"User": "10001", "Healthcheck": {"Test": ["CMD", "x"]}}}]
    )
    assert Builder("docker").parse_inspect(docker)["healthcheck"] == ["CMD", "x"]
    buildah = json.dumps(
        {"FromImageID": "fff", "Docker": {"config": {"User": "10001", "Healthcheck": {"Test": ["CMD", "y"]}}}}
    )
    got = Builder("buildah").parse_inspect(buildah)
    assert got["id"] == "sha256:fff" and got["size"] is None and got["healthcheck"] == ["CMD", "y"]


def _blob(tar, data: bytes) -> str:
    import hashlib

    digest = hashlib.sha256(data).hexdigest()
    info = tarfile.TarInfo(f"blobs/sha256/{digest}")
    info.size = len(data)
    tar.addfile(info, io.BytesIO(data))
    return f"sha256:{digest}"


def test_oci_archive_info(tmp_path):
    path = tmp_path / "a.oci.tar"
    with tarfile.open(path, "w") as tar:
        config = _blob(
            tar, json.dumps({"config": {"Labels": {"a": "b"}, "Healthcheck": {"Test": ["CMD", "x"]}}}).encode()
        )
        manifest = json.dumps(
            {
                "schemaVersion": 2,
                "config": {"digest": config, "size": 2},
                "layers": [{"digest": "sha256:1", "size": 100}, {"digest": "sha256:2", "size": 23}],
            }
        ).encode()
        mdigest = _blob(tar, manifest)
        index = json.dumps(
            {
                "schemaVersion": 2,
                "manifests": [
                    {
                        "mediaType": "application/vnd.oci.image.manifest.v1+json",
                        "digest": mdigest,
                        "size": len(manifest),
                    }
                ],
            }
        ).encode()
        info = tarfile.TarInfo("index.json")
        info.size = len(index)
        tar.addfile(info, io.BytesIO(index))
    got = oci_archive_info(path)
    assert got["oci"] and got["manifest_digest"] == mdigest and got["config_digest"] == config
    assert got["layers"] == 2 and got["layer_bytes"] == 123
    assert got["labels"] == {"a": "b"} and got["healthcheck"] == ["CMD", "x"]
    legacy = tmp_path / "legacy.tar"
    with tarfile.open(legacy, "w") as tar:
        info = tarfile.TarInfo("manifest.json")
        info.size = 2
        tar.addfile(info, io.BytesIO(b"[]"))
    assert oci_archive_info(legacy) == {"oci": False}


def test_last_line():
    assert last_line("a\n\nError: b  \n\n") == "Error: b"
    assert last_line("") == "no output"
    assert len(last_line("x" * 500)) == 200


def test_pruning_touches_only_our_dangling_images():
    from gazemimic.packaging.stage import prune_dangling

    p = Builder("podman", storage_driver="overlay")
    assert p.prune_cmds() == [
        [
            "podman",
            "--storage-driver",
            "overlay",
            "image",
            "prune",
            "--force",
            "--filter",
            "label=io.gazemimic.build-stage",
        ],
        [
            "podman",
            "--storage-driver",
            "overlay",
            "image",
            "prune",
            "--force",
            "--filter",
            "label=org.opencontainers.image.title=gazemimic-runtime",
        ],
    ]
    assert Builder("docker").prune_cmds()[0][:4] == ["docker", "image", "prune", "--force"]
    assert Builder("buildah").prune_cmds() == [], "buildah cannot filter what it prunes: it prunes nothing"
    runner = FakeRunner(
        {
            "podman --storage-driver overlay image prune --force --filter label=io.gazemimic.build-stage": (
                0,
                "4f1c2d3e4f5a6b7c\n" + "a" * 64 + "\n",
                "",
            ),
            "podman --storage-driver overlay image prune --force --filter label=org": (
                125,
                "",
                "Error: image is in use by a container",
            ),
        }
    )
    assert prune_dangling(p, runner) == 2, "a failed prune only warns"


_WAITER = """
import sys
from pathlib import Path
from gazemimic.packaging.builders import Builder, store_lock
log = Path(sys.argv[1])
with store_lock(Builder("podman"), echo=lambda line: print(line, flush=True)):
    with log.open("a") as f:
        f.write("second entered\\n")
"""


def test_a_second_package_waits_for_the_image_store_and_says_whom_it_waits_for(tmp_path, monkeypatch):
    """Two `package` runs on one store take turns (builders.store_lock): the second enters only after the
    first has left, and says it is waiting, naming the first one's pid."""
    import os
    import subprocess
    import sys

    monkeypatch.setenv("GAZEMIMIC_CACHE", str(tmp_path / "cache"))
    from gazemimic.packaging.builders import store_lock

    log = tmp_path / "order.log"
    with store_lock(Builder("podman"), echo=print) as path:
        assert path == tmp_path / "cache" / "image-store-podman.lock"
        assert path.read_text().strip() == str(os.getpid())
        child = subprocess.Popen(
            [sys.executable, "-c", _WAITER, str(log)], stdout=subprocess.PIPE, text=True, env=dict(os.environ)
        )
        assert child.stdout is not None
        said = child.stdout.readline()  # the child's first line: it says so before it blocks, or it ends ("")
        assert "waiting for another image build in the podman store" in said and f"pid {os.getpid()}" in said
        assert not log.exists(), "the second run entered while the first held the store"
        log.write_text("first left\n")
    out, _ = child.communicate(timeout=60)
    assert child.returncode == 0, out
    assert log.read_text().splitlines() == ["first left", "second entered"]
    # the store is free again: a third run enters at once, and says nothing
    lines: list[str] = []
    with store_lock(Builder("podman"), echo=lines.append):
        pass
    assert lines == []
