"""The `gazemimic` console command. Each subcommand is a thin wrapper around a stage module.

Stage modules are imported inside their handlers so that `gazemimic robot` (the runtime image) never
imports the training stack, and so that `gazemimic --help` is fast.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from gazemimic import __version__
from gazemimic.errors import GazemimicError

log = logging.getLogger("gazemimic")

Handler = Callable[[argparse.Namespace], int | None]
MODEL_CHOICES = ("lstm", "transformer", "pointer")  # gazemimic.config.ModelChoice (no torch import here)
BEHAVIOUR_CHOICES = ("salience", "race")  # gazemimic.data.simulate.BEHAVIOURS, simulate.behaviour in params


def number(kind: type, *, low: float | None = None, high: float | None = None, low_open: bool = False):
    """An argparse type: an int or a finite float within [low, high] ((low, high] with `low_open`).

    NaN and inf are refused here, before any handler runs: a NaN speed limit once pinned the head
    (every comparison with NaN is false, so a `<= 0` check let it through)."""
    what = "an integer" if kind is int else "a number"
    lo = "-inf" if low is None else format(low, "g")
    hi = "inf" if high is None else format(high, "g")
    bounds = f"{'(' if low_open else '['}{lo}, {hi}]"

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
        if (
            not math.isfinite(value)
            or (low is not None and (value < low or (low_open and value == low)))
            or (high is not None and value > high)
        ):
            raise argparse.ArgumentTypeError(f"{text!r} is not {what} in {bounds}")
        return value

    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


POSITIVE: dict[str, Any] = {"low": 0.0, "low_open": True}  # number()'s keywords: a float and a bool


def _params(args: argparse.Namespace):
    from gazemimic.config import load_params

    return load_params(args.params)


# --- handlers ------------------------------------------------------------------------------------


def _cmd_scene(args: argparse.Namespace) -> None:
    from gazemimic.data.scene import write_scene

    write_scene(Path(args.scenario), Path(args.out))


def _cmd_simulate(args: argparse.Namespace) -> None:
    from gazemimic.data.simulate import run_simulate

    params = _params(args)
    run_simulate(
        Path(args.scenario),
        Path(args.out),
        participants=args.participants if args.participants is not None else params.simulate.participants,
        seed=args.seed if args.seed is not None else params.simulate.seed,
        damaged_files=params.simulate.damaged_files,
        behaviour=args.behaviour if args.behaviour is not None else params.simulate.behaviour,
    )


def _cmd_ingest(args: argparse.Namespace) -> None:
    from gazemimic.config import load_format_profile
    from gazemimic.data.ingest import run_ingest

    params = _params(args)
    profile = load_format_profile(Path(args.format)) if args.format else params.ingest.profile()
    ing = params.ingest
    run_ingest(
        Path(args.input),
        Path(args.output),
        profile,
        max_bad_fraction=ing.max_bad_fraction,
        max_drop_fraction=ing.max_drop_fraction,
        max_file_mb=ing.max_file_mb,
    )


def _cmd_frames(args: argparse.Namespace) -> None:
    from gazemimic.data.frames import run_frames

    run_frames(Path(args.scenario), Path(args.samples), Path(args.output), _params(args))


def _cmd_augment(args: argparse.Namespace) -> None:
    from gazemimic.training.augment import run_augment

    run_augment(Path(args.scenario), Path(args.frames), Path(args.output), _params(args))


def _cmd_train(args: argparse.Namespace) -> None:
    from gazemimic.training.train import run_train

    run_train(Path(args.scenario), Path(args.frames), Path(args.augmented), Path(args.out), _params(args), args.model)


def _cmd_evaluate(args: argparse.Namespace) -> None:
    from gazemimic.evaluation.evaluate import evaluate_one, run_evaluate

    if (args.scenario is None) != (args.model is None):
        raise GazemimicError(
            "--scenario and --model go together (one model), or neither (every scenario and model of params)"
        )
    if args.scenario is None:
        run_evaluate(Path(args.models), Path(args.reports), _params(args))
    else:
        evaluate_one(Path(args.models), Path(args.reports), _params(args), args.scenario, args.model)


def _cmd_report(args: argparse.Namespace) -> None:
    from gazemimic.evaluation.report import run_report

    print(run_report(Path(args.reports), _params(args)))


def _cmd_retarget(args: argparse.Namespace) -> None:
    from gazemimic.export.retarget import run_retarget

    result = run_retarget(Path(args.model), Path(args.scenario), Path(args.out), _params(args), exporter=args.exporter)
    print(
        f"{result['onnx']}: trained on {result['trained_on']}, targeted to {result['targeted_to']}, max |delta proba| "
        f"{result['max_abs_diff']:.2e}, sha256 {result['onnx_sha256'][:12]}"
    )


def _cmd_transfer(args: argparse.Namespace) -> None:
    from gazemimic.evaluation.transfer import run_transfer

    run_transfer(Path(args.model), Path(args.scenario), Path(args.frames), Path(args.out), _params(args))


def _cmd_transfer_report(args: argparse.Namespace) -> None:
    from gazemimic.evaluation.transfer import run_transfer_report

    run_transfer_report(Path(args.dir), Path(args.report), Path(args.metrics), _params(args))


def _cmd_robustness(args: argparse.Namespace) -> None:
    from gazemimic.evaluation.robustness import run_robustness

    run_robustness(Path(args.scenario), args.behaviour, Path(args.data), Path(args.out), _params(args))


def _cmd_robustness_report(args: argparse.Namespace) -> None:
    from gazemimic.evaluation.robustness import run_robustness_report

    run_robustness_report(Path(args.dir), Path(args.scores), Path(args.report), Path(args.metrics), _params(args))


def _cmd_model_info(args: argparse.Namespace) -> None:
    import json

    from gazemimic.models import LAYOUT_MODELS, PointerLayout, build_model, trainable_params

    layout, classes = None, args.classes
    if args.model in LAYOUT_MODELS:
        if not args.scenario:
            raise GazemimicError(
                f"model-info --model {args.model}: --scenario is required (the model is laid out on "
                "the scenario's entities)"
            )
        from gazemimic.config import load_params
        from gazemimic.data.scenario import load_scenario

        sc = load_scenario(args.scenario)
        edges = load_params(args.params).label_spec(sc).edges
        layout = PointerLayout.from_scenario(sc, edges)
        if classes is not None and classes != layout.n_classes:
            raise GazemimicError(f"--classes {classes}: {args.scenario}'s class edges give {layout.n_classes} classes")
        classes = layout.n_classes
    elif classes is None:
        raise GazemimicError(f"model-info --model {args.model}: --classes is required")
    n = trainable_params(build_model(args.model, classes, layout=layout))
    if args.json:
        print(json.dumps({"model": args.model, "classes": classes, "trainable_params": n}))
    else:
        print(f"{args.model} with {classes} classes: {n:,} trainable parameters")


def _cmd_survey(args: argparse.Namespace) -> None:
    from gazemimic.analysis.survey import run_survey

    run_survey(Path(args.csv), Path(args.out))


def _cmd_replay_video(args: argparse.Namespace) -> None:
    from gazemimic.analysis.replay_video import run_replay_video

    run_replay_video(
        Path(args.scenario),
        Path(args.model),
        Path(args.frames),
        Path(args.out),
        every=args.every,
        max_speed_deg_s=args.max_speed,
        params_path=Path(args.params),
    )


def _cmd_responses(args: argparse.Namespace) -> None:
    from gazemimic.analysis.responses import run_responses

    def path(value):
        return Path(value) if value else None

    run_responses(
        Path(args.scenario),
        log_path=path(args.log),
        model=path(args.model),
        frames=path(args.frames),
        out=path(args.out),
        params_path=path(args.params),
        within_s=args.within,
        tol_deg=args.tolerance,
    )


def _cmd_kinect_bridge(args: argparse.Namespace) -> None:
    from gazemimic.runtime.kinect_bridge import send_loop

    send_loop(args.send, "kinect", hz=args.hz)


def _cmd_export(args: argparse.Namespace) -> None:
    from gazemimic.export.stage import run_export

    result = run_export(
        Path(args.checkpoint),
        Path(args.frames) if args.frames else None,
        Path(args.out),
        _params(args),
        exporter=args.exporter,
        manifest=Path(args.manifest) if args.manifest else None,
    )
    print(
        f"{result['onnx']}: {result['exporter']} exporter, opset {result['opset']}, max |delta proba| "
        f"{result['max_abs_diff']:.2e}, {result['top1_mismatches']} top-1 changes, sha256 {result['onnx_sha256'][:12]}"
    )


def _cmd_model_card(args: argparse.Namespace) -> None:
    from gazemimic.export.model_card import render

    print(render(Path(args.onnx)), end="")


def _cmd_register(args: argparse.Namespace) -> None:
    from gazemimic.export.registry import promote, run_register

    if args.promote:
        if args.manifests or args.skip_unchanged:
            raise GazemimicError(
                "--promote moves the champion alias and registers nothing: leave out --manifests and --skip-unchanged"
            )
        promote(
            _params(args),
            scenarios=[args.scenario] if args.scenario else None,
            version=args.version,
            models_dir=Path(args.models),
        )
        return
    if args.version or args.scenario:
        raise GazemimicError("--version and --scenario go with --promote")
    run_register(
        Path(args.models),
        _params(args),
        manifests=Path(args.manifests) if args.manifests else None,
        skip_unchanged=args.skip_unchanged,
    )


def _cmd_pull_model(args: argparse.Namespace) -> None:
    from gazemimic.export.registry import pull_model
    from gazemimic.runtime.card import ModelCard

    path = pull_model(args.scenario, args.alias, Path(args.out), timeout=args.timeout)
    card = ModelCard.load(path.with_name("model.json"))
    print(f"{path}: {card.scenario}/{card.model}, sha256 {card.onnx_sha256[:12]} verified")


def _cmd_robot(args: argparse.Namespace) -> int:
    from gazemimic.runtime.app import RobotOptions, run_robot  # numpy, onnxruntime, qi: never the training stack

    def path(value: str | None) -> Path | None:
        return Path(value) if value else None

    return run_robot(
        RobotOptions(
            model=Path(args.model),
            perception=args.perception,
            robot=args.robot,
            params_path=path(args.params),
            hz=args.hz,
            duration_s=args.duration,
            top_k=args.top_k,
            log_path=path(args.log),
            max_speed_deg_s=args.max_speed,
            bind=args.bind,
            status_path=path(args.status_file),
            speed=args.speed,
        )
    )


def _cmd_package(args: argparse.Namespace) -> None:
    from gazemimic.packaging.stage import run_package

    run_package(
        _params(args),
        Path(args.out),
        scenario=args.scenario,
        model=args.model,
        models_dir=Path(args.models),
        base_image=args.base_image,
        base_dir=Path(args.base_dir),
        tag_prefix=args.tag_prefix,
        extras=args.extras,
    )


def _cmd_base_image(args: argparse.Namespace) -> None:
    from gazemimic.packaging.base_image import LOCAL_BASE, make_base_image
    from gazemimic.packaging.builders import find_builder

    make_base_image(
        find_builder(), Path(args.out), ref=args.ref or LOCAL_BASE, mirror=args.mirror, rebuild=args.rebuild
    )


# `gazemimic robot` flags that default to an environment variable when it is set (the runtime image's
# ENTRYPOINT ["gazemimic", "robot"] then runs with no arguments; flags given still win).
ROBOT_ENV_DEFAULTS = {
    "--model": "MODEL",
    "--perception": "PERCEPTION",
    "--robot": "NAO_URL",
    "--bind": "BIND",
    "--status-file": "STATUS_FILE",
}


def _env_option(p: argparse.ArgumentParser, flag: str, *, help: str, required: bool = False) -> None:
    """A flag whose default is its environment variable (ROBOT_ENV_DEFAULTS), required only when that is unset."""
    import os

    var = ROBOT_ENV_DEFAULTS[flag]
    value = os.environ.get(var) or None
    p.add_argument(flag, default=value, required=required and value is None, help=f"{help} [env {var}]")


def _scenario_option(p: argparse.ArgumentParser, help: str = "scenario YAML", *, required: bool = True) -> None:
    p.add_argument("--scenario", required=required, help=help)


def _model_option(p: argparse.ArgumentParser, help: str | None = None, *, required: bool = True) -> None:
    """--model naming one of the models (train, evaluate, model-info); other commands take a file."""
    p.add_argument("--model", required=required, choices=list(MODEL_CHOICES), help=help)


# --- parser ----------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gazemimic", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"gazemimic {__version__}")
    parser.add_argument("--params", default="params.yaml", help="the params file (default: %(default)s)")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(name: str, handler: Handler, help_: str) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_, description=help_)
        p.set_defaults(handler=handler)
        return p

    p = add("scene", _cmd_scene, "turn a scenario file into its scene-properties matrix (Parquet)")
    p.add_argument("scenario", help="scenario YAML, e.g. data/scenarios/scenario1.yaml")
    p.add_argument("--out", required=True, help="output Parquet file")

    p = add("simulate", _cmd_simulate, "write a simulated Quest 2 study: one raw log per participant")
    _scenario_option(p)
    p.add_argument(
        "--participants",
        type=number(int, low=1, high=999),
        help="number of participants (default: params simulate.participants)",
    )
    p.add_argument(
        "--seed", type=number(int, low=0, high=2**32 - 1), help="random seed (default: params simulate.seed)"
    )
    p.add_argument("--out", required=True, help="output folder for P01.csv ..., P01.json ..., truth.parquet")
    p.add_argument(
        "--behaviour",
        choices=list(BEHAVIOUR_CHOICES),
        help="how participants choose what to look at: salience (a softmax over salience) or race (a "
        "leaky competing-accumulator race) (default: params simulate.behaviour)",
    )

    p = add("ingest", _cmd_ingest, "validate raw head-tracking logs into samples.parquet")
    p.add_argument("--input", required=True, help="folder of *.csv, *.txt, *.csv.gz logs, one per participant")
    p.add_argument("--output", required=True, help="output folder (samples.parquet, ingest_report.json, quarantine/)")
    p.add_argument("--format", help="format profile YAML (default: params ingest.format)")

    p = add("frames", _cmd_frames, "resample samples to the scenario's 0.1 s grid, label and join scene features")
    _scenario_option(p)
    p.add_argument("--samples", required=True, help="samples.parquet from ingest")
    p.add_argument("--output", required=True, help="output folder (frames.parquet, summary.json, plots)")

    p = add("augment", _cmd_augment, "write the class-balancing pool of augmented windows")
    _scenario_option(p)
    p.add_argument("--frames", required=True, help="frames.parquet")
    p.add_argument("--output", required=True, help="output folder (augmented.npz, augment_counts.json, plot)")

    p = add("train", _cmd_train, "cross-validate one model under every protocol, then fit the final model")
    _scenario_option(p)
    _model_option(p)
    p.add_argument("--frames", required=True, help="frames.parquet")
    p.add_argument("--augmented", required=True, help="augmented.npz from the augment stage")
    p.add_argument("--out", required=True, help="output folder, e.g. models/scenario1/lstm")

    p = add("evaluate", _cmd_evaluate, "score every model beside baselines and the consensus ceiling")
    p.add_argument("--models", default="models", help="folder with <scenario>/<model>/predictions.parquet")
    p.add_argument(
        "--reports", default="reports", help="output folder for scores/<scenario>-<model>.json and results.md"
    )
    _scenario_option(
        p,
        "with --model: score this one model (scenario name, e.g. scenario2) and write its scores "
        "file but not results.md (the dvc stage evaluate@<scenario>-<model>); default: every scenario "
        "and model of params, then results.md",
        required=False,
    )
    _model_option(p, "with --scenario: the model to score", required=False)

    p = add("report", _cmd_report, "write results.md for every scenario and model of params from their scores files")
    p.add_argument(
        "--reports",
        default="reports",
        help="folder with scores/<scenario>-<model>.json (from gazemimic "
        "evaluate); results.md goes here (default: %(default)s)",
    )

    p = add("model-info", _cmd_model_info, "print a model's trainable parameter count")
    _model_option(p)
    p.add_argument(
        "--classes",
        type=int,
        choices=range(2, 65),
        metavar="N",
        help="number of gaze classes (the LSTM and Transformer; 2..64)",
    )
    _scenario_option(
        p, "scenario YAML (required for the pointer: its layout; classes from params.yaml)", required=False
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")

    p = add("survey", _cmd_survey, "questionnaire table: Likert answers -> mean, SD, median, Cronbach's alpha, chart")
    p.add_argument("csv", help="responses CSV: one row per respondent, columns S1, S2, ... (answers 1-5)")
    p.add_argument(
        "--out", required=True, help="output Markdown, e.g. reports/survey.md (the chart goes beside it, .png)"
    )

    p = add(
        "replay-video", _cmd_replay_video, "top-down replay of a scenario: stimuli, human gaze mean ± SD, robot gaze"
    )
    _scenario_option(p)
    p.add_argument("--model", required=True, help="model.onnx (its model.json card beside it)")
    p.add_argument("--frames", required=True, help="frames.parquet of the human participants")
    p.add_argument(
        "--out", required=True, help="output .gif or .mp4 (.mp4 needs ffmpeg); a 6-panel _strip.png goes beside it"
    )
    p.add_argument(
        "--every", type=number(int, low=1, high=1000), default=2, help="render every k-th step (default: %(default)s)"
    )
    p.add_argument(
        "--max-speed",
        type=number(float, high=1000.0, **POSITIVE),
        help="robot head speed limit, deg/s (default: params runtime.max_speed_deg_s)",
    )

    p = add("responses", _cmd_responses, "does the head turn toward door openings and speakers, and how soon?")
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--log", help="the JSON lines of `gazemimic robot --log` on a replay")
    source.add_argument("--model", help="model.onnx: replay the scenario through the runtime loop offline (sim robot)")
    _scenario_option(p, "the replayed scenario YAML")
    p.add_argument("--frames", help="frames.parquet: the human participants' shares beside the robot's")
    p.add_argument("--out", help="write the events and shares as JSON here")
    p.add_argument(
        "--within",
        type=number(float, high=60.0, **POSITIVE),
        default=1.5,
        help="seconds allowed after the onset (default: %(default)s)",
    )
    p.add_argument(
        "--tolerance",
        type=number(float, high=180.0, **POSITIVE),
        default=25.0,
        help="deg between head and stimulus (default: %(default)s)",
    )

    p = add(
        "kinect-bridge", _cmd_kinect_bridge, "send Kinect v2 bodies and audio beam to the robot PC (Windows, pykinect2)"
    )
    p.add_argument("--send", required=True, metavar="URL", help="where to send, e.g. udp://ROBOT_PC:5005")
    p.add_argument(
        "--hz",
        type=number(float, high=1000.0, **POSITIVE),
        default=30.0,
        help="messages per second (default: %(default)s)",
    )

    p = add(
        "export",
        _cmd_export,
        "export a checkpoint to ONNX (raw features in, probabilities out) with a parity check and a model card",
    )
    p.add_argument("--checkpoint", required=True, help="model.ckpt from the train stage")
    p.add_argument(
        "--frames", help="frames.parquet the model was trained on: parity also on the final fit's held-out windows"
    )
    p.add_argument("--out", required=True, help="output folder (model.onnx, model.json, parity.json)")
    p.add_argument("--exporter", choices=["legacy", "dynamo"], help="override the model's default ONNX exporter")
    p.add_argument(
        "--manifest", help="also write this JSON handoff for `register` (paths and sha256s of what was written)"
    )

    p = add(
        "retarget",
        _cmd_retarget,
        "lay a trained pointer out on another room's scenario file (no retraining): ONNX + card",
    )
    p.add_argument("--model", required=True, help="the pointer's model.ckpt (from the train stage)")
    _scenario_option(p, "the room's scenario YAML (its class_edges_deg, or labels.<room> in params.yaml)")
    p.add_argument("--out", required=True, help="output folder (model.onnx, model.json, parity.json)")
    p.add_argument("--exporter", choices=["legacy", "dynamo"], help="override the default ONNX exporter")

    p = add("transfer", _cmd_transfer, "re-target a trained pointer to another study's room and score it on that study")
    p.add_argument("--model", required=True, help="the pointer's model.ckpt, trained on the source study")
    _scenario_option(p, "the target study's scenario YAML")
    p.add_argument("--frames", required=True, help="the target study's frames.parquet")
    p.add_argument("--out", required=True, help="output folder (the re-targeted model.onnx, model.json, transfer.json)")

    p = add("transfer-report", _cmd_transfer_report, "gather the transfer directions into a table and DVC metrics")
    p.add_argument(
        "--dir", default="models/transfer", help="folder of <from>-<to>/transfer.json (default: %(default)s)"
    )
    p.add_argument("--report", default="reports/transfer.md", help="Markdown table (default: %(default)s)")
    p.add_argument("--metrics", default="models/transfer.json", help="DVC metrics file (default: %(default)s)")

    p = add(
        "robustness",
        _cmd_robustness,
        "simulate a study under another account of attention and cross-validate "
        "params robustness.models on it under time_block (no MLflow, no final fit)",
    )
    _scenario_option(p)
    p.add_argument(
        "--behaviour",
        required=True,
        choices=[b for b in BEHAVIOUR_CHOICES if b != "salience"],
        help="the account of attention of the simulated participants",
    )
    p.add_argument(
        "--data",
        required=True,
        help="folder for the study's raw/, interim/, processed/ (summary.json with the "
        "consensus ceiling) and augment/, e.g. data/robustness/scenario2-race",
    )
    p.add_argument(
        "--out",
        required=True,
        help="folder for scores.json and <model>/predictions.parquet, folds.csv, e.g. models/robustness/scenario2-race",
    )

    p = add(
        "robustness-report",
        _cmd_robustness_report,
        "the salience scores beside the robustness studies': Markdown table and DVC metrics",
    )
    p.add_argument(
        "--dir", default="models/robustness", help="folder of <scenario>-<behaviour>/scores.json (default: %(default)s)"
    )
    p.add_argument(
        "--scores",
        default="reports/scores",
        help="folder of the evaluate stages' <scenario>-<model>.json (the salience scores; default: %(default)s)",
    )
    p.add_argument("--report", default="reports/robustness.md", help="Markdown table (default: %(default)s)")
    p.add_argument("--metrics", default="models/robustness.json", help="DVC metrics file (default: %(default)s)")

    p = add("model-card", _cmd_model_card, "print an exported model's card as markdown")
    p.add_argument("onnx", help="model.onnx (its model.json beside it is read and its sha256 checked)")

    p = add("register", _cmd_register, "register exported models in MLflow and move the champion/challenger aliases")
    p.add_argument(
        "--models", default="models", help="folder with <scenario>/<model>/model.onnx (default: %(default)s)"
    )
    p.add_argument(
        "--manifests",
        help="folder of export manifests <scenario>-<model>.json (gazemimic export --manifest; "
        "the dvc stage: models/exports): register exactly the scenarios x models of params, each refused "
        "unless its model.onnx and model.json match their manifest; default: every model of params.models "
        "exported under --models",
    )
    p.add_argument(
        "--skip-unchanged",
        action="store_true",
        help="do nothing when --models/registry.json already records these exports registered in this "
        "store under the same rule (the dvc stage, which always runs: DVC cannot see MLFLOW_TRACKING_URI)",
    )
    p.add_argument(
        "--promote",
        action="store_true",
        help="register nothing: make the challenger (or --version) the champion, by hand, and record it "
        "in --models/registry.json (the way to promote a DVC experiment's model: experiments register as "
        "challenger at most)",
    )
    p.add_argument("--scenario", help="with --promote: only this scenario (default: every scenario of params)")
    p.add_argument("--version", help="with --promote: this version instead of the challenger (needs one scenario)")

    p = add("pull-model", _cmd_pull_model, "fetch a registered model (ONNX + card) by alias, verifying its sha256")
    p.add_argument("--scenario", required=True, help="scenario name, e.g. scenario2")
    p.add_argument("--alias", default="champion", help="registry alias (default: %(default)s)")
    p.add_argument("--out", required=True, help="output folder for model.onnx and model.json")
    p.add_argument(
        "--timeout",
        type=number(float, **POSITIVE),
        default=30.0,
        help="seconds to wait for a tracking server, in all; no request is retried (default: %(default)g)",
    )

    p = add("robot", _cmd_robot, "run the gaze model on a robot: perception -> ONNX -> NAO head yaw, every step")
    _env_option(p, "--model", required=True, help="model.onnx with its model.json card beside it (sha256 checked)")
    _env_option(
        p,
        "--perception",
        required=True,
        help="replay: (the model card's scenario), replay:SCENARIO.yaml (that scenario's timeline), "
        "udp://127.0.0.1:5005 (Kinect bridge, schema v1) or ros2:[KEY=VALUE,...] (ROS4HRI over DDS)",
    )
    _env_option(
        p,
        "--robot",
        required=True,
        help="sim (in process), nao://HOST[:PORT] (a NAO over libqi, port 9559) "
        "or ros2:[KEY=VALUE,...] (HeadYaw on /joint_angles or a JointState topic over DDS; docs/ros2.md)",
    )
    p.add_argument(
        "--hz", type=number(float, high=100.0, **POSITIVE), help="decisions per second (default: params runtime.hz, 10)"
    )
    p.add_argument(
        "--duration",
        type=number(float, high=1e7, **POSITIVE),
        help="stop after this many seconds of loop time (default: the replay's length, or until SIGTERM / Ctrl-C)",
    )
    p.add_argument(
        "--top-k",
        type=number(int, low=1, high=64),
        default=1,
        help="k > 1: of the k most probable classes, turn to the one "
        "nearest the head's heading (default: %(default)s, the most probable)",
    )
    p.add_argument("--log", help="JSON lines, one per step: features, probabilities, class, yaw, latencies")
    p.add_argument(
        "--max-speed",
        type=number(float, high=1000.0, **POSITIVE),
        help="head speed limit, deg/s (default: params runtime.max_speed_deg_s)",
    )
    _env_option(p, "--bind", help="address the UDP listener binds (default: 127.0.0.1)")
    _env_option(
        p,
        "--status-file",
        help="JSON status of the last step, for a HEALTHCHECK (python -m gazemimic.runtime.health PATH)",
    )
    p.add_argument(
        "--speed",
        type=number(float, high=1000.0, **POSITIVE),
        default=1.0,
        help="replay only: run this many times faster than real time",
    )

    p = add(
        "package", _cmd_package, "build the robot runtime image (docker, podman or buildah) with one exported model"
    )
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

    def image_extras(text: str) -> tuple[str, ...]:
        from gazemimic.packaging.extras import parse_extras  # standard library only

        try:
            return parse_extras(text)
        except GazemimicError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    image_extras.__name__ = "extras"
    p.add_argument(
        "--extras",
        type=image_extras,
        default="runtime",
        help="the pyproject extras the image installs, a comma list with runtime among them: runtime,ros2 "
        "is the ROS 2 variant (Cyclone DDS; docs/ros2.md), tagged <prefix>:<version>-<scenario>-ros2 "
        "(default: %(default)s)",
    )

    p = add(
        "base-image", _cmd_base_image, "make the local Debian base image (debootstrap bookworm, python3) and import it"
    )
    p.add_argument("--out", required=True, help="folder for its root filesystem tarball and base-image.json")
    p.add_argument("--ref", help="image name (default: localhost/gazemimic-base:bookworm)")
    p.add_argument("--mirror", help="Debian mirror (default: this machine's apt mirror, else deb.debian.org)")
    p.add_argument("--rebuild", action="store_true", help="debootstrap again even when the image or tarball exists")

    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        datefmt="%H:%M:%S",
    )
    try:
        rc = args.handler(args)
    except GazemimicError as exc:
        print(f"gazemimic {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"gazemimic {args.command}: interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
