"""The decision loop: every step, perception -> the room's features -> 30-step window -> ONNX -> class ->
target yaw -> smoothing -> robot; one JSON line per step in the log.

Clock (`runtime.clock`, the system's unless one is given, so that a test can drive the loop's time):
step k is due at start + k * step_s / speed (absolute deadlines, so the loop does not drift;
`speed` > 1 replays faster than real time, for tests). Loop time t = k * step_s is what the
perception, the smoothing and the log see. A step that starts late is still run (catch-up) unless
the loop is more than `MAX_CATCHUP_S` of wall time behind, in which case the missed steps are skipped
and counted (`skipped` in the log and the status file).

Decisions:
* fewer than `window` steps of perception so far: the head rests ahead (0 deg);
* a full window: the model's class -> its centre (`card.class_centres_deg`); with `top_k` > 1, of
  the k most probable classes that have at least `top_k_min_ratio` of the best class's probability,
  the one whose centre is nearest to where the head is heading is taken (fewer needless head turns);
* perception silent for more than `silence_timeout_s`: the window is emptied (it would describe a
  scene no longer seen), the head holds its target for `silence_hold_s`, then eases back ahead. When
  perception comes back after a dropout shorter than the window, the head keeps the model's last
  target while the window refills (`refilling`), so that a tracker's glitch does not make the robot
  look away and back; after a longer one it rests ahead (`filling`), as at the start.

A model whose card names an `attention_output` (the pointer) also says what it attends to: both
outputs come from the same session run, and the log records the attended entity (argmax, a name of
`card.attention_names`, "unknown" when the attention is not finite) and its probability. With
`runtime.aim: entity` (the default) the head then goes to that entity's live direction (a person's
azimuth in this step's features, an object's from the card's room, 0 for "ahead"), not to the class's
centre: people judge a robot's gaze by whether it looks at them, and a NAO has no eyes to make up the
rest of a head turn (issue #26 §2). The class stays the guard: an attended entity more than
`aim_margin_deg` outside the chosen class's bin, an absent person or an unknown attention gives the
bin's centre, as `aim: class` (and every model without attention) always does. The log says which
set each step's target (`aim`). With aim entity, a robot with a tilt joint (`pitch_limit_deg`: NAO's
HeadPitch, ros2: `pitch_joint=`) and a source that knows heights (Kinect UDP, ROS 2: `elevation_deg`), the
head also tilts to the attended entity's height (a person's head, a seen object), seen from
`runtime.head_height_m`, within `max_pitch_deg`; level for "ahead", a class aim, or an entity of unknown
height (the replay's scenario has none). The same smoothing and speed limit apply. Entities whose attention is within
ATTENTION_TIE of the most attended one are a tie, and the tie goes to the entity nearest the head's
target (then the leftmost, then by name): never to the one listed first, so that a room with its
entities listed in another order logs the same entity (#27 case 14).
"""

from __future__ import annotations

import contextlib
import gc
import json
import logging
import math
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np

from gazemimic.config import RuntimeParams
from gazemimic.errors import GazemimicError
from gazemimic.runtime.card import ModelCard
from gazemimic.runtime.clock import Clock, SystemClock
from gazemimic.runtime.features import RingBuffer
from gazemimic.runtime.onnx_session import open_session
from gazemimic.runtime.smoothing import NAO_HEAD_YAW_LIMIT_DEG, HeadSmoother, viewer_to_robot_rad

log = logging.getLogger("gazemimic.loop")

MAX_CATCHUP_S = 0.5
STATUS_INTERVAL_S = 0.25
REPORT_INTERVAL_S = 1.0  # the robot's own status channel (ROS 2 /diagnostics)


class Decider:
    """The ONNX model: one (1, window, n_features) window -> class probabilities -> a class."""

    def __init__(self, onnx_path: Path, card: ModelCard, *, top_k: int = 1, top_k_min_ratio: float = 0.5):
        try:
            self.session = open_session(onnx_path)
        except Exception as exc:  # noqa: BLE001 - onnxruntime raises its own types
            raise GazemimicError(f"{onnx_path}: onnxruntime cannot load the model: {exc}") from None
        inputs = {i.name: i for i in self.session.get_inputs()}
        outputs = [o.name for o in self.session.get_outputs()]
        if card.input_name not in inputs or card.output_name not in outputs:
            raise GazemimicError(
                f"{onnx_path}: expected input '{card.input_name}' and output '{card.output_name}', "
                f"the model has {list(inputs)} -> {outputs}"
            )
        # the pointer's second output: what it attends to (entities, then "ahead"); "" for the others
        self.attention_name = card.attention_output or None
        self.attention_names = list(card.attention_names)
        if self.attention_name is not None:
            if self.attention_name not in outputs:
                raise GazemimicError(
                    f"{onnx_path}: its card names the attention output '{self.attention_name}', the model has {outputs}"
                )
            if not self.attention_names:
                raise GazemimicError(f"{onnx_path}: its card names an attention output but no attention_names")
        self._outputs = [card.output_name] + ([self.attention_name] if self.attention_name else [])
        self._direction_of = None
        kinds = {e.get("id"): e.get("kind") for e in card.layout.get("entities", []) if isinstance(e, dict)}
        # the attention columns that are the room's objects: a source that sees objects places them
        self._objects = {n: i for i, n in enumerate(self.attention_names) if kinds.get(n) == "object"}
        if self.attention_name:
            try:
                self._direction_of = attention_directions(card.layout, self.attention_names)
            except (AttributeError, TypeError, ValueError, OverflowError):  # a layout that is not the export's
                self._direction_of = None  # ties then go by name
        shape = inputs[card.input_name].shape
        fixed_ok = lambda dim, want: not isinstance(dim, int) or dim == want  # noqa: E731 - symbolic dims pass
        if len(shape) != 3 or not fixed_ok(shape[1], card.window) or not fixed_ok(shape[2], len(card.feature_names)):
            raise GazemimicError(
                f"{onnx_path}: input shape {shape}, the card says (batch, {card.window}, {len(card.feature_names)})"
            )
        self.input_name, self.output_name = card.input_name, card.output_name
        self.centres = np.asarray(card.class_centres_deg, dtype=np.float64)
        self.edges = np.asarray(card.class_edges_deg, dtype=np.float64)
        if top_k < 1:
            raise GazemimicError("--top-k must be at least 1")
        self.top_k = min(top_k, len(self.centres))
        self.min_ratio = top_k_min_ratio
        warm = np.zeros((1, card.window, len(card.feature_names)), dtype=np.float32)
        for _ in range(3):  # onnxruntime allocates on its first runs: not in the first real decision
            out, att = self.infer(warm)
        if out.shape != (len(self.centres),):
            raise GazemimicError(
                f"{onnx_path}: {out.shape[0]} outputs per window, the card has {len(self.centres)} classes"
            )
        if att is not None and att.shape != (len(self.attention_names),):
            raise GazemimicError(
                f"{onnx_path}: attention of shape {att.shape} per window, its card names "
                f"{len(self.attention_names)} entities (attention_names)"
            )

    @property
    def has_attention(self) -> bool:
        return self.attention_name is not None

    def infer(self, batch: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(class probabilities, attention or None) of one window: one session run for both outputs."""
        outs = self.session.run(self._outputs, {self.input_name: batch})
        return outs[0][0], (outs[1][0] if len(outs) > 1 else None)

    def directions(self, features: np.ndarray | None, objects: dict[str, float] | None = None) -> np.ndarray | None:
        """The direction (deg) of each attention column in this step's `features` (`attention_directions`;
        NaN for an absent person), or None without a usable layout or features. `objects`: the room's
        objects a source sees now (azimuth deg), which replace the card's places; an object it does not
        see is NaN, absent (None: the card's places). Read once a decision: the attended entity, the aim
        and the candidates all take it."""
        if self._direction_of is None or features is None:
            return None
        out = self._direction_of(np.asarray(features, dtype=np.float64))
        if objects is not None:
            for name, i in self._objects.items():
                az = objects.get(name)
                out[i] = float(az) if az is not None and math.isfinite(az) else math.nan
        return out

    def _unseen(self, directions: np.ndarray | None) -> np.ndarray | None:
        """The room objects of no direction this step (not seen by a source that sees objects)."""
        if directions is None or not self._objects:
            return None
        mask = np.zeros(len(self.attention_names), dtype=bool)
        idx = list(self._objects.values())
        mask[idx] = ~np.isfinite(directions[idx])
        return mask if mask.any() else None

    def attended(
        self, attention: np.ndarray | None, directions: np.ndarray | None = None, toward_deg: float | None = None
    ) -> tuple[str | None, float | None]:
        """(name, probability) of the most attended entity, a tie going to the entity nearest `toward_deg`
        (`directions`: this step's, from `directions`); ("unknown", None) for an attention that is not
        finite or not a probability; (None, None) without one."""
        return attended_entity(attention, self.attention_names, directions, toward_deg, never=self._unseen(directions))

    def aim(
        self, cls: int, attention: np.ndarray | None, directions: np.ndarray | None, margin_deg: float
    ) -> tuple[float, str | None, float | None, str]:
        """(target deg, attended name, its probability, "entity" or "class") for class `cls`: the attended
        entity's direction (of this step's `directions`) when it lies within `margin_deg` of the class's
        bin, else the bin's centre."""
        centre = float(self.centres[cls])
        name, p_att = self.attended(attention, directions, centre)
        if name is None or name == UNKNOWN or directions is None:
            return centre, name, p_att, "class"
        direction = float(directions[self.attention_names.index(name)])
        lo, hi = float(self.edges[cls]) - margin_deg, float(self.edges[cls + 1]) + margin_deg
        if math.isfinite(direction) and lo <= direction <= hi:
            return direction, name, p_att, "entity"
        return centre, name, p_att, "class"

    def candidates(self, attention: np.ndarray | None, directions: np.ndarray | None) -> list[tuple[str, float, float]]:
        """(name, attention, direction deg or NaN) of every attention column this step, for a robot that shows
        them (ROS 2 markers); [] without a finite attention."""
        if attention is None or not np.all(np.isfinite(attention)):
            return []
        if directions is None:
            directions = np.full(len(self.attention_names), np.nan)
        return [(n, float(a), float(d)) for n, a, d in zip(self.attention_names, attention, directions)]

    def choose(self, proba: np.ndarray, heading_deg: float) -> int:
        best = int(np.argmax(proba))
        if self.top_k <= 1:
            return best
        order = np.argsort(-proba)[: self.top_k]
        candidates = [int(c) for c in order if proba[c] >= self.min_ratio * proba[best]]
        return min(candidates, key=lambda c: (abs(self.centres[c] - heading_deg), -proba[c]))


UNKNOWN = "unknown"  # the attended entity of a non-finite attention
# Attention this close to the most attended entity's is a tie: two people the model cannot tell apart
# (the same distance from ahead, both idle) differ only in float rounding, which follows list order.
ATTENTION_TIE = 1e-3


def attention_directions(layout: dict, names: list[str]) -> Callable[[np.ndarray], np.ndarray] | None:
    """A function of one step's features -> the direction (deg) of each attention column (`names`: the
    entities, then "ahead" at 0): a person's from its azimuth column (azimuth / 90, see data/scene.py;
    NaN while its presence column, if it has one, says absent), an object's fixed one from the card's
    layout. None when the layout does not name every column."""
    entities = {e.get("id"): e for e in layout.get("entities", []) if isinstance(e, dict)}
    columns = layout.get("columns", [])
    source = np.full(len(names), -1, dtype=np.intp)  # the feature column of a person's azimuth
    here = np.full(len(names), -1, dtype=np.intp)  # ... and of its presence
    fixed = np.zeros(len(names), dtype=np.float64)
    for i, name in enumerate(names):
        ent = entities.get(name)
        if ent is None:
            if name != "ahead":
                return None
            continue
        if ent.get("kind") == "person":
            own = [j for j in ent.get("columns", []) if type(j) is int and 0 <= j < len(columns)]
            az = [j for j in own if columns[j].get("kind") == "azimuth"]
            present = [j for j in own if columns[j].get("kind") == "present"]
            if az:
                source[i] = az[0]
            if present:
                here[i] = present[0]
        else:
            direction = ent.get("azimuth_deg") or 0.0
            if type(direction) not in (int, float) or not math.isfinite(direction):
                return None  # a card's layout is data: an unusable one leaves ties to the names
            fixed[i] = float(direction)
    read, known = source >= 0, here >= 0

    def directions(features: np.ndarray) -> np.ndarray:
        out = fixed.copy()
        if features.size > int(max(source.max(initial=-1), here.max(initial=-1))):
            out[read] = features[source[read]] * 90.0
            absent = np.zeros(len(names), dtype=bool)
            absent[known] = features[here[known]] < 0.5
            out[absent] = np.nan
        return out

    return directions


def attended_entity(
    attention: np.ndarray | None,
    names: list[str],
    directions: np.ndarray | None = None,
    toward_deg: float | None = None,
    never: np.ndarray | None = None,
) -> tuple[str | None, float | None]:
    """The most attended entity of an attention vector as (its name in `names`, its probability);
    ("unknown", None) when the vector is not finite, not in [0, 1] or not as long as `names`; (None,
    None) for None. Entities within ATTENTION_TIE of the most attended one are a tie, which goes to
    the one whose `directions` entry is nearest `toward_deg`, then to the leftmost, then by name.
    `never` (a mask over `names`): entities that are not there (an object the room has but perception
    does not see), never the answer."""
    if attention is None:
        return None, None
    a = np.asarray(attention, dtype=np.float64).ravel()
    if a.size == 0 or a.size != len(names) or not np.all(np.isfinite(a)):
        return UNKNOWN, None
    best = float(a.max())
    if not 0.0 <= best <= 1.0 + 1e-6 or float(a.min()) < -1e-6:
        return UNKNOWN, None
    if never is not None and len(never) == a.size and not bool(np.all(never)):
        a = np.where(never, -1.0, a)
        best = float(a.max())
    tied = [int(i) for i in np.flatnonzero(a >= best - ATTENTION_TIE)]
    if directions is None or len(directions) != a.size:
        i = min(tied, key=lambda j: names[j])
        return names[i], min(float(a[i]), 1.0)
    # an entity of unknown direction (an absent person) goes after every one whose direction is known
    where = [float(d) if math.isfinite(d) else math.inf for d in directions]
    if toward_deg is not None and math.isfinite(toward_deg):
        i = min(tied, key=lambda j: (abs(where[j] - toward_deg), where[j], names[j]))
    else:
        i = min(tied, key=lambda j: (where[j], names[j]))
    return names[i], min(float(a[i]), 1.0)


class StatusWriter:
    """The last step, as a small JSON file replaced atomically (for a container HEALTHCHECK:
    `python -m gazemimic.runtime.health PATH`)."""

    def __init__(self, path: Path | None, clock: Clock):
        self.path = Path(path) if path else None
        self.clock = clock
        self.failed = False
        self._last = -math.inf
        if self.path:
            self.path.parent.mkdir(parents=True, exist_ok=True)

    def due(self) -> bool:
        return self.path is not None and self.clock.monotonic() - self._last >= STATUS_INTERVAL_S

    def write(self, status: dict) -> None:
        if not self.path:
            return
        self._last = self.clock.monotonic()
        tmp = self.path.with_name(self.path.name + f".{os.getpid()}.tmp")
        try:
            tmp.write_text(json.dumps(status), encoding="utf-8")
            os.replace(tmp, self.path)
        except OSError as exc:  # a full disk, a folder removed: the head goes on; the health check sees it age
            with contextlib.suppress(OSError):
                tmp.unlink(missing_ok=True)
            if not self.failed:
                log.warning("cannot write the status file %s (%s): the loop goes on", self.path, exc.strerror or exc)
            self.failed = True
        else:
            if self.failed:
                log.info("the status file %s is written again", self.path)
            self.failed = False


class StepLog:
    """The --log file, one JSON line a step. A write that fails (a full disk) stops the log with one
    warning and never stops the loop: the head is the robot's, the log only a record (#27 case 8).

    With `max_bytes`, a log that reaches it is renamed to `<name>.1` (replacing the one before) and a new
    one begun, so that a robot that runs for months keeps at most twice that on disk; an existing log is
    kept the same way at start, so that a restarted container (a unit that restarts on failure) keeps the
    log of the run that failed."""

    def __init__(self, path: Path, max_bytes: int | None = None):
        self.path = path
        self.max_bytes = max_bytes
        self.lines = 0
        self.lost = 0
        self.rotations = 0
        self._bytes = 0
        self._f: TextIO | None = None
        if max_bytes is not None and path.is_file() and path.stat().st_size > 0:
            self._rotate()
        else:
            self._f = path.open("w", encoding="utf-8", buffering=1)

    def _rotate(self) -> None:
        if self._f is not None:
            self._f.close()
        self._f = None
        os.replace(self.path, self.path.with_name(self.path.name + ".1"))
        self._f = self.path.open("w", encoding="utf-8", buffering=1)
        self._bytes = 0
        self.rotations += 1

    def write(self, line: str) -> None:
        if self._f is None:
            self.lost += 1
            return
        try:
            if self.max_bytes is not None and self._bytes and self._bytes + len(line) > self.max_bytes:
                self._rotate()
            assert self._f is not None  # _rotate reopens it or raises
            self._f.write(line)
            self._bytes += len(line)
            self.lines += 1
        except OSError as exc:
            self.lost += 1
            log.warning(
                "cannot write the log %s after %d lines (%s): logging stops, the loop goes on",
                self.path,
                self.lines,
                exc.strerror or exc,
            )
            self.close()

    def close(self) -> None:
        f, self._f = self._f, None
        if f is not None:
            try:
                f.close()
            except OSError:  # the last buffered line could not be flushed either
                pass


@dataclass
class LoopSummary:
    steps: int = 0
    skipped: int = 0
    decisions: int = 0
    max_late_ms: float = 0.0
    wall_s: float = 0.0
    stopped_by: str = ""
    latency_ms: dict = field(default_factory=dict)
    log_lost: int = 0  # steps the --log could not record (a full disk)


def _r(x: float | None, nd: int = 4):
    return None if x is None or not math.isfinite(x) else round(float(x), nd)


class RobotLoop:
    def __init__(
        self,
        card: ModelCard,
        decider: Decider,
        perception,
        robot,
        params: RuntimeParams | None = None,
        *,
        step_s: float | None = None,
        speed: float = 1.0,
        duration_s: float | None = None,
        max_speed_deg_s: float | None = None,
        log_path: Path | None = None,
        log_max_bytes: int | None = None,
        status_path: Path | None = None,
        stop: threading.Event | None = None,
        keep_timings: bool = False,
        clock: Clock | None = None,
    ):
        self.card = card
        self.clock = clock or SystemClock()
        self.p = params or RuntimeParams()
        self.decider = decider
        self.perception = perception
        self.robot = robot
        self.step_s = float(step_s or card.step_s)
        if speed <= 0:
            raise GazemimicError("--speed must be positive")
        self.speed = float(speed)
        self.duration_s = duration_s
        self.smoother = HeadSmoother(
            max_speed_deg_s or self.p.max_speed_deg_s,
            min(self.p.max_yaw_deg, float(getattr(robot, "yaw_limit_deg", NAO_HEAD_YAW_LIMIT_DEG))),
            min_move_s=self.p.min_move_s,
            deadband_deg=self.p.deadband_deg,
        )
        self.ring = RingBuffer(card.window, len(card.feature_names))
        self.aim_entity = self.p.aim == "entity" and decider.has_attention
        # tilt (#26 §2): with aim entity, a robot with a tilt joint and a source that knows heights
        self._elevation_of = getattr(perception, "elevation_deg", None)
        pitch_limit = min(self.p.max_pitch_deg, float(getattr(robot, "pitch_limit_deg", 0.0) or 0.0))
        self.tilt: HeadSmoother | None = None
        if self.aim_entity and self._elevation_of is not None and pitch_limit > 0:
            self.tilt = HeadSmoother(
                max_speed_deg_s or self.p.max_speed_deg_s,
                pitch_limit,
                min_move_s=self.p.min_move_s,
                deadband_deg=self.p.deadband_deg,
            )
        self._pitch_target = 0.0
        self._identity = getattr(perception, "identity", None)  # a live source's sensor ids
        self._seen_objects = getattr(perception, "object_directions", None)  # a source that sees objects
        self._look_at = getattr(robot, "look_at", None) if decider.has_attention else None
        self._report = getattr(robot, "report", None)
        self._reported = -math.inf
        if self.p.aim == "entity" and not decider.has_attention:
            log.info("aim entity: the model has no attention output; the head goes to class centres")
        self.log_path = Path(log_path) if log_path else None
        self.log_max_bytes = log_max_bytes
        self.status = StatusWriter(status_path, self.clock)
        self.stop = stop or threading.Event()
        self.summary = LoopSummary()
        self._target = 0.0
        self._silent = False
        self._silence_last: float | None = None  # loop time of the last perception before a silence
        self._model_target: float | None = None  # the last target the model set
        self._refill_target: float | None = None  # kept while the window refills after a short dropout
        self.keep_timings = keep_timings
        self.timings: list[tuple] = []  # (lateness s, decision s, ONNX s) per step, when keep_timings

    # --- one step ---

    def _step(self, k: int, t: float, late_s: float, out) -> None:
        p = self.p
        t0 = time.perf_counter()
        resync = self.robot.take_resync()
        if resync is not None:
            self.smoother.reset(resync)
            self._target = self.smoother.yaw
        self.perception.poll(t)
        t1 = time.perf_counter()
        feats = self.perception.features()
        t2 = time.perf_counter()
        last = self.perception.last_update
        age = math.inf if last is None else t - last
        proba = None
        attention = None
        cls = None
        name = p_att = aimed = directions = None
        if age > p.silence_timeout_s or feats is None:
            if not self._silent:
                self._silence_last = last  # the last perception before the silence
                if last is not None:
                    log.warning("perception silent for %.1f s: holding the head, then easing back ahead", age)
            self._silent = True
            self.ring.clear()
            if last is not None and age <= p.silence_timeout_s + p.silence_hold_s:
                state = "hold"
            else:
                state = "ease" if last is not None else "waiting"
                self._target = self._pitch_target = 0.0
        else:
            if self._silent:
                # a dropout shorter than the window: the head keeps its last target while the window refills,
                # rather than swinging ahead and back (#26 §1)
                gap = math.inf if self._silence_last is None else t - self._silence_last
                short = self._model_target is not None and gap < self.ring.window * self.step_s
                self._refill_target = self._model_target if short else None
                if last is not None:
                    log.info(
                        "perception back after %.1f s of silence; refilling the window%s",
                        gap,
                        ", the head keeping its target" if short else "",
                    )
            self._silent = False
            self.ring.push(feats)
            if self.ring.full:
                proba, attention = self.decider.infer(self.ring.batch())
                cls = self.decider.choose(proba, self.smoother.goal)
                if self.decider.has_attention:
                    seen = None if self._seen_objects is None else self._seen_objects()
                    directions = self.decider.directions(feats, seen)
                if self.aim_entity:
                    self._target, name, p_att, aimed = self.decider.aim(cls, attention, directions, p.aim_margin_deg)
                else:
                    self._target, aimed = float(self.decider.centres[cls]), "class"
                    if self.decider.has_attention:
                        name, p_att = self.decider.attended(attention, directions, self._target)
                state = "model"
                self.summary.decisions += 1
                self._model_target, self._refill_target = self._target, None
                if self.tilt is not None and self._elevation_of is not None:  # the attended entity's height, or level
                    up = self._elevation_of(name) if aimed == "entity" and name not in (None, UNKNOWN) else None
                    self._pitch_target = 0.0 if up is None else float(up)
            elif self._refill_target is not None:
                state = "refilling"
                self._target = self._refill_target
            else:
                state = "filling"
                self._target = self._pitch_target = 0.0
        # the sensor's id of the attended person (a ROS4HRI body id), for the log and a robot that says whom
        # it looks at (ROS 2: hri_msgs/Gaze); None for an object, "ahead", or a source without ids (replay)
        who = self._identity(name) if self._identity is not None and name not in (None, UNKNOWN) else None
        if self._look_at is not None and state == "model":
            self._look_at(name, who, self.decider.candidates(attention, directions))
        t3 = time.perf_counter()
        yaw = self.smoother.step(self._target, self.step_s)
        pitch = None
        if self.tilt is None:
            self.robot.command(yaw, t, self.step_s / self.speed)
        else:
            pitch = self.tilt.step(self._pitch_target, self.step_s)
            self.robot.command(yaw, t, self.step_s / self.speed, pitch_deg=pitch)
        t4 = time.perf_counter()
        decision_s = t4 - t1
        if self.keep_timings:
            self.timings.append((late_s, decision_s, t3 - t2))
        if out is not None:
            rec = {
                "step": k,
                "t": round(t, 3),
                "wall": round(self.clock.wall(), 4),
                "late_ms": round(late_s * 1e3, 3),
                "state": state,
                "features": [round(float(v), 4) for v in feats] if feats is not None else None,
                "proba": [round(float(v), 5) for v in proba] if proba is not None else None,
                "class": cls,
                "aim": aimed,
                "target_deg": round(self._target, 3),
                "yaw_deg": round(yaw, 4),
                "head_yaw_rad": round(viewer_to_robot_rad(yaw), 6),
                "perception_age_s": _r(age, 3),
                "robot_connected": bool(getattr(self.robot, "connected", True)),
                "skipped": self.summary.skipped,
                "latency_ms": {
                    "perception": round((t1 - t0) * 1e3, 4),
                    "features": round((t2 - t1) * 1e3, 4),
                    "onnx": round((t3 - t2) * 1e3, 4) if proba is not None else None,
                    "command": round((t4 - t3) * 1e3, 4),
                    "decision": round(decision_s * 1e3, 4),
                },
            }
            if pitch is not None:  # the head's tilt (deg, + = up) toward the attended entity's height
                rec["pitch_target_deg"], rec["pitch_deg"] = round(self._pitch_target, 3), round(pitch, 4)
            if self.decider.has_attention:  # the pointer: what it attends to (null before a decision)
                rec["attended"] = name
                if self._identity is not None:
                    rec["attended_id"] = who
                rec["attention_p"] = None if p_att is None else round(p_att, 5)
            out.write(json.dumps(rec) + "\n")
        if self.status.due():
            self.status.write(self._status(k, t, state, age))
        if self._report is not None and self.clock.monotonic() - self._reported >= REPORT_INTERVAL_S:
            self._reported = self.clock.monotonic()
            self._report(self._status(k, t, state, age))  # a robot that reports to its own side (ROS 2)

    def _status(self, k: int, t: float, state: str, age: float, stopped: bool = False) -> dict:
        stats = {}
        if hasattr(self.perception, "stats"):
            stats = self.perception.stats()
        return {
            "pid": os.getpid(),
            "step": k,
            "t": round(t, 3),
            "wall_time": self.clock.wall(),
            "state": state,
            "stopped": stopped,
            "skipped": self.summary.skipped,
            "perception_age_s": _r(age, 3),
            "robot": self.robot.name,
            "robot_connected": bool(getattr(self.robot, "connected", True)),
            "perception": stats,
        }

    def _open_log(self) -> StepLog | None:
        return StepLog(self.log_path, self.log_max_bytes) if self.log_path else None

    # --- the clock ---

    def run(self, paced: bool = True) -> LoopSummary:
        """Step until the end. `paced=False` steps through loop time as fast as the model answers, with
        no step ever skipped: for scoring a replay offline (`gazemimic responses --model`)."""
        period = self.step_s / self.speed
        duration = self.duration_s
        if getattr(self.perception, "duration_s", None) is not None:  # a replay ends with its scenario
            duration = min(duration or math.inf, self.perception.duration_s)
        n_max = None if duration is None else int(round(duration / self.step_s))
        out = self._open_log()
        # Everything loaded so far (modules, the scenario, the model) lives as long as the loop: out of
        # the collector's way, so that a full collection cannot pause a step.
        gc.collect()
        gc.freeze()
        clock = self.clock
        start = clock.monotonic()
        k = 0
        t = 0.0
        self.summary.stopped_by = "stop"
        try:
            while not self.stop.is_set():
                if n_max is not None and k >= n_max:
                    self.summary.stopped_by = "end of replay" if duration != self.duration_s else "duration"
                    break
                due = start + k * period
                now = clock.monotonic()
                if not paced:
                    due = now
                elif now < due:
                    if clock.wait(self.stop, due - now):
                        break
                    now = clock.monotonic()
                late = now - due
                if late > MAX_CATCHUP_S:
                    skip = int(late // period)
                    log.warning("loop %.0f ms behind: skipping %d step(s)", late * 1e3, skip)
                    k += skip
                    self.summary.skipped += skip
                    continue
                t = k * self.step_s
                self._step(k, t, late, out)
                self.summary.steps += 1
                self.summary.max_late_ms = max(self.summary.max_late_ms, late * 1e3)
                k += 1
                if getattr(self.perception, "finished", False):
                    self.summary.stopped_by = "perception finished"
                    break
        finally:
            gc.unfreeze()
            self.summary.wall_s = clock.monotonic() - start
            if out is not None:
                out.close()
                self.summary.log_lost = out.lost
            self.status.write(self._status(k, t, "stopped", math.nan, stopped=True))
        return self.summary
