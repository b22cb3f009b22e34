"""`gazemimic robot`: wire a verified model, a perception source and a robot target into the loop.

Imports numpy, onnxruntime, qi (for nao:// only), rclpy or cyclonedds (for ros2: only), pydantic/pyyaml and the
standard library — never torch, Lightning, MLflow or pandas (tests/runtime/test_imports.py checks it).
"""

from __future__ import annotations

import json
import logging
import signal
import threading
from dataclasses import dataclass
from pathlib import Path

from pydantic import ValidationError

from gazemimic.config import RuntimeParams, read_yaml, traced, validation_message
from gazemimic.data.scenario import Scenario, check_scenario
from gazemimic.errors import GazemimicError
from gazemimic.runtime.card import ModelCard, verified_card
from gazemimic.runtime.clock import Clock
from gazemimic.runtime.endpoints import parse_endpoint
from gazemimic.runtime.loop import Decider, LoopSummary, RobotLoop
from gazemimic.runtime.robots import DEFAULT_NAO_PORT, NaoRobot, SimRobot
from gazemimic.runtime.sources import open_perception

log = logging.getLogger("gazemimic.robot")


def load_runtime_params(path: Path | str | None) -> RuntimeParams:
    """The `runtime:` section of params.yaml when the file exists, else the defaults (the runtime
    container ships no params.yaml). Other sections are not read, so they need not validate here."""
    if path is None or not Path(path).exists():
        log.debug("no %s: runtime defaults", path)
        return RuntimeParams()
    raw = read_yaml(Path(path))
    section = (raw or {}).get("runtime") if isinstance(raw, dict) else None
    try:
        params = RuntimeParams.model_validate(section or {})
    except ValidationError as exc:
        raise GazemimicError(validation_message(f"{path}: runtime", exc)) from None
    return traced(params, "runtime")


def card_scenario(card: ModelCard) -> Scenario:
    if not card.scenario_spec:
        raise GazemimicError(f"model card of scenario '{card.scenario}' carries no scenario_spec: re-export the model")
    try:
        sc = Scenario.model_validate(card.scenario_spec)
    except ValidationError as exc:
        raise GazemimicError(validation_message("model card scenario_spec", exc)) from None
    check_scenario(sc, "model card scenario_spec")
    if sc.feature_names != list(card.feature_names):
        raise GazemimicError("model card: feature_names differ from its scenario's features")
    return sc


def open_robot(spec: str, params: RuntimeParams, max_speed_deg_s: float | None = None, ros_args: tuple[str, ...] = ()):
    if spec == "sim":
        return SimRobot(params.max_yaw_deg)
    if spec.startswith("nao://"):
        host, port = parse_endpoint(
            spec, "nao", option="--robot", example="nao://192.168.1.10:9559", default_port=DEFAULT_NAO_PORT
        )
        try:
            return NaoRobot(host, port, params, max_speed_deg_s=max_speed_deg_s)
        except ImportError:
            raise GazemimicError("nao:// needs libqi's Python bindings: pip install 'gazemimic[runtime]'") from None
    if spec == "ros2" or spec.startswith("ros2:"):
        from gazemimic.runtime.ros2.robot import Ros2Robot  # its middleware is imported when it starts
        from gazemimic.runtime.ros2.spec import parse_robot

        return Ros2Robot(parse_robot(spec), params, max_speed_deg_s=max_speed_deg_s, ros_args=ros_args)
    raise GazemimicError(f"--robot {spec}: expected sim, nao://HOST:PORT or ros2:[KEY=VALUE,...]")


def build_loop(
    model: Path,
    perception: str,
    robot: str,
    params: RuntimeParams,
    *,
    hz: float | None = None,
    duration_s: float | None = None,
    top_k: int = 1,
    log_path: Path | None = None,
    log_max_mb: float | None = None,
    max_speed_deg_s: float | None = None,
    bind: str | None = None,
    status_path: Path | None = None,
    speed: float = 1.0,
    stop: threading.Event | None = None,
    keep_timings: bool = False,
    clock: Clock | None = None,
    ros_args: tuple[str, ...] = (),
) -> RobotLoop:
    card = verified_card(Path(model))  # sha256 checked before onnxruntime sees the file
    sc = card_scenario(card)
    hz = hz or params.hz
    if abs(hz * card.step_s - 1.0) > 1e-6:
        log.warning(
            "--hz %g differs from the model's %g Hz (step_s %g): the window then spans %.1f s, not %.1f s",
            hz,
            1 / card.step_s,
            card.step_s,
            card.window / hz,
            card.window * card.step_s,
        )
    decider = Decider(Path(model), card, top_k=top_k, top_k_min_ratio=params.top_k_min_ratio)
    source = open_perception(perception, sc, card.feature_names, params, bind, ros_args)
    if speed != 1.0 and source.name != "replay":
        source.close()
        raise GazemimicError("--speed applies to replay: perception only (live perception runs in real time)")
    try:
        target = open_robot(robot, params, max_speed_deg_s, ros_args)
    except GazemimicError:
        source.close()
        raise
    loop = RobotLoop(
        card,
        decider,
        source,
        target,
        params,
        step_s=1.0 / hz,
        speed=speed,
        duration_s=duration_s,
        max_speed_deg_s=max_speed_deg_s,
        log_path=log_path,
        log_max_bytes=None if log_max_mb is None else int(log_max_mb * 1e6),
        status_path=status_path,
        stop=stop,
        keep_timings=keep_timings,
        clock=clock,
    )
    if hasattr(target, "bind_stop"):  # a ROS 2 node's lifecycle shutdown ends the run as SIGTERM does
        target.bind_stop(loop.stop)
    return loop


def run_loop(loop: RobotLoop, paced: bool = True) -> LoopSummary:
    """Run until the duration, the end of a replay, Ctrl-C or SIGTERM; the robot is always closed
    (head ahead, stiffness released, autonomous life restored)."""
    previous = {}

    def on_signal(signum, _frame):
        log.info("%s: stopping", signal.Signals(signum).name)
        loop.summary.stopped_by = signal.Signals(signum).name
        loop.stop.set()

    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGINT):
            previous[sig] = signal.signal(sig, on_signal)
    try:
        loop.robot.start()
        summary = loop.run(paced=paced)
        if loop.stop.is_set() and summary.stopped_by in ("", "stop"):
            summary.stopped_by = "stop"
    finally:
        try:
            loop.robot.close()
        finally:
            loop.perception.close()
            for sig, handler in previous.items():
                signal.signal(sig, handler)
    return summary


@dataclass(frozen=True)
class RobotOptions:
    """What `gazemimic robot` was asked for; the CLI has range-checked every number (None: the params'
    or the replay's own value)."""

    model: Path
    perception: str
    robot: str
    params_path: Path | None = None
    hz: float | None = None
    duration_s: float | None = None
    top_k: int = 1
    aim: str | None = None
    log_path: Path | None = None
    log_max_mb: float | None = None
    max_speed_deg_s: float | None = None
    bind: str | None = None
    status_path: Path | None = None
    speed: float = 1.0
    ros_args: tuple[str, ...] = ()  # what follows --ros-args (a ros2: node's remappings and parameters)


def check_output_file(path: Path | None, option: str) -> None:
    """An output the loop writes as it goes must be a regular file (or not exist yet) in a folder that
    exists: one line before anything starts, rather than an open() that blocks on a FIFO for ever or a
    traceback at the first step."""
    if path is None:
        return
    if path.exists() and not path.is_file():
        raise GazemimicError(f"{option} {path}: not a regular file")
    if not path.parent.is_dir():
        raise GazemimicError(f"{option} {path}: no folder {path.parent}")


def run_robot(opts: RobotOptions) -> int:
    if opts.ros_args and not any(s == "ros2" or s.startswith("ros2:") for s in (opts.perception, opts.robot)):
        raise GazemimicError("--ros-args: only a ros2: perception or robot takes them (the ROS 2 node's arguments)")
    check_output_file(opts.log_path, "--log")
    check_output_file(opts.status_path, "--status-file")
    params = load_runtime_params(opts.params_path)
    if opts.max_speed_deg_s is not None:
        if opts.max_speed_deg_s <= 0:
            raise GazemimicError("--max-speed must be positive")
        params = params.model_copy(update={"max_speed_deg_s": float(opts.max_speed_deg_s)})
    if opts.aim is not None:
        params = RuntimeParams.model_validate({**params.model_dump(), "aim": opts.aim})
    loop = build_loop(
        opts.model,
        opts.perception,
        opts.robot,
        params,
        hz=opts.hz,
        duration_s=opts.duration_s,
        top_k=opts.top_k,
        log_path=opts.log_path,
        log_max_mb=opts.log_max_mb,
        max_speed_deg_s=opts.max_speed_deg_s,
        bind=opts.bind,
        status_path=opts.status_path,
        speed=opts.speed,
        ros_args=opts.ros_args,
    )
    log.info(
        "robot loop: %s -> %s at %g Hz (x%g), model %s",
        opts.perception,
        opts.robot,
        1 / loop.step_s,
        loop.speed,
        opts.model,
    )
    summary = run_loop(loop)
    stats = loop.robot.stats()
    log.info(
        "robot loop done: %d steps (%d skipped, max %.1f ms late), %d decisions, stopped by %s; robot %s",
        summary.steps,
        summary.skipped,
        summary.max_late_ms,
        summary.decisions,
        summary.stopped_by,
        json.dumps(stats),  # one JSON object, for whoever reads the log with a program
    )
    if summary.log_lost:  # the head ran on; the record a user asked for is short: say so in the exit status
        log.error(
            "the log %s holds %d of %d steps: it could not be written on",
            opts.log_path,
            summary.steps - summary.log_lost,
            summary.steps,
        )
        return 1
    if loop.robot.name == "nao" and summary.steps and stats.get("connections") == 0:
        log.error(
            "the robot %s was never reached: none of %d commands was sent (%s)",
            opts.robot,
            stats.get("commands", summary.steps),
            stats.get("last_error") or "no connection",
        )
        return 1
    return 0
