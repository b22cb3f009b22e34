"""The `package` stage: the robot runtime image with one exported model.

    gazemimic package --scenario scenario2 --model lstm --out models/image

1. the model: `package.model: champion` (the default) takes the version the registry's `champion`
   alias points at (models/registry.json, written by `gazemimic register`): the local
   models/<scenario>/<model>/ when its sha256 is the champion's, else `pull-model` from MLflow; a model
   name (`lstm`, `transformer`, `pointer`) takes models/<scenario>/<model>/ as it is. Without registry.json but with
   MLFLOW_TRACKING_URI set (CI), the champion is pulled from that registry. The card's sha256 is checked.
2. the builder: docker (daemon answering), else podman, else buildah (`builders.find_builder`).
3. the base: `package.base_image` (`base_image.resolve_base_image`; auto = python:3.11-slim when a
   registry answers, else the local Debian base, made once).
4. a build context of its own (Dockerfile, .dockerignore, pyproject.toml, constraints.txt, the runtime's
   code, model/): nothing else of the working tree goes in. The code is the import closure of what the
   image runs (`IMAGE_MODULES`, `gazemimic.imports`), and README.md is a short text of its own (the
   wheel's metadata needs one): so a README or training edit changes neither the image nor the dvc
   stage's deps, which list exactly these files.
5. build, tagged `<package.tag_prefix>:<version>-<scenario>`, with the host's CA bundle and pip index
   settings as build secrets (`pip_build_settings`), never as layers or build args;
6. `<out>/<scenario>.oci.tar` (OCI image layout) and `<out>/image.json` (tag, digest, size, builder,
   base image, model, sha256s, git commit, lineage, extras); the builder's output goes to `<out>/build.log`.

`--extras` (default `runtime`; `extras.py`) picks the pyproject extras the image installs, the
Dockerfile's EXTRAS build arg and its `io.gazemimic.extras` label: `runtime,ros2` is the ROS 2 variant
(Cyclone DDS), tagged `<prefix>:<version>-<scenario>-ros2` and saved as `<scenario>-ros2.oci.tar`, so
that it never overwrites the default image; an out folder whose image.json is of another variant is
refused before anything is built (the dvc stage's models/image/ holds the default one; the variant
goes to e.g. build/image-ros2/, which git ignores).

Lineage labels (`image_labels`), beside the Dockerfile's `org.opencontainers.image.revision` (the
commit the image was built from): `io.gazemimic.registry.model` / `.version` / `.run_id` (the
registered version packaged and its run: from models/registry.json, or the pull's record; also for a
model named by folder when registry.json has its sha256) and `io.gazemimic.training.run_id` /
`.git_commit` (the final-fit run that made the weights and the commit it ran at: the model card's).
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import re
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from gazemimic import tracking
from gazemimic.artifacts import CARD, ONNX, REGISTRY, write_json
from gazemimic.config import POOLED, Params
from gazemimic.errors import GazemimicError
from gazemimic.imports import image_sources
from gazemimic.packaging.base_image import resolve_base_image
from gazemimic.packaging.builders import (
    Builder,
    BuildSpec,
    Runner,
    check,
    find_builder,
    last_line,
    oci_archive_info,
    run,
    store_lock,
    stream,
)
from gazemimic.packaging.extras import DEFAULT_EXTRAS, extras_arg, parse_extras, variant_suffix

if TYPE_CHECKING:
    from gazemimic.runtime.card import ModelCard

log = logging.getLogger("gazemimic.package")

COPIED_FILES = ("Dockerfile", ".dockerignore", "pyproject.toml", "constraints.txt")
CONTEXT_FILES = (*COPIED_FILES, "README.md")  # README.md is written (IMAGE_README), not copied
IMAGE_README = """# gazemimic runtime

The robot side of gazemimic: `gazemimic robot` (perception -> ONNX gaze model -> head commands) and its
health check, with one exported model. Built by `gazemimic package`; the project's README says the rest.
"""
MAX_IMAGE_MB = 400
HEALTH_LABEL = "io.gazemimic.healthcheck"  # the Dockerfile's label holding the HEALTHCHECK command
PROXY_VARS = ("HTTP_PROXY", "HTTPS_PROXY", "NO_PROXY", "http_proxy", "https_proxy", "no_proxy")
# pip settings that say how to reach an index; everything else (constraints, local paths) stays home
PIP_NETWORK_KEYS = ("index-url", "extra-index-url", "find-links", "trusted-host", "proxy", "timeout", "retries")
PIP_SECTIONS = ("global", "install", "wheel", "download", ":env:")
CA_ENV_VARS = ("PIP_CERT", "REQUESTS_CA_BUNDLE", "SSL_CERT_FILE", "CURL_CA_BUNDLE")
LOCAL_CA_DIR = Path("/usr/local/share/ca-certificates")
SYSTEM_BUNDLE = Path("/etc/ssl/certs/ca-certificates.crt")
SECRET_CA, SECRET_PIP = "ca_bundle", "pip_conf"


# --- the model ---------------------------------------------------------------------------------------


LABEL_REGISTERED_MODEL = "io.gazemimic.registry.model"
LABEL_VERSION = "io.gazemimic.registry.version"
LABEL_VERSION_RUN = "io.gazemimic.registry.run_id"
LABEL_TRAINING_RUN = "io.gazemimic.training.run_id"
LABEL_TRAINING_COMMIT = "io.gazemimic.training.git_commit"


@dataclass(frozen=True)
class ModelChoice:
    onnx: Path
    card: ModelCard
    source: str  # for image.json: where it came from
    registry_version: str | None = None
    # the registered version it is: {registered_model, version, run_id} (empty: not known to be one)
    registry: dict = field(default_factory=dict)


def _verified(
    onnx: Path, scenario: str, source: str, version: str | None = None, registry: dict | None = None
) -> ModelChoice:
    from gazemimic.runtime.card import verified_card

    card = verified_card(onnx)
    if scenario == POOLED:  # laid out for the room it serves: its card names that room, and several studies
        if card.model != "pointer" or card.targeted_to != card.scenario:
            raise GazemimicError(f"{onnx}: not a pooled pointer's card ({card.model}, laid out for {card.scenario})")
    elif card.scenario != scenario:
        raise GazemimicError(f"{onnx}: its card is of scenario '{card.scenario}', not '{scenario}'")
    registry = {k: str(v) for k, v in (registry or {}).items() if k in ("registered_model", "version", "run_id") and v}
    return ModelChoice(onnx, card, source, version or registry.get("version"), registry)


def _registered_as(models_dir: Path, scenario: str, onnx_sha256: str) -> dict:
    """The registry.json entry of the version with this sha256 ({registered_model, version, run_id}), or {}."""
    try:
        sc = json.loads((Path(models_dir) / REGISTRY).read_text(encoding="utf-8"))["scenarios"][scenario]
        for entry in sc.get("versions") or []:
            if entry.get("onnx_sha256") == onnx_sha256 and entry.get("version"):
                return {**entry, "registered_model": sc.get("registered_model", "")}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        pass
    return {}


def _pulled(onnx: Path) -> dict:
    """What `pull_model` recorded beside the model it fetched (pulled.json: registered_model, version, run_id)."""
    try:
        return json.loads(onnx.with_name("pulled.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}


def image_labels(choice: ModelChoice) -> dict[str, str]:
    """The image's lineage labels: the registered version and its run, the training run and its commit
    (each only when known)."""
    card = choice.card
    labels = {
        LABEL_REGISTERED_MODEL: choice.registry.get("registered_model", ""),
        LABEL_VERSION: choice.registry.get("version", ""),
        LABEL_VERSION_RUN: choice.registry.get("run_id", ""),
        LABEL_TRAINING_RUN: getattr(card, "training_run_id", "") or "",
        LABEL_TRAINING_COMMIT: getattr(card, "git_commit", "") or "",
    }
    return {k: v for k, v in labels.items() if v}


def champion_entry(registry: dict, scenario: str, where: object = "models/registry.json") -> dict:
    """{version, model?, onnx?, onnx_sha256?} of the scenario's champion in registry.json."""
    sc = (registry.get("scenarios") or {}).get(scenario)
    if not sc:
        raise GazemimicError(f"{where}: no scenario '{scenario}' registered (run gazemimic register)")
    version = (sc.get("aliases") or {}).get("champion")
    if not version:
        raise GazemimicError(f"{where}: scenario '{scenario}' has no champion yet")
    for entry in sc.get("versions") or []:
        if str(entry.get("version")) == str(version):
            return {**entry, "version": str(version), "registered_model": sc.get("registered_model", "")}
    return {"version": str(version), "registered_model": sc.get("registered_model", "")}


def select_model(
    models_dir: Path, scenario: str, model: str, work_dir: Path, pull: Callable[[str, str, Path], Path] | None = None
) -> ModelChoice:
    """The model to package; its card's sha256 is checked (GazemimicError, one line, otherwise)."""
    models_dir = Path(models_dir)
    if model != "champion":
        onnx = models_dir / scenario / model / ONNX
        if not onnx.exists():
            raise GazemimicError(f"{onnx}: not found (run gazemimic export for {scenario}/{model})")
        from gazemimic.runtime.card import sha256_file

        return _verified(
            onnx, scenario, str(onnx.parent), registry=_registered_as(models_dir, scenario, sha256_file(onnx))
        )
    if pull is None:
        from gazemimic.export.pull import pull_model  # imports MLflow only when it is called

        pull = pull_model
    reg_path = models_dir / REGISTRY
    if not reg_path.exists() and os.environ.get("MLFLOW_TRACKING_URI"):  # e.g. CI: the registry itself
        onnx = pull(scenario, "champion", Path(work_dir) / "champion")
        pulled = _pulled(onnx)
        return _verified(onnx, scenario, "champion (pulled from the MLflow registry)", registry=pulled)
    if not reg_path.exists():
        raise GazemimicError(
            f"{reg_path}: not found: run gazemimic register first, or set package.model (or --model) "
            f"to a model name (lstm, transformer, pointer) to package {models_dir / scenario}/<model>/"
        )
    try:
        registry = json.loads(reg_path.read_text(encoding="utf-8"))
    except ValueError as exc:
        raise GazemimicError(f"{reg_path}: unreadable: {exc}") from None
    entry = champion_entry(registry, scenario, reg_path)
    version = entry["version"]
    local = Path(entry["onnx"]) if entry.get("onnx") else None
    if local is not None and not local.is_absolute() and not local.exists():
        local = models_dir.parent / local
    if local is not None and local.exists() and entry.get("onnx_sha256"):
        from gazemimic.runtime.card import sha256_file

        if sha256_file(local) == entry["onnx_sha256"]:
            return _verified(local, scenario, f"champion v{version} ({local.parent})", version, registry=entry)
    onnx = pull(scenario, "champion", Path(work_dir) / "champion")
    return _verified(
        onnx,
        scenario,
        f"champion v{version} (pulled from the MLflow registry)",
        version,
        registry={**entry, **_pulled(onnx)},
    )


# --- pip and CA settings for the build -------------------------------------------------------------------


def parse_pip_config(text: str) -> dict[str, str]:
    """`pip config list` output -> {key: value}; environment entries win over files, as in pip."""
    ranked: dict[str, tuple[int, str]] = {}
    for line in text.splitlines():
        m = re.match(r"^(.+?)\.([A-Za-z0-9_-]+)='(.*)'$", line.strip())
        if not m:
            continue
        section, key, value = m.groups()
        if section not in PIP_SECTIONS:
            continue
        key = "timeout" if key == "default-timeout" else key
        rank = 2 if section == ":env:" else 1
        if key not in ranked or rank >= ranked[key][0]:
            ranked[key] = (rank, value)
    return {k: v for k, (_, v) in ranked.items()}


def _remote(value: str) -> list[str]:
    return [v for v in value.split() if v.startswith(("http://", "https://"))]


def pip_conf_for_build(settings: Mapping[str, str]) -> tuple[str, list[str]]:
    """(pip.conf text, the keys kept) with only the network settings that make sense in a build:
    index URLs and find-links over http(s), trusted hosts, proxy, timeout, retries. Local paths
    (file:// indexes, constraint files, the host's cert path) are left out; the CA bundle goes in as
    its own secret."""
    lines, kept = [], []
    for key in PIP_NETWORK_KEYS:
        if key not in settings:
            continue
        value = settings[key]
        if key in ("index-url", "extra-index-url", "find-links"):
            urls = _remote(value)
            if not urls:
                continue
            value = " ".join(urls) if key != "index-url" else urls[0]
        lines.append(f"{key} = {value}")
        kept.append(key)
    return ("[global]\n" + "\n".join(lines) + "\n") if lines else "", kept


def host_ca_bundle(
    settings: Mapping[str, str],
    env: Mapping[str, str] | None = None,
    local_ca_dir: Path = LOCAL_CA_DIR,
    system_bundle: Path = SYSTEM_BUNDLE,
) -> Path | None:
    """The CA bundle pip uses here when it is not the default one: pip's `cert`, else the usual
    environment variables, else the system bundle when extra CAs were added to it (update-ca-certificates
    from /usr/local/share/ca-certificates). None: nothing extra to trust."""
    env = os.environ if env is None else env
    for candidate in (settings.get("cert"), *(env.get(v) for v in CA_ENV_VARS)):
        if candidate and Path(candidate).is_file():
            return Path(candidate)
    if local_ca_dir.is_dir() and any(local_ca_dir.rglob("*.crt")) and system_bundle.is_file():
        return system_bundle
    return None


def pip_build_settings(python: str = sys.executable, runner: Runner = run) -> dict[str, str]:
    rc, out, _ = runner([python, "-m", "pip", "config", "list"], 60)
    return parse_pip_config(out) if rc == 0 else {}


# --- the build -------------------------------------------------------------------------------------


def source_root(explicit: Path | None = None) -> Path:
    """Where Dockerfile, pyproject.toml and src/ are: explicit, the working directory, or the source
    tree this package was installed from (editable install)."""
    for candidate in (explicit, Path.cwd(), Path(__file__).resolve().parents[3]):
        if (
            candidate is not None
            and (Path(candidate) / "Dockerfile").is_file()
            and (Path(candidate) / "src" / "gazemimic").is_dir()
        ):
            return Path(candidate)
    raise GazemimicError(
        "no Dockerfile with src/gazemimic beside it here or in the source tree: run from the repository root"
    )


def stage_context(root: Path, model: Path, dest: Path) -> Path:
    """A build context of its own: the files the Dockerfile copies, and the model as model/."""
    dest.mkdir(parents=True, exist_ok=True)
    for name in COPIED_FILES:
        src = root / name
        if not src.is_file():
            if name == ".dockerignore":
                continue
            raise GazemimicError(f"{src}: not found (the Dockerfile needs it)")
        shutil.copy2(src, dest / name)
    (dest / "README.md").write_text(IMAGE_README, encoding="utf-8")
    for path in image_sources(root / "src"):
        target = dest / path.relative_to(root)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(path, target)
    (dest / "model").mkdir()
    shutil.copy2(model, dest / "model" / ONNX)
    shutil.copy2(model.with_name(CARD), dest / "model" / CARD)
    return dest


def image_tag(prefix: str, version: str, scenario: str, extras: Sequence[str] = DEFAULT_EXTRAS) -> str:
    """`<prefix>:<version>-<scenario>`, with `-ros2` (`variant_suffix`) for a variant beyond the default."""
    tag = re.sub(r"[^A-Za-z0-9_.-]", "-", f"{version}-{scenario}")[: 128 - len(variant_suffix(extras))]
    return f"{prefix}:{tag}{variant_suffix(extras)}"


def archive_name(scenario: str, extras: Sequence[str] = DEFAULT_EXTRAS) -> str:
    return f"{scenario}{variant_suffix(extras)}.oci.tar"


def check_out_dir(out_dir: Path, extras: Sequence[str]) -> None:
    """Refuse an out folder whose image.json describes another variant (its image.json would be
    overwritten: models/image/ is the dvc stage's, of the default image)."""
    try:
        previous = json.loads((Path(out_dir) / "image.json").read_text(encoding="utf-8"))
        theirs = parse_extras(previous.get("extras") or DEFAULT_EXTRAS)
    except (OSError, ValueError, AttributeError, GazemimicError):
        return
    if theirs != tuple(extras):
        ours = extras_arg(extras)
        raise GazemimicError(
            f"{out_dir}: its image.json is of the {extras_arg(theirs)} image, not {ours}: give the "
            f"{ours} image an out folder of its own (e.g. --out build/image{variant_suffix(extras)})"
        )


def build_args(
    *,
    base_image: str,
    card,
    version: str,
    commit: str,
    env: Mapping[str, str] | None = None,
    builder: Builder | None = None,
    extras: Sequence[str] = DEFAULT_EXTRAS,
) -> dict[str, str]:
    args = {
        "BASE_IMAGE": base_image,
        "MODEL_DIR": "model",
        "MODEL_SHA256": card.onnx_sha256,
        "SCENARIO": card.scenario,
        "MODEL_NAME": card.model,
        "VERSION": version,
        "GIT_COMMIT": commit,
        "EXTRAS": extras_arg(extras),
    }
    env = os.environ if env is None else env
    if builder is not None and builder.name == "docker":  # podman/buildah pass the host's proxy variables themselves
        args.update({v: env[v] for v in PROXY_VARS if env.get(v)})
    return args


def prune_dangling(builder: Builder, runner: Runner = run) -> int:
    """Best effort: how many dangling images of our builds were removed (a failure only warns, the
    image is built and saved by then)."""
    removed = 0
    for argv in builder.prune_cmds():
        rc, out, err = runner(argv, 300)
        if rc != 0:
            log.warning("could not prune old gazemimic images (%s): %s", " ".join(argv), last_line(err or out))
            continue
        removed += sum(1 for line in out.splitlines() if re.fullmatch(r"(sha256:)?[0-9a-f]{12,64}", line.strip()))
    return removed


def run_package(
    params: Params,
    out_dir: Path,
    *,
    scenario: str | None = None,
    model: str | None = None,
    models_dir: Path = Path("models"),
    base_image: str | None = None,
    base_dir: Path = Path("build/base"),
    tag_prefix: str | None = None,
    source: Path | None = None,
    builder: Builder | None = None,
    extras: str | Sequence[str] = DEFAULT_EXTRAS,
    runner: Runner = run,
    echo: Callable[[str], None] = print,
) -> dict:
    """Build, save and describe the runtime image (with `extras`, e.g. "runtime,ros2"); returns image.json's content."""
    from gazemimic import __version__

    pkg = params.package
    scenario = scenario or pkg.scenario
    model = model or pkg.model
    extras = parse_extras(extras)
    out_dir = Path(out_dir)
    check_out_dir(out_dir, extras)
    out_dir.mkdir(parents=True, exist_ok=True)
    root = source_root(source)
    t0 = time.monotonic()
    # the builder's store takes one build at a time, from the base image to the prune (builders.store_lock)
    with contextlib.ExitStack() as turn:
        with tempfile.TemporaryDirectory(prefix="gazemimic-package-") as tmp_name:
            tmp = Path(tmp_name)
            choice = select_model(models_dir, scenario, model, tmp)
            card = choice.card
            echo(
                f"package: {scenario}/{card.model} from {choice.source}, sha256 {card.onnx_sha256[:12]}, extras "
                f"{extras_arg(extras)}"
            )
            echo(
                "package: lineage labels "
                + (", ".join(f"{k}={v}" for k, v in image_labels(choice).items()) or "none known")
            )
            builder = builder or find_builder(runner=runner)
            echo(f"package: builder {builder.name}")
            turn.enter_context(store_lock(builder, echo))
            base, how = resolve_base_image(
                base_image or pkg.base_image, builder, Path(base_dir), runner=runner, echo=echo
            )
            echo(f"package: base image {base} ({how})")

            context = stage_context(root, choice.onnx, tmp / "context")
            settings = pip_build_settings(runner=runner)
            conf_text, pip_keys = pip_conf_for_build(settings)
            ca = host_ca_bundle(settings)
            secrets_dir = tmp / "secrets"
            secrets_dir.mkdir(mode=0o700)
            pip_conf = secrets_dir / "pip.conf"
            pip_conf.write_text(conf_text)
            empty = secrets_dir / "empty"
            empty.write_text("")
            commit = tracking.commit_sha(tracking.git_commit(root))  # the image's revision label: a commit, not a state
            tag = image_tag(tag_prefix or pkg.tag_prefix, __version__, scenario, extras)
            labels = image_labels(choice)
            spec = BuildSpec(
                context=context,
                tag=tag,
                build_args=build_args(
                    base_image=base, card=card, version=__version__, commit=commit, builder=builder, extras=extras
                ),
                secrets={SECRET_CA: ca or empty, SECRET_PIP: pip_conf},
                network=os.environ.get("GAZEMIMIC_BUILD_NETWORK") or None,
                labels=labels,
            )
            echo(
                f"package: building {tag} (CA bundle {'secret from ' + str(ca) if ca else 'none extra'}; pip settings "
                f"{', '.join(pip_keys) if pip_keys else 'pip defaults'}); output in {out_dir / 'build.log'}"
            )
            t_build = time.monotonic()
            rc = stream(builder.build_cmd(spec), out_dir / "build.log", builder.build_env())
            if rc != 0:
                tail = last_line((out_dir / "build.log").read_text(errors="replace"))
                raise GazemimicError(
                    f"{builder.name} build of {tag} failed (rc {rc}: {tail}); full log: {out_dir / 'build.log'}"
                )
            build_s = time.monotonic() - t_build

        archive = out_dir / archive_name(scenario, extras)
        part = archive.with_name(archive.name + ".part")
        part.unlink(missing_ok=True)
        check(builder.save_cmd(tag, part), f"{builder.name} save of {tag}", timeout=900, runner=runner)
        os.replace(part, archive)
        inspected = builder.parse_inspect(
            check(builder.inspect_cmd(tag), f"{builder.name} inspect of {tag}", timeout=120, runner=runner)
        )
        layout = oci_archive_info(archive)
        pruned = prune_dangling(builder, runner)
    size = inspected.get("size")
    if size is None:
        size = layout.get("layer_bytes")
    info = {
        "tag": tag,
        "digest": layout.get("manifest_digest", ""),  # of the OCI manifest in the archive
        "image_id": inspected.get("id", ""),
        "size_bytes": size,
        "size_mb": round(size / 1e6, 1) if size else None,
        "archive": str(archive),
        "archive_bytes": archive.stat().st_size,
        "builder": builder.name,
        "base_image": base,
        "base_image_choice": how,
        "scenario": scenario,
        "extras": extras_arg(extras),
        "model": card.model,
        # the rooms whose studies trained it, and the room it is laid out for (they differ for the pooled pointer)
        "trained_on": list(card.trained_on) or [card.scenario],
        "targeted_to": card.targeted_to or card.scenario,
        "model_source": choice.source,
        "registry_version": choice.registry_version,
        # image -> registered version (and its run) -> training run -> its commit (-> dvc.lock)
        "lineage": {
            "registered_model": choice.registry.get("registered_model"),
            "version": choice.registry.get("version"),
            "run_id": choice.registry.get("run_id"),
            "training_run_id": getattr(card, "training_run_id", "") or None,
            "training_git_commit": card.git_commit or None,
            "revision": commit or None,
        },
        "model_sha256": card.onnx_sha256,
        "version": __version__,
        "git_commit": commit,
        "user": inspected.get("user", ""),
        "healthcheck": inspected.get("healthcheck"),
        # podman and buildah write the archive's config as OCI, which has no HEALTHCHECK field
        "archive_healthcheck": layout.get("healthcheck"),
        "health_cmd_label": layout.get("labels", {}).get(HEALTH_LABEL),
        "labels": inspected.get("labels", {}),
        "ca_bundle_secret": str(ca) if ca else None,
        "pip_settings_passed": pip_keys,
        "pruned_dangling_images": pruned,
        "build_seconds": round(build_s, 1),
        "total_seconds": round(time.monotonic() - t0, 1),
    }
    write_json(out_dir / "image.json", info)
    echo(
        f"package: {tag} {info['size_mb']} MB ({builder.name}), digest {info['digest'][:19]}…, archive {archive} "
        f"({info['archive_bytes'] / 1e6:.0f} MB) in {info['total_seconds']:.0f} s"
    )
    if info["healthcheck"] and not info["archive_healthcheck"]:
        echo(
            f"package: the OCI archive keeps no HEALTHCHECK (OCI configs have no such field); after loading it, "
            f"run with --health-cmd '{info['health_cmd_label']}' (its {HEALTH_LABEL} label)"
        )
    if size and size / 1e6 > MAX_IMAGE_MB:
        log.warning("image %s is %.0f MB, over the %d MB target", tag, size / 1e6, MAX_IMAGE_MB)
    return info
