"""Perception sources: what the robot perceives at each step, as the model's scene features (the room's columns).

* `replay:PATH` (`ReplaySource`): a scenario's own timeline as the robot would perceive it; the
  features are exactly the rows of the scene matrix (`gazemimic.data.scene`). A bare `replay:` (or
  `replay`) replays the scenario the model card carries, so the container needs no scenario file.
* `udp://HOST:PORT` (`UdpSource`): Kinect bridge messages (schema v1, docs/kinect_messages.md), one
  datagram per sensor frame, turned into a `PerceptionFrame` by the Kinect adapter (`rules`), into the
  room's entity state by `people.SceneTracker` and into features by `features`. Of one sender only: the
  first whose frame is valid (or one of `runtime.udp_allow_from`), until it has been silent for
  `silence_timeout_s`; any other sender's datagrams are counted per sender and dropped unread.
* `ros2:[KEY=VALUE,...]` (`gazemimic.runtime.ros2.source.Ros2Source`, the `ros2` extra): ROS4HRI
  bodies, TF and voices over DDS, turned into a `PerceptionFrame` of their own for the same tracker
  (docs/ros2.md).

`gazemimic.runtime.sources.open_perception` picks one by its `--perception` spec.

The loop calls `poll(t)` once per step (t = loop time in seconds), then reads `features()` and
`last_update` (the loop time of the last perception, for the silence timeout). A source never blocks.
"""

from __future__ import annotations

import logging
import socket
import time
from collections import Counter, deque
from pathlib import Path

import numpy as np

from gazemimic.config import RuntimeParams
from gazemimic.data.scenario import Scenario, load_scenario
from gazemimic.data.scene import feature_matrix, scene_state
from gazemimic.errors import GazemimicError
from gazemimic.runtime.features import FeatureBuilder
from gazemimic.runtime.messages import MAX_MESSAGE_BYTES, MessageError, parse_message
from gazemimic.runtime.people import SceneTracker
from gazemimic.runtime.rules import RulesEngine

log = logging.getLogger("gazemimic.perception")

INVALID_LOG_INTERVAL_S = 5.0
DRAIN_BUDGET_S = 0.02  # wall time one step may spend reading and parsing datagrams
# The queue is emptied every step (a 2 MiB buffer holds ~2,500 tiny datagrams), so that a backlog is
# never acted on step after step as if it were fresh; the cap keeps a sustained flood from stalling a step.
DRAIN_MAX = 8192
LOOPBACK = ("127.0.0.1", "localhost", "::1")
MAX_FOREIGN_SENDERS = 32  # senders counted by name in the status; any beyond are "others"
# A frame whose clock runs ahead of the loop's by more than this since the sender's last valid frame is
# implausible (one `t: 1e9` would otherwise age every track at once). A sender whose clock really stepped
# keeps running ahead: it then sends no valid frame for silence_timeout_s, and is taken again as a new one.
MAX_CLOCK_LEAD_S = 2.0


def _sender(addr: tuple) -> str:
    host, port = addr[0], addr[1]
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"


def _check_features(sc: Scenario, feature_names: list[str], source: str) -> None:
    ours, theirs = list(sc.feature_names), list(feature_names)
    if ours != theirs:
        i = next((i for i, (a, b) in enumerate(zip(ours, theirs)) if a != b), min(len(ours), len(theirs)))
        raise GazemimicError(
            f"{source}: the scenario's feature columns differ from the model card's at column {i} "
            f"({ours[i] if i < len(ours) else 'none'} vs {theirs[i] if i < len(theirs) else 'none'})"
        )


class ReplaySource:
    name = "replay"

    def __init__(self, scenario: Scenario | str | Path, feature_names: list[str] | None = None):
        self.sc = scenario if isinstance(scenario, Scenario) else load_scenario(Path(scenario))
        if feature_names is not None:
            _check_features(
                self.sc, feature_names, f"replay:{scenario if not isinstance(scenario, Scenario) else self.sc.name}"
            )
        self.state = scene_state(self.sc)
        self.matrix = feature_matrix(self.state)
        self.step_s = self.sc.step_s
        self.last_update: float | None = None
        self._k = 0

    @property
    def duration_s(self) -> float:
        return self.sc.duration_s

    def poll(self, t: float) -> None:
        self._k = int(round(t / self.step_s))
        if self._k < len(self.matrix):
            self.last_update = t

    def features(self) -> np.ndarray | None:
        return self.matrix[self._k] if 0 <= self._k < len(self.matrix) else None

    @property
    def finished(self) -> bool:
        return self._k >= len(self.matrix)

    def stats(self) -> dict:
        return {"step": self._k}

    def close(self) -> None:
        pass


class TrackedSource:
    """A source whose perception frames go to a SceneTracker (`self.scene`) and whose features a
    FeatureBuilder (`self.builder`) makes from the tracker's step, only when a frame came in since
    (`self._dirty`)."""

    scene: SceneTracker
    builder: FeatureBuilder
    _dirty: bool = False
    _features: np.ndarray | None = None

    def identity(self, entity: str) -> str | None:
        """The sensor's id (a Kinect or ROS4HRI body id) of the person in `entity`'s slot now, or None."""
        return self.scene.body_of(entity)

    def object_directions(self) -> dict[str, float] | None:
        """The room objects this source sees now and their azimuths; None: the room file's places."""
        return self.scene.object_directions()

    def elevation_deg(self, entity: str) -> float | None:
        """How far above the head's horizontal `entity` is now (deg, + = up; runtime.head_height_m is where the
        head is), or None where the source does not know (nobody there, an object at the room file's place)."""
        return self.scene.elevation_deg(entity, self.scene.p.head_height_m)

    def features(self) -> np.ndarray | None:
        if self._dirty:
            step = self.scene.step()
            self._features = None if step is None else self.builder.build(step)
            self._dirty = False
        return self._features


class UdpSource(TrackedSource):
    name = "udp"
    finished = False

    def __init__(
        self,
        host: str,
        port: int,
        scenario: Scenario,
        params: RuntimeParams | None = None,
        *,
        max_bytes: int = MAX_MESSAGE_BYTES,
    ):
        self.p = params or RuntimeParams()
        self.rules = RulesEngine(scenario, self.p)  # the Kinect adapter and the tracker
        self.scene = self.rules.scene
        self.builder = FeatureBuilder(scenario)
        self.max_bytes = max_bytes
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self.sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            self.sock.bind((host, port))
        except OSError as exc:
            self.sock.close()
            raise GazemimicError(f"udp://{host}:{port}: cannot listen: {exc}") from None
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self.last_update: float | None = None
        self.valid = 0
        self.invalid = 0
        self.stale = 0  # read but never parsed: newer datagrams had come in by the same step
        self.allow_from = frozenset(self.p.udp_allow_from)
        self.sender: str | None = None  # "host:port" whose frames are read, from its first valid frame
        self.foreign: Counter = Counter()  # datagrams of any other sender, per sender
        self.foreign_total = 0
        self._clock: tuple[float, float] | None = None  # (frame t, loop t) of the sender's last valid frame
        self.reasons: Counter = Counter()
        self._features: np.ndarray | None = None
        self._dirty = False
        self._invalid_since_log = 0
        self._last_log = -1e9
        self._last_reason = ""
        self._stale_since_log = 0
        self._last_stale_log = -1e9

    def _drop(self, reason: str) -> None:
        self.invalid += 1
        self._invalid_since_log += 1
        key = reason.split(":")[0][:40]
        self.reasons[key] += 1
        self._last_reason = reason
        now = time.monotonic()
        if now - self._last_log >= INVALID_LOG_INTERVAL_S:
            log.warning(
                "dropped %d invalid Kinect message(s) (%d in all); last: %s",
                self._invalid_since_log,
                self.invalid,
                reason,
            )
            self._last_log, self._invalid_since_log = now, 0

    def poll(self, t: float) -> None:
        start = time.perf_counter()
        self._release_silent_sender(t)
        # Everything queued is read, but only the newest datagrams are parsed: the step acts on the
        # newest frame, and a backlog costs one recv per datagram, not a parse and a rules update.
        newest: deque[tuple[bytes, str]] = deque(maxlen=self.p.udp_max_per_step)
        kept = 0
        for _ in range(DRAIN_MAX):
            try:
                data, addr = self.sock.recvfrom(self.max_bytes + 1)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:  # e.g. ICMP errors surfacing on the socket
                self._drop(f"socket: {exc}")
                continue
            sender = _sender(addr)
            refused = self._refusal(sender, addr[0])
            if refused is not None:
                self._foreign(sender, refused)
            elif len(data) > self.max_bytes:
                self._drop(f"size: over {self.max_bytes} bytes")
            else:
                newest.append((data, sender))
                kept += 1
            if time.perf_counter() > start + DRAIN_BUDGET_S / 2:
                break
        stale = kept - len(newest)
        frames = []
        # newest first, so that running out of time loses only the oldest; a rules update costs about
        # what a parse does, so parsing gets half the time left and the updates the other half
        now = time.perf_counter()
        parse_deadline = now + max(0.0, start + DRAIN_BUDGET_S - now) / 2
        while newest:
            data, sender = newest.pop()
            try:
                frames.append((parse_message(data), sender))
            except MessageError as exc:
                self._drop(str(exc))
            if time.perf_counter() > parse_deadline:
                break
        self._skip(stale + len(newest))
        for frame, sender in reversed(frames):  # in arrival order: the rules measure motion over the frames' t
            if self.sender is not None and sender != self.sender:
                # a second sender in the same step as the one that took the lock
                self._foreign(sender, f"the listener takes {self.sender}'s")
                continue
            if not self._plausible_clock(frame.t, t):
                continue
            if self.rules.update(frame):
                self.valid += 1
                self._clock = (frame.t, t)
                if self.sender is None:
                    self.sender = sender
                    log.info("Kinect frames from %s: the listener takes no other sender's frames now", sender)
                # Unless a flood outran the drain, the last step emptied the queue, so this frame came in
                # since: perception is fresh now, and once the sender stops its age grows from this step.
                self.last_update = t
                self._dirty = True

    # --- one sender (#27 case 4): a second body source or a second clock would steer the head ----------

    def _refusal(self, sender: str, host: str) -> str | None:
        """Why this sender's datagrams are not read, or None when they are."""
        if self.allow_from and host not in self.allow_from:
            return "not in runtime.udp_allow_from"
        if self.sender is not None and sender != self.sender:
            return f"the listener takes {self.sender}'s"
        return None

    def _foreign(self, sender: str, why: str) -> None:
        self.foreign_total += 1
        key = sender if sender in self.foreign or len(self.foreign) < MAX_FOREIGN_SENDERS else "others"
        self.foreign[key] += 1
        if self.foreign[key] == 1:
            log.warning("dropping Kinect datagrams from %s (%s); counted in the status's perception.foreign", key, why)

    def _plausible_clock(self, frame_t: float, t: float) -> bool:
        if self._clock is None:
            return True
        lead = (frame_t - self._clock[0]) - (t - self._clock[1])
        if lead <= MAX_CLOCK_LEAD_S:
            return True
        self._drop(f"t: {lead:.1f} s ahead of the sender's last frame in loop time (at most {MAX_CLOCK_LEAD_S:g} s)")
        return False

    def _release_silent_sender(self, t: float) -> None:
        """A bridge that restarted comes back from another port, or with its clock stepped: once the sender
        has sent no valid frame for silence_timeout_s, the next one that does is taken, with its clock."""
        if self.sender is None or self.last_update is None or t - self.last_update <= self.p.silence_timeout_s:
            return
        log.warning(
            "Kinect sender %s silent for %.1f s: the next sender with a valid frame is taken",
            self.sender,
            t - self.last_update,
        )
        self.sender = None
        self._clock = None  # a new sender (or the same one, its clock stepped) brings its own clock

    def _skip(self, n: int) -> None:
        if n <= 0:
            return
        self.stale += n
        self._stale_since_log += n
        now = time.monotonic()
        if now - self._last_stale_log >= INVALID_LOG_INTERVAL_S:
            log.warning(
                "skipped %d stale Kinect message(s) (%d in all): more were queued in one step than "
                "runtime.udp_max_per_step (%d) or %.0f ms allow; acting on the newest",
                self._stale_since_log,
                self.stale,
                self.p.udp_max_per_step,
                DRAIN_BUDGET_S * 1e3,
            )
            self._last_stale_log, self._stale_since_log = now, 0

    def stats(self) -> dict:
        return {
            "valid": self.valid,
            "invalid": self.invalid,
            "stale": self.stale,
            "reasons": dict(self.reasons),
            "sender": self.sender,
            "foreign": self.foreign_total,
            "foreign_senders": dict(self.foreign),
            **{f"rules_{k}": v for k, v in self.rules.counts.items()},
        }

    def close(self) -> None:
        self.sock.close()
