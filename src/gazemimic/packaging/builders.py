"""Image builders: find one that works here and spell out its commands.

The first of `docker` (only if its daemon answers), `podman`, `buildah` that works is used;
`GAZEMIMIC_BUILDER` names one to use instead. Every command is built by a pure method of `Builder`
(tested without any builder installed); `run()` is the one place that executes them.

podman and buildah run daemonless. Where the host needs it they get:

- `--runtime runc` when runc is installed (crun fails on kernels with hybrid cgroup v1/v2 mounts);
  `GAZEMIMIC_OCI_RUNTIME` overrides;
- the storage driver their own configuration picks (the kernel's overlay), or `vfs` when that fails;
  `GAZEMIMIC_STORAGE_DRIVER` overrides;
- `--ulimit nofile=N:N --ulimit nproc=M:M` capped at this process's hard limits (podman's defaults,
  1048576 and more, are refused where the host's limits are lower);
- `--format docker`: the OCI image config has no HEALTHCHECK, podman and buildah drop it otherwise.

    python -m gazemimic.packaging.builders    # prints the builder found, or why none works (rc 1)
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import sys
import tarfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

from gazemimic.errors import GazemimicError

ORDER = ("docker", "podman", "buildah")
INSTALL_HINT = (
    "install one: as root on Debian/Ubuntu `apt-get install -y buildah podman runc debootstrap`, "
    "or start the docker daemon"
)
NOFILE_MAX = 1_048_576
NPROC_MAX = 32_768
PROBE_TIMEOUT_S = 20

# (argv, timeout) -> (returncode, stdout, stderr); replaced in tests
Runner = Callable[[Sequence[str], float | None], tuple[int, str, str]]


def run(argv: Sequence[str], timeout: float | None = None) -> tuple[int, str, str]:
    try:
        proc = subprocess.run(list(argv), capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)
    except FileNotFoundError as exc:
        return 127, "", str(exc)
    except subprocess.TimeoutExpired:
        return 124, "", f"no answer in {timeout:g} s"
    return proc.returncode, proc.stdout, proc.stderr


def last_line(text: str, limit: int = 200) -> str:
    """The last non-empty line of a command's output, shortened: the reason, for one-line errors."""
    lines = [ln.strip() for ln in text.strip().splitlines() if ln.strip()]
    line = lines[-1] if lines else "no output"
    return line if len(line) <= limit else line[: limit - 1] + "…"


def host_ulimits() -> tuple[tuple[str, int], ...]:
    """nofile and nproc for containers: podman's defaults capped at this process's hard limits."""
    try:
        import resource
    except ImportError:  # not POSIX
        return ()
    out = []
    for name, rlimit, cap in (
        ("nofile", resource.RLIMIT_NOFILE, NOFILE_MAX),
        ("nproc", resource.RLIMIT_NPROC, NPROC_MAX),
    ):
        hard = resource.getrlimit(rlimit)[1]
        out.append((name, cap if hard == resource.RLIM_INFINITY else min(hard, cap)))
    return tuple(out)


@dataclass(frozen=True)
class BuildSpec:
    """Everything one `build` needs. Secrets are files mounted for RUN --mount=type=secret only."""

    context: Path
    tag: str
    dockerfile: Path | None = None  # default: context/Dockerfile
    build_args: Mapping[str, str] = field(default_factory=dict)
    secrets: Mapping[str, Path] = field(default_factory=dict)  # id -> file
    network: str | None = None  # e.g. "host"; None: the builder's default
    labels: Mapping[str, str] = field(default_factory=dict)  # extra labels of the image (--label), e.g. its lineage


@dataclass(frozen=True)
class Builder:
    name: str  # docker | podman | buildah
    exe: str = ""  # the executable (default: name)
    storage_driver: str | None = None
    runtime: str | None = None  # OCI runtime for podman/buildah (runc)
    ulimits: tuple[tuple[str, int], ...] = ()

    def __post_init__(self):
        if self.name not in ORDER:
            raise ValueError(f"unknown builder {self.name!r}")
        if not self.exe:
            object.__setattr__(self, "exe", self.name)

    # --- command construction (pure) ---------------------------------------------------------------

    def base(self) -> list[str]:
        """The executable with its global options."""
        argv = [self.exe]
        if self.name in ("podman", "buildah") and self.storage_driver:
            argv += ["--storage-driver", self.storage_driver]
        if self.name == "podman" and self.runtime:
            argv += ["--runtime", self.runtime]
        return argv

    def _ulimit_args(self) -> list[str]:
        if self.name == "docker":
            return []
        return [a for name, n in self.ulimits for a in ("--ulimit", f"{name}={n}:{n}")]

    def probe_cmd(self) -> list[str]:
        if self.name == "docker":
            return [*self.base(), "version", "--format", "{{.Server.Version}}"]
        if self.name == "podman":
            return [*self.base(), "info", "--format", "{{.Store.GraphDriverName}}"]
        return [*self.base(), "info"]

    def build_cmd(self, spec: BuildSpec) -> list[str]:
        dockerfile = spec.dockerfile or Path(spec.context) / "Dockerfile"
        if self.name == "docker":
            argv = [*self.base(), "build"]
        else:
            argv = [*self.base(), "build", "--format", "docker", *self._ulimit_args()]
            if self.name == "buildah" and self.runtime:  # podman takes it as a global option (base)
                argv += ["--runtime", self.runtime]
        argv += ["--file", str(dockerfile), "--tag", spec.tag]
        if spec.network:
            argv += ["--network", spec.network]
        for key, value in spec.build_args.items():
            argv += ["--build-arg", f"{key}={value}"]
        for key, value in spec.labels.items():
            argv += ["--label", f"{key}={value}"]
        for sid, src in spec.secrets.items():
            argv += ["--secret", f"id={sid},src={src}"]
        argv.append(str(spec.context))
        return argv

    def build_env(self) -> dict[str, str]:
        """Environment additions for the build: docker needs BuildKit for RUN --mount=type=secret."""
        return {"DOCKER_BUILDKIT": "1"} if self.name == "docker" else {}

    def save_cmd(self, ref: str, archive: Path) -> list[str]:
        """Write an OCI archive of ref (docker >= 25 writes `docker save` in the OCI image layout)."""
        if self.name == "docker":
            return [*self.base(), "save", "--output", str(archive), ref]
        if self.name == "podman":
            return [*self.base(), "save", "--format", "oci-archive", "--output", str(archive), ref]
        return [*self.base(), "push", ref, f"oci-archive:{archive}:{ref}"]

    def inspect_cmd(self, ref: str) -> list[str]:
        if self.name == "buildah":
            return [*self.base(), "inspect", "--type", "image", ref]
        return [*self.base(), "image", "inspect", ref]

    def exists_cmd(self, ref: str) -> list[str]:
        if self.name == "podman":
            return [*self.base(), "image", "exists", ref]
        return self.inspect_cmd(ref)

    def remove_cmd(self, ref: str) -> list[str]:
        if self.name == "buildah":
            return [*self.base(), "rmi", "--force", ref]
        return [*self.base(), "image", "rm", "--force", ref]

    def prune_cmds(self) -> list[list[str]]:
        """Remove the dangling images our builds leave: the build stage's (label io.gazemimic.build-stage)
        and the runtime images a rebuild untagged. Only ours: docker and podman filter by label;
        buildah's `rmi --prune` cannot, so nothing is pruned there."""
        if self.name == "buildah":
            return []
        return [
            [*self.base(), "image", "prune", "--force", "--filter", f"label={label}"]
            for label in ("io.gazemimic.build-stage", "org.opencontainers.image.title=gazemimic-runtime")
        ]

    def import_cmds(
        self, tarball: Path, ref: str, changes: Sequence[str] = (), work: str = "gazemimic-base-import"
    ) -> list[list[str]]:
        """Commands that make image `ref` from a root filesystem tarball; `changes` are Dockerfile
        lines (CMD, ENV, LABEL), as `docker import --change` takes them. buildah works in a
        container named `work` (removed by its commit)."""
        if self.name in ("docker", "podman"):
            argv = [*self.base(), "import"]
            for change in changes:
                argv += ["--change", change]
            return [argv + [str(tarball), ref]]
        cmds = [[*self.base(), "from", "--name", work, "scratch"], [*self.base(), "add", work, str(tarball), "/"]]
        for change in changes:
            instr, _, rest = change.partition(" ")
            instr = instr.upper()
            if instr == "CMD":
                cmds.append([*self.base(), "config", "--cmd", rest, work])
            elif instr == "ENV":
                cmds.append([*self.base(), "config", "--env", rest, work])
            elif instr == "LABEL":
                cmds.append([*self.base(), "config", "--label", rest, work])
            else:
                raise ValueError(f"buildah import: unsupported change {change!r}")
        cmds.append([*self.base(), "commit", "--rm", "--format", "docker", work, ref])
        return cmds

    def run_cmd(
        self,
        ref: str,
        args: Sequence[str] = (),
        *,
        name: str | None = None,
        network: str | None = None,
        detach: bool = False,
        remove: bool = True,
        volumes: Sequence[str] = (),
        env: Mapping[str, str] | None = None,
        entrypoint: str | None = None,
        user: str | None = None,
        extra: Sequence[str] = (),
    ) -> list[str]:
        """`run` of an image (docker and podman; buildah runs no images, use podman beside it)."""
        if self.name == "buildah":
            raise GazemimicError("buildah runs no images: use podman (same storage) to run one")
        argv = [*self.base(), "run", *self._ulimit_args()]
        if remove:
            argv.append("--rm")
        if detach:
            argv.append("--detach")
        if name:
            argv += ["--name", name]
        if network:
            argv += ["--network", network]
        if user:
            argv += ["--user", user]
        if entrypoint is not None:
            argv += ["--entrypoint", entrypoint]
        for v in volumes:
            argv += ["--volume", v]
        for key, value in (env or {}).items():
            argv += ["--env", f"{key}={value}"]
        return [*argv, *extra, ref, *args]

    def exec_cmd(self, container: str, args: Sequence[str]) -> list[str]:
        return [*self.base(), "exec", container, *args]

    def healthcheck_cmd(self, container: str) -> list[str]:
        """podman runs the image's HEALTHCHECK on demand; docker only on its own schedule (use
        `inspect --format {{.State.Health.Status}}`)."""
        if self.name != "podman":
            raise GazemimicError(f"{self.name}: no on-demand healthcheck run (podman healthcheck run)")
        return [*self.base(), "healthcheck", "run", container]

    def stop_cmd(self, container: str) -> list[str]:
        return [*self.base(), "rm", "--force", container]

    # --- parsing ------------------------------------------------------------------------------------

    def parse_inspect(self, stdout: str) -> dict:
        """{id, size (bytes or None), healthcheck (list or None), labels, user} of `inspect_cmd` output."""
        data = json.loads(stdout)
        if isinstance(data, list):
            data = data[0] if data else {}
        if self.name == "buildah":
            docker = data.get("Docker") or {}
            cfg = docker.get("config") or {}
            return {
                "id": "sha256:" + data["FromImageID"] if data.get("FromImageID") else None,
                "size": None,
                "healthcheck": (cfg.get("Healthcheck") or {}).get("Test"),
                "labels": cfg.get("Labels") or {},
                "user": cfg.get("User", ""),
            }
        cfg = data.get("Config") or {}
        image_id = data.get("Id", "")
        health = data.get("Healthcheck") or cfg.get("Healthcheck") or {}  # podman: top level; docker: in Config
        return {
            "id": image_id if image_id.startswith("sha256:") else f"sha256:{image_id}",
            "size": data.get("Size"),
            "healthcheck": health.get("Test"),
            "labels": cfg.get("Labels") or data.get("Labels") or {},
            "user": cfg.get("User", ""),
        }


# --- detection ---------------------------------------------------------------------------------------


def _is_root() -> bool:
    return hasattr(os, "geteuid") and os.geteuid() == 0


def configured(
    name: str, which: Callable[[str], str | None] | None = None, env: Mapping[str, str] | None = None
) -> Builder:
    """The builder `name` with this host's runtime, storage driver and ulimits settings (not probed)."""
    which = which or shutil.which
    env = os.environ if env is None else env
    runtime = env.get("GAZEMIMIC_OCI_RUNTIME") or ("runc" if which("runc") else None)
    return Builder(
        name,
        exe=which(name) or name,
        storage_driver=env.get("GAZEMIMIC_STORAGE_DRIVER") or None,
        runtime=runtime if name != "docker" else None,
        ulimits=host_ulimits() if name != "docker" else (),
    )


def probe(
    name: str,
    *,
    which: Callable[[str], str | None] | None = None,
    runner: Runner = run,
    env: Mapping[str, str] | None = None,
) -> tuple[Builder | None, str]:
    """(the working builder, "") or (None, why it does not work)."""
    which = which or shutil.which
    if not which(name):
        return None, "not installed"
    builder = configured(name, which, env)
    rc, out, err = runner(builder.probe_cmd(), PROBE_TIMEOUT_S)
    if rc == 0:
        return builder, ""
    reason = last_line(err or out)
    if name == "docker":
        return None, f"the daemon does not answer ({reason})"
    if builder.storage_driver is None and ("overlay" in (err + out).lower() or "driver" in (err + out).lower()):
        vfs = replace(builder, storage_driver="vfs")
        rc2, out2, err2 = runner(vfs.probe_cmd(), PROBE_TIMEOUT_S)
        if rc2 == 0:
            return vfs, ""
        reason += f"; with vfs storage: {last_line(err2 or out2)}"
    if not _is_root():
        reason += " (not root: rootless podman/buildah need /etc/subuid and /etc/subgid entries)"
    return None, reason


def find_builder(
    order: Sequence[str] = ORDER,
    *,
    which: Callable[[str], str | None] | None = None,
    runner: Runner = run,
    env: Mapping[str, str] | None = None,
) -> Builder:
    """The first builder of `order` that works (GAZEMIMIC_BUILDER: that one only); else GazemimicError
    with one line naming each builder tried and why it failed."""
    env = os.environ if env is None else env
    forced = env.get("GAZEMIMIC_BUILDER")
    if forced:
        if forced not in ORDER:
            raise GazemimicError(f"GAZEMIMIC_BUILDER={forced}: expected one of {', '.join(ORDER)}")
        order = (forced,)
    reasons = []
    for name in order:
        builder, why = probe(name, which=which, runner=runner, env=env)
        if builder is not None:
            return builder
        reasons.append(f"{name}: {why}")
    raise GazemimicError(f"no image builder works here (tried {'; '.join(reasons)}): {INSTALL_HINT}")


# --- doing -----------------------------------------------------------------------------------------------


def check(argv: Sequence[str], what: str, *, timeout: float | None = None, runner: Runner = run) -> str:
    """Run argv; its stdout, or GazemimicError '<what> failed (<last line>): <command>'."""
    rc, out, err = runner(argv, timeout)
    if rc != 0:
        raise GazemimicError(f"{what} failed (rc {rc}: {last_line(err or out)}): {' '.join(argv[:3])} …")
    return out


def image_exists(builder: Builder, ref: str, runner: Runner = run) -> bool:
    return runner(builder.exists_cmd(ref), 60)[0] == 0


def cache_dir() -> Path:
    """This user's gazemimic cache (`GAZEMIMIC_CACHE`, else ~/.cache/gazemimic)."""
    return Path(os.environ.get("GAZEMIMIC_CACHE") or Path.home() / ".cache" / "gazemimic")


@contextlib.contextmanager
def store_lock(builder: Builder, echo: Callable[[str], None] = print) -> Iterator[Path]:
    """`with store_lock(builder):` one `package` at a time builds into this user's image store; a second
    one (another `dvc exp run` worker, a second terminal) waits its turn and says so. A build's stage
    images are dangling until it ends, and the prune after a build (`prune_cmds`) removes dangling
    images with our labels: side by side, one package's prune could remove the other's half-built
    stage images. The kernel's lock (flock, artifacts.FolderLock): a killed run releases it."""
    from gazemimic.artifacts import FolderLock

    path = cache_dir() / f"image-store-{builder.name}.lock"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GazemimicError(f"{path}: cannot lock the image store: {exc.strerror or exc}") from None

    def waiting(holder: str) -> None:
        echo(f"package: waiting for another image build in the {builder.name} store (pid {holder}, {path})")

    with FolderLock(path.parent, "package", name=path.name, waiting=waiting):
        yield path


def stream(
    argv: Sequence[str],
    log_path: Path,
    env_extra: Mapping[str, str] | None = None,
    echo: Callable[[str], None] | None = None,
) -> int:
    """Run argv with its output into log_path (and each line to echo); returns the exit code."""
    env = {**os.environ, **(env_extra or {})}
    log_path.parent.mkdir(parents=True, exist_ok=True)
    with log_path.open("w", encoding="utf-8") as log:
        log.write("$ " + " ".join(argv) + "\n")
        log.flush()
        try:
            proc = subprocess.Popen(
                list(argv),
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
                env=env,
                stdin=subprocess.DEVNULL,
                errors="replace",
            )
        except FileNotFoundError as exc:
            log.write(f"{exc}\n")
            return 127
        assert proc.stdout is not None
        for line in proc.stdout:
            log.write(line)
            if echo:
                echo(line.rstrip("\n"))
        return proc.wait()


def oci_archive_info(archive: Path) -> dict:
    """{manifest_digest, config_digest, layers, layer_bytes, labels, healthcheck, oci} of an OCI image-layout tarball
    (podman save --format oci-archive, buildah push oci-archive:, docker save >= 25)."""
    with tarfile.open(archive) as tar:
        names = set(tar.getnames())

        def read(name: str) -> bytes:
            for candidate in (name, f"./{name}"):
                if candidate in names:
                    member = tar.extractfile(candidate)
                    if member is not None:
                        return member.read()
            raise KeyError(name)

        try:
            index = json.loads(read("index.json"))
        except KeyError:
            return {"oci": False}
        desc = index["manifests"][0]
        for _ in range(3):  # an index may point at a nested index (docker save)
            blob = json.loads(read("blobs/" + desc["digest"].replace(":", "/")))
            if "manifests" in blob:
                desc = blob["manifests"][0]
                continue
            break
        layers = blob.get("layers", [])
        config_digest = blob.get("config", {}).get("digest", "")
        try:
            config = json.loads(read("blobs/" + config_digest.replace(":", "/"))).get("config") or {}
        except (KeyError, ValueError):
            config = {}
        return {
            "oci": True,
            "manifest_digest": desc["digest"],
            "manifest_media_type": desc.get("mediaType", ""),
            "config_digest": config_digest,
            "layers": len(layers),
            "layer_bytes": sum(int(layer.get("size", 0)) for layer in layers),
            "labels": config.get("Labels") or {},
            "healthcheck": (config.get("Healthcheck") or {}).get("Test"),
        }


def main(argv: list[str] | None = None) -> int:
    try:
        builder = find_builder()
    except GazemimicError as exc:
        print(exc, file=sys.stderr)
        return 1
    extras = [
        f"storage {builder.storage_driver}" if builder.storage_driver else "",
        f"runtime {builder.runtime}" if builder.runtime else "",
        " ".join(f"{n}={v}" for n, v in builder.ulimits),
    ]
    print(f"{builder.name} ({builder.exe}{'; ' if any(extras) else ''}{'; '.join(e for e in extras if e)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
