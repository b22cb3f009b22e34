"""dvc.yaml follows params.yaml's `scenarios`, `studies` and `models`.

In a throwaway copy of the pipeline definition with other lists in params.yaml, every stage's deps
are made by a stage or exist, nothing names a scenario or model that params does not list, and the
aggregating stages (`results`, `register`) hang off exactly the per-model stages of params through
their folders of handoff files. Then the whole graph is run for real with a stand-in `gazemimic`
that writes each stage's outputs, to see DVC rerun the aggregating stages when, and only when, a
handoff changes.
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import subprocess
import sys
from itertools import product
from pathlib import Path, PurePosixPath

import pytest
import yaml

from gazemimic.cli import build_parser
from gazemimic.evaluation.report import scores_path
from gazemimic.export.register import manifest_path
from tests.conftest import with_models

REPO = Path(__file__).resolve().parents[1]
ALL_SCENARIOS = ("scenario1", "scenario2", "kitchen")
ALL_MODELS = ("lstm", "transformer", "pointer")
PER_MODEL = ("train", "evaluate", "export", "responses")
# files at the repository root that a stage depends on (package)
ROOT_FILES = ("Dockerfile", ".dockerignore", "pyproject.toml", "constraints.txt", "README.md")


def _pipeline_copy(
    root: Path,
    scenarios: list[str],
    models: list[str] | None,
    *,
    with_src: bool = False,
    behaviours: list[str] | None = None,
    studies: list[str] | None = None,
) -> Path:
    """dvc.yaml, params.yaml (with these lists; `studies` None: the scenarios alone) and data/scenarios in a
    fresh git + DVC repo."""
    from dvc.repo import Repo

    root.mkdir(parents=True)
    for name in ("dvc.yaml", ".dvcignore"):
        shutil.copy2(REPO / name, root / name)
    shutil.copytree(REPO / "data" / "scenarios", root / "data" / "scenarios")
    shutil.copytree(REPO / "data" / "rooms", root / "data" / "rooms")
    if with_src:
        shutil.copytree(REPO / "src", root / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info", "*.pyc"))
        for name in ROOT_FILES:
            (root / name).write_text(f"stand-in {name}\n")
    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    raw["scenarios"] = scenarios
    raw["studies"] = list(scenarios) if studies is None else studies
    if models is not None:  # with what a lab sets beside them (the params check refuses a mismatch)
        raw = with_models(raw, models)
    if behaviours is not None:
        raw["robustness"]["behaviours"] = behaviours
    from gazemimic.config import Params

    Params.model_validate(raw)
    (root / "params.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    subprocess.run(["git", "init", "-q"], cwd=root, check=True, timeout=60)
    Repo.init(str(root)).close()
    return root


def _load(root: Path):
    """{name: stage} and {name: names of the stages it depends on}, through DVC's own index."""
    from dvc.repo import Repo

    with Repo(str(root)) as repo:
        stages = {s.name: s for s in repo.index.stages}  # one dvc.yaml: names are unique
        graph = repo.index.graph
        upstream = {s.name: {u.name for u in graph.successors(s)} for s in graph.nodes}
    return stages, upstream


def _paths(stage) -> tuple[list[str], list[str]]:
    deps = [d.def_path for d in stage.deps if d.def_path != "params.yaml"]
    return deps, [o.def_path for o in stage.outs]


def _overlap(a: str, b: str) -> bool:
    pa, pb = PurePosixPath(a), PurePosixPath(b)
    return pa == pb or pa in pb.parents or pb in pa.parents


def _mentions(path: str, name: str) -> bool:
    """Whether a path names a scenario or model: as a folder or file (models/<s>/<m>/, <s>.yaml) or in a
    <scenario>-<model>.json handoff."""
    for part in PurePosixPath(path).parts:
        stem = part.removesuffix(".json").removesuffix(".yaml").removesuffix(".oci.tar")
        if stem == name or stem.startswith(f"{name}-") or stem.endswith(f"-{name}"):
            return True
    return False


CASES: list[tuple[list[str], list[str] | None, list[str] | None, list[str] | None]] = [
    (["scenario2"], None, None, None),  # the repository's models list
    (["scenario2"], ["lstm"], None, None),
    (["scenario1", "scenario2"], ["lstm", "transformer"], None, None),
    (["scenario1", "scenario2"], None, [], None),  # no robustness study
    (["scenario1", "scenario2"], None, None, ["scenario1", "scenario2", "kitchen"]),  # the repository's
    (["scenario2"], None, None, ["kitchen", "scenario2"]),
]


@pytest.mark.parametrize(
    ("scenarios", "models", "behaviours", "studies"),
    CASES,
    ids=[
        "scenario2-all-models",
        "scenario2-lstm",
        "both-two-models",
        "both-no-robustness",
        "three-studies",
        "scenario2-and-a-study",
    ],
)
def test_the_graph_follows_scenarios_and_models(tmp_path, scenarios, models, behaviours, studies):
    root = _pipeline_copy(tmp_path / "repo", scenarios, models, behaviours=behaviours, studies=studies)
    studies = scenarios if studies is None else studies
    if models is None:
        models = yaml.safe_load((REPO / "params.yaml").read_text())["models"]
    raw = yaml.safe_load((root / "params.yaml").read_text())
    behaviours, robust_models = raw["robustness"]["behaviours"], raw["robustness"]["models"]
    stages, upstream = _load(root)
    pairs = list(product(scenarios, models))

    # the per-model stages: exactly one per listed (scenario, model), none for anything else
    for kind in PER_MODEL:
        assert {n for n in stages if n.startswith(f"{kind}@")} == {f"{kind}@{s}-{m}" for s, m in pairs}, kind
    assert {n for n in stages if n.startswith("replay@")} == {f"replay@{s}" for s in scenarios}
    assert {"results", "register", "package"} <= set(stages)

    # every study gets its data stages; nothing depends on or writes a room or model that params does not list
    for step in ("simulate", "ingest", "frames", "augment"):
        assert {n for n in stages if n.startswith(f"{step}@")} == {f"{step}@{s}" for s in studies}, step
    unlisted = [n for n in ALL_SCENARIOS if n not in studies] + [n for n in ALL_MODELS if n not in models]
    for name, stage in stages.items():
        deps, outs = _paths(stage)
        for path in deps + outs:
            assert not any(_mentions(path, n) for n in unlisted), f"{name}: {path}"

    # every dep is made by a stage, or is a source file that exists (so `dvc repro` can run)
    all_outs = [o for stage in stages.values() for o in _paths(stage)[1]]
    for name, stage in stages.items():
        for dep in _paths(stage)[0]:
            made = any(_overlap(dep, out) for out in all_outs)
            source = (root / dep).exists() or ((dep.startswith("src/") or dep in ROOT_FILES) and (REPO / dep).exists())
            assert made or source, f"{name}: {dep} is neither a stage's output nor a source file"

    for s, m in pairs:
        assert {f"train@{s}-{m}"} <= upstream[f"evaluate@{s}-{m}"]
        assert {f"train@{s}-{m}", f"evaluate@{s}-{m}"} <= upstream[f"export@{s}-{m}"]  # the card carries the CV scores
        assert f"export@{s}-{m}" in upstream[f"responses@{s}-{m}"]
    # the aggregating stages hang off exactly the per-model stages of params, through their folders
    assert upstream["results"] == {f"evaluate@{s}-{m}" for s, m in pairs}
    pooled_export = {"pooled-export@pointer"} if "pointer" in models else set()
    assert upstream["register"] == {f"export@{s}-{m}" for s, m in pairs} | pooled_export
    assert upstream["package"] == {"register"}
    assert "reports/scores" in _paths(stages["results"])[0]
    assert "models/exports" in _paths(stages["register"])[0]
    under_scores = {o for o in all_outs if _overlap(o, "reports/scores")}
    under_exports = {o for o in all_outs if _overlap(o, "models/exports")}
    assert under_scores == {scores_path(Path("reports"), s, m).as_posix() for s, m in pairs}
    assert under_exports == {manifest_path(Path("models/exports"), s, m).as_posix() for s, m in pairs} | (
        {"models/exports/pooled-pointer.json"} if pooled_export else set()
    )
    if pooled_export:  # the pointer fit on every study, laid out for package.room, scored leave-one-room-out
        assert upstream["pooled-export@pointer"] >= {"pooled-fit@pointer"} | {
            n for n in stages if n.startswith("pooled@")
        }
        assert "data/rooms/lab.yaml" in _paths(stages["pooled-export@pointer"])[0]
    replay_model = yaml.safe_load((root / "params.yaml").read_text())["replay"]["model"]
    for s in scenarios:
        assert f"export@{s}-{replay_model}" in upstream[f"replay@{s}"]
    # the pointer's transfer stages, only when the pointer is trained: a fit per study, every ordered pair
    # of studies, a pooled fit per study left out; again per robustness behaviour
    pointer = "pointer" in models
    for prefix, suffixes in (("", [""]), ("robustness-", [f"-{b}" for b in behaviours])):
        expected = {
            "transfer-fit": {f"pointer-{s}{x}" for s in studies for x in suffixes},
            "transfer": {f"pointer-{a}-{b}{x}" for a, b in product(studies, studies) for x in suffixes},
            "pooled": {f"pointer-{s}{x}" for s in studies for x in suffixes},
        }
        for kind, names in expected.items():
            found = {n.split("@", 1)[1] for n in stages if n.startswith(f"{prefix}{kind}@")}
            assert found == (names if pointer else set()), f"{prefix}{kind}"
    assert ("transfer-report@pointer" in stages) == pointer
    if pointer:
        for b in ["salience", *behaviours]:
            main = "" if b == "salience" else "robustness-"
            x = "" if b == "salience" else f"-{b}"
            for a, t in product(studies, studies):
                assert upstream[f"{main}transfer@pointer-{a}-{t}{x}"] >= {f"{main}transfer-fit@pointer-{a}{x}"}
            for s in studies:
                others = {f"{main}augment@{o}{x}" for o in studies if o != s}
                assert upstream[f"{main}pooled@pointer-{s}{x}"] >= others
        assert upstream["transfer-report@pointer"] == {
            n for n in stages if n.split("@")[0].removeprefix("robustness-") in ("transfer-fit", "transfer", "pooled")
        }
    # the robustness studies: per scenario and other behaviour, the main study's own stages (simulate,
    # ingest, frames, augment) under data/robustness/<s>-<b>/ and the folds, then one report beside the
    # salience scores of the evaluate stages (none of it when robustness.behaviours is [])
    robust = {n for n in stages if n.startswith("robustness@")}
    assert robust == {f"robustness@{s}-{b}" for s, b in product(scenarios, behaviours)}
    steps = ("simulate", "ingest", "frames", "augment")
    for step in steps:
        assert {n for n in stages if n.startswith(f"robustness-{step}@")} == {
            f"robustness-{step}@{s}-{b}" for s, b in product(studies, behaviours)
        }
    assert {n for n in stages if n.startswith("robustness-report@")} == {f"robustness-report@{b}" for b in behaviours}
    for b in behaviours:
        assert upstream[f"robustness-report@{b}"] == robust | {f"evaluate@{s}-{m}" for s, m in pairs}
        assert {"models/robustness", "reports/scores"} <= set(_paths(stages[f"robustness-report@{b}"])[0])
        assert set(_paths(stages[f"robustness-report@{b}"])[1]) == {"reports/robustness.md", "models/robustness.json"}
        for s in scenarios:
            assert set(_paths(stages[f"robustness@{s}-{b}"])[1]) == {f"models/robustness/{s}-{b}"}
            # a chain of its own: it reads nothing of the main study
            assert upstream[f"robustness@{s}-{b}"] == {f"robustness-frames@{s}-{b}", f"robustness-augment@{s}-{b}"}
            assert upstream[f"robustness-augment@{s}-{b}"] == {f"robustness-frames@{s}-{b}"}
            assert upstream[f"robustness-frames@{s}-{b}"] == {f"robustness-ingest@{s}-{b}"}
            assert upstream[f"robustness-ingest@{s}-{b}"] == {f"robustness-simulate@{s}-{b}"}
            assert upstream[f"robustness-simulate@{s}-{b}"] == set()
            # the same commands as the main study's stages, on the study's own folders
            for step in steps:
                main, other = stages[f"{step}@{s}"].cmd.split(), stages[f"robustness-{step}@{s}-{b}"].cmd.split()
                assert main[:2] == other[:2]
                assert all(
                    p.startswith(f"data/robustness/{s}-{b}/") for p in _paths(stages[f"robustness-{step}@{s}-{b}"])[1]
                )
    assert set(robust_models) <= set(models)


def test_stage_commands_match_the_cli_and_the_handoff_paths(tmp_path):
    """What each aggregating stage reads is where the per-model commands write it."""
    root = _pipeline_copy(tmp_path / "repo", ["scenario2"], ["lstm", "transformer"])
    stages, _ = _load(root)
    parser = build_parser()

    def parse(name: str):
        argv = shlex.split(stages[name].cmd)
        assert argv[0] == "gazemimic", name
        return parser.parse_args(argv[1:])

    for m in ("lstm", "transformer"):
        args = parse(f"evaluate@scenario2-{m}")
        assert (args.command, args.scenario, args.model) == ("evaluate", "scenario2", m)
        assert (
            scores_path(Path(args.reports), "scenario2", m).as_posix() in _paths(stages[f"evaluate@scenario2-{m}"])[1]
        )
        assert f"{args.models}/scenario2/{m}/predictions.parquet" in _paths(stages[f"evaluate@scenario2-{m}"])[0]
        args = parse(f"export@scenario2-{m}")
        assert args.command == "export" and args.out == f"models/scenario2/{m}"
        assert args.manifest == manifest_path(Path("models/exports"), "scenario2", m).as_posix()
        assert args.manifest in _paths(stages[f"export@scenario2-{m}"])[1]
    args = parse("results")
    assert args.command == "report" and (Path(args.reports) / "scores").as_posix() in _paths(stages["results"])[0]
    assert f"{args.reports}/results.md" in _paths(stages["results"])[1]
    args = parse("register")
    assert args.command == "register" and args.manifests in _paths(stages["register"])[0]
    assert f"{args.models}/registry.json" in _paths(stages["register"])[1]
    params = {p for d in stages["register"].deps if d.def_path == "params.yaml" for p in d.params}
    assert {"scenarios", "models", "registry"} <= params
    params = {p for d in stages["results"].deps if d.def_path == "params.yaml" for p in d.params}
    assert {"scenarios", "models", "cv.protocols"} <= params
    # the robustness study writes where its report reads, from the scores folder the evaluate stages write
    args = parse("robustness@scenario2-race")
    assert (args.command, args.behaviour, args.scenario) == ("robustness", "race", "data/scenarios/scenario2.yaml")
    assert {args.out} == set(_paths(stages["robustness@scenario2-race"])[1])
    assert {f"{args.data}/processed/frames.parquet", f"{args.data}/augment/augmented.npz"} <= set(
        _paths(stages["robustness@scenario2-race"])[0]
    )
    sim = parse("robustness-simulate@scenario2-race")
    assert (sim.study, sim.behaviour, sim.out) == ("robustness", "race", f"{args.data}/raw")
    args = parse("robustness-report@race")
    assert (
        args.command == "robustness-report"
        and args.dir == PurePosixPath(parse("robustness@scenario2-race").out).parent.as_posix()
    )
    assert (
        Path(args.scores) == Path(parse("evaluate@scenario2-lstm").reports) / "scores"
        and args.scores in _paths(stages["robustness-report@race"])[0]
    )
    assert {args.report, args.metrics} == set(_paths(stages["robustness-report@race"])[1])
    chain = [n for n in stages if n.startswith("robustness") and n.endswith("@scenario2-race")]
    params = {p for n in chain for d in stages[n].deps if d.def_path == "params.yaml" for p in d.params}
    from gazemimic.config import RobustnessParams

    # every setting the study's stages read, together (behaviours is the matrix itself;
    # tests/test_dvc_params.py holds each stage to exactly its own)
    assert {f"robustness.{f}" for f in RobustnessParams.model_fields if f != "behaviours"} <= params
    assert {
        "cv",
        "train",
        "simulate.participants",
        "simulate.damaged_files",
        "windows",
        "augment",
        "ingest",
        "frames",
    } <= params


SHIM = """\
import json, os, sys
from pathlib import Path

stage = os.environ["DVC_STAGE"]
plan = json.loads(Path(os.environ["FAKE_PLAN"]).read_text())[stage]
tag = os.environ.get("FAKE_ROUND", "0")
for d in plan["dirs"]:
    Path(d).mkdir(parents=True, exist_ok=True)
for f in plan["files"]:
    Path(f).parent.mkdir(parents=True, exist_ok=True)
    Path(f).write_text(f"{stage} {tag}\\n")
with open(os.environ["FAKE_LOG"], "a") as log:
    log.write(stage + "\\n")
"""


def _stand_in_env(tmp_path: Path, root: Path, stages: dict) -> tuple[dict[str, str], Path]:
    """The environment in which `dvc repro` in `root` runs a stand-in `gazemimic` that writes each stage's
    outputs (and the files other stages read from its folders), and the log of the stages it ran."""
    plan = {}
    all_deps = [d for stage in stages.values() for d in _paths(stage)[0]]
    for name, stage in stages.items():
        files, dirs = [], []
        for out in _paths(stage)[1]:
            if PurePosixPath(out).suffix:  # a file
                files.append(out)
            else:  # a folder: the files other stages read from it, or one
                inside = [d for d in all_deps if PurePosixPath(out) in PurePosixPath(d).parents]
                dirs.append(out)
                files += inside or [f"{out}/P01.csv"]
        plan[name] = {"files": files, "dirs": dirs}
    (tmp_path / "plan.json").write_text(json.dumps(plan))
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    shim = bin_dir / "gazemimic"
    shim.write_text(f"#!{sys.executable}\n{SHIM}")
    shim.chmod(0o755)
    log = tmp_path / "ran.log"
    env = dict(
        os.environ,
        PATH=f"{bin_dir}{os.pathsep}{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
        FAKE_PLAN=str(tmp_path / "plan.json"),
        FAKE_LOG=str(log),
        DVC_NO_ANALYTICS="1",
    )
    env.pop("FAKE_ROUND", None)
    return env, log


def test_dvc_repro_reruns_the_aggregates_only_when_a_handoff_changes(tmp_path):
    """`dvc repro` for real, every command a stand-in that writes its stage's outputs."""
    root = _pipeline_copy(tmp_path / "repo", ["scenario2"], ["lstm", "transformer"], with_src=True)
    stages, _ = _load(root)
    env, log = _stand_in_env(tmp_path, root, stages)

    def repro(*args: str, round_: str | None = None) -> list[str]:
        before = log.read_text().splitlines() if log.exists() else []
        run_env = dict(env, **({"FAKE_ROUND": round_} if round_ else {}))
        out = subprocess.run(
            ["dvc", "repro", *args], cwd=root, env=run_env, capture_output=True, text=True, timeout=600
        )
        assert out.returncode == 0, f"dvc repro {' '.join(args)}:\n{out.stdout[-3000:]}\n{out.stderr[-3000:]}"
        return (log.read_text().splitlines() if log.exists() else [])[len(before) :]

    ran = repro()
    assert sorted(ran) == sorted(stages)  # every stage, once
    assert ran.index("results") > max(ran.index(f"evaluate@scenario2-{m}") for m in ("lstm", "transformer"))
    assert ran.index("register") > max(ran.index(f"export@scenario2-{m}") for m in ("lstm", "transformer"))
    assert ran.index("package") > ran.index("register")
    # nothing changed: nothing runs (the handoff folders hash the same) but `register`, which is
    # always_changed (DVC cannot see the MLflow store it writes to) and a no-op while nothing changed
    assert repro() == ["register"]

    # one model's scores change: `results` and the robustness report (the LSTM's salience scores) rerun;
    # its export reruns (metrics.json) but writes the same files, so its manifest and `register` stay
    assert repro("-f", "-s", "evaluate@scenario2-lstm", round_="1") == ["evaluate@scenario2-lstm"]
    assert sorted(repro()) == ["export@scenario2-lstm", "register", "results", "robustness-report@race"]

    # the robustness study changes: only its report reruns
    assert repro("-f", "-s", "robustness@scenario2-race", round_="1") == ["robustness@scenario2-race"]
    assert sorted(repro()) == ["register", "robustness-report@race"]

    # one export changes: `register` reruns (and the model's responses), `results` does not; the stand-in
    # writes the same registry.json, so `package` stays
    assert repro("-f", "-s", "export@scenario2-transformer", round_="1") == ["export@scenario2-transformer"]
    assert sorted(repro()) == ["register", "responses@scenario2-transformer"]
    assert repro() == ["register"]
