"""`--perception ros2:`: people from ROS4HRI (REP-155) -> the runtime's `PerceptionFrame`, over an rclpy
node or bare DDS (`transport.py`).

Each step (`poll`) reads what came in since the last one, without blocking:

* `{bodies}/tracked` (hri_msgs/IdsList): the tracked body ids. A new list is what makes perception
  fresh; when its publisher goes, the loop's silence handling holds the head, then eases it ahead.
  So it does when the list goes on but none of its bodies can be located (TF stopped: counted as
  `ids_without_positions`), rather than the model steering the head on an empty room.
* `/tf`, `/tf_static` (tf2_msgs/TFMessage): the frames `body_<id>` (and `head_<id>` where published)
  are located in the robot's frame (`frame=`, x ahead, y left, z up): a person's position (the head
  where `head_<id>` is published, else the body) and place on the floor (the body).
  A body with no path to that frame, a TF older than `tf_timeout` by its header stamp (not by when it
  arrived), one stamped in the future, or a non-finite one is not seen; of two transforms of a frame,
  the newer stamp holds, whichever arrives last.
* `{bodies}/<id>/skeleton2d` (hri_msgs/Skeleton2D, where published): the arms, lifted from
  normalised image coordinates to metres at the body's distance (the camera's `hfov`/`vfov`), for the
  skeleton's gestures (`rules.SkeletonGestures`: pointing, waving, arms crossed); without one, the
  gestures are unknown (None), not guessed from invented arms.
* `{voices}/tracked` + `{voices}/<id>/is_speaking` (std_msgs/Bool): a voice speaks for the body of its
  person (below), else for the body of the same id, each voice on its own (two at once are both
  speaking); a speaking voice with neither but a TF frame `voice_<id>` is a sound at that azimuth
  (`people.SceneTracker` puts it on the person near it, or on the room's nearest sounding object).
* `{persons}/tracked` (hri_msgs/IdsList) + `{persons}/<id>/body_id`, `voice_id` (std_msgs/String,
  latched: read reliable + transient local, so a late joiner gets them): the person-level association
  of REP-155, kept while the person is tracked (`persons.Persons`).
* `{stimuli}` (std_msgs/String, JSON `{"entity": ID, "stimulus": NAME, "on": true|false}`): the
  scenario's objects' stimuli (door opens, phone rings); an `on` holds until its `off`, at most
  `STIMULUS_MAX_S`.
* the objects' places: the model card's room file's (`objects=room`, as for UDP), or with `objects=tf`
  the TF frame `object_<id>` of each of the room's objects: one whose frame is not seen (none, stale,
  not finite) is absent, and the model's attention never goes to it.

All of it becomes one `PerceptionFrame` per step and goes through `people.SceneTracker` +
`FeatureBuilder`, the sensor-neutral half that the Kinect path shares, with the same silence
handling. Bounded: at most `runtime.max_people` people per frame (those whose voice speaks, those
already seen, then the ones nearest ahead), `MAX_CANDIDATES` located per step, per-id readers for at
most `max_people` skeletons, `max_people` + `MORE_VOICES` voices and `MAX_PERSONS` persons (created at most
`NEW_READERS_PER_STEP` a step, all kinds together), keep-last histories, and a wall-time budget per
step for decoding.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from collections import Counter

import numpy as np

from gazemimic.config import RuntimeParams
from gazemimic.data.scenario import Scenario
from gazemimic.errors import GazemimicError
from gazemimic.runtime.features import FeatureBuilder
from gazemimic.runtime.messages import MAX_NAME_CHARS
from gazemimic.runtime.people import SceneTracker
from gazemimic.runtime.perception import TrackedSource
from gazemimic.runtime.perception_frame import PerceptionFrame, Person, SeenObject, azimuth_deg, base_to_camera
from gazemimic.runtime.ros2 import transport
from gazemimic.runtime.ros2.hri import SK, SKELETON_POINTS
from gazemimic.runtime.ros2.persons import FIELDS, MAX_PERSONS, Persons, valid_ids
from gazemimic.runtime.ros2.spec import PERCEPTION_LIVE, PerceptionSpec, perception_items, with_items
from gazemimic.runtime.ros2.tf import TfBuffer
from gazemimic.runtime.rules import SkeletonGestures, room_objects_xz

log = logging.getLogger("gazemimic.perception")

DRAIN_BUDGET_S = 0.02
MAX_CANDIDATES = 64
MORE_VOICES = 8  # is_speaking readers beyond one for each person kept: newcomers'
MAX_TRACKED_IDS = 4096  # ids of one IdsList looked at (the rest are counted and ignored)
MAX_TRANSFORMS_PER_MSG = 1024
NEW_READERS_PER_STEP = 2
STIMULUS_MAX_S = 30.0
# /tf is taken by a thread of its own every TF_POLL_S, oldest first, so that a busy tree (thousands of
# messages a second) is read whole; the keep-last history holds what comes in between two takes, and a
# take is at most TF_TAKE messages (the rest wait for the next)
TF_DEPTH = 4096
TF_POLL_S = 0.02
TF_TAKE = 1024
FUTURE_STAMP_S = 0.5  # a transform stamped further ahead than this of our clock is refused
SPEAKING_TIMEOUT_S = 2.0  # an is_speaking=true of a voice no longer in {voices}/tracked lasts this long
LOG_INTERVAL_S = 5.0
# where a Skeleton2D's arms are lifted to when it has no hips: the neck, this far above body_<id>
SHOULDER_UP_M = 0.5
ARMS = ("shoulder_left", "shoulder_right", "elbow_left", "elbow_right", "hand_left", "hand_right")


class Ros2Source(TrackedSource):
    name = "ros2"
    finished = False

    def __init__(
        self,
        spec: PerceptionSpec,
        scenario: Scenario,
        params: RuntimeParams | None = None,
        ros_args: tuple[str, ...] = (),
    ):
        self.p = params or RuntimeParams()
        self.scene = SceneTracker(scenario, self.p)
        self.gestures = SkeletonGestures(self.p, room_objects_xz(scenario))
        self.builder = FeatureBuilder(scenario)
        self.stimulus_keys = set(self.scene.stimulus_keys)
        # the /tf thread and the loop's step share the buffer and the counts
        self._lock = threading.Lock()
        self._tf_stop = threading.Event()
        self._tf_thread: threading.Thread | None = None
        self.t = transport.acquire(spec.transport, spec.domain, spec.config, ros_args)
        self.m = m = self.t.messages
        self._closed = False
        try:
            # the node's perception.* parameters (their start-up values may differ from the spec's)
            values = self.t.parameters("perception", perception_items(spec), set(PERCEPTION_LIVE), self._reconfigure)
            self.spec = spec = with_items(spec, values)
            self.r_tracked = self.t.reader(f"{spec.bodies}/tracked", m.IdsList, 10)
            self.r_tf = self.t.reader("/tf", m.TFMessage, TF_DEPTH)
            self.r_tf_static = self.t.reader("/tf_static", m.TFMessage, 100, latched=True)
            self.r_voices = self.t.reader(f"{spec.voices}/tracked", m.IdsList, 10)
            self.r_persons = self.t.reader(f"{spec.persons}/tracked", m.IdsList, 10)
            self.r_stimuli = self.t.reader(spec.stimuli, m.String, 64)
        except Exception:
            self.close()
            raise
        self.tf = TfBuffer()
        self.last_update: float | None = None
        self.tracked: list[str] = []
        self.voices: set[str] = set()
        self._voices_at = -math.inf
        self._skeleton_readers: dict[str, transport.Reader] = {}
        self._voice_readers: dict[str, transport.Reader] = {}
        self._person_readers: dict[tuple[str, str], transport.Reader] = {}  # (person, "body_id" | "voice_id")
        self._voice_body: dict[str, str] = {}  # from the persons, refreshed each step
        self._skeletons: dict[str, tuple] = {}  # id -> (received, points)
        self._speaking: dict[str, tuple] = {}  # voice id -> (received, bool)
        self._stimuli: dict[tuple[str, str], float] = {}  # (entity, stimulus) -> on since
        self._kept: list[str] = []
        self._features: np.ndarray | None = None
        self._dirty = False
        self.counts: Counter = Counter()
        self._last_log = -math.inf
        self._logged: Counter = Counter()
        self.persons = Persons(self._count)
        self._tf_thread = threading.Thread(target=self._read_tf, name="gazemimic-ros2-tf", daemon=True)
        self._tf_thread.start()

    # --- the middleware ---

    def _reconfigure(self, values: dict[str, str]) -> str | None:
        """A `ros2 param set` of perception.*: taken from the next step, or refused with the reason."""
        try:
            spec = with_items(self.spec, values)
        except GazemimicError as exc:
            return str(exc)
        with self._lock:
            self.spec = spec
        return None

    def _per_id(self, name: str, kind, depth: int, latched: bool = False) -> transport.Reader:
        return self.t.reader(name, kind, depth, latched=latched, cached=False)

    def _take(self, reader: transport.Reader, n: int, deadline: float | None = None) -> list:
        out: list = []
        while True:
            try:
                got = reader.take(min(n, 8) if deadline is not None else n)
            except AttributeError:  # closed under us (the /tf thread at close)
                raise
            except Exception as exc:  # noqa: BLE001 - a sample that does not decode
                self._count("undecodable", str(exc))
                return out
            out.extend(got)
            if not got or deadline is None or len(out) >= n or time.perf_counter() > deadline:
                return out

    def _count(self, reason: str, detail: str = "") -> None:
        self.counts[reason] += 1
        self._logged[reason] += 1
        now = time.monotonic()
        if now - self._last_log >= LOG_INTERVAL_S:
            log.warning(
                "ros2: ignored %s (in all %s)%s",
                dict(self._logged),
                dict(self.counts),
                f"; last: {detail}" if detail else "",
            )
            self._last_log, self._logged = now, Counter()

    # --- one step ---

    def _read_tf(self) -> None:
        """The /tf thread: every TF_POLL_S, what came in since, oldest first, into the buffer."""
        while not self._tf_stop.wait(TF_POLL_S):
            try:
                msgs = self._take(self.r_tf, TF_TAKE)
            except AttributeError:  # closed under us
                return
            if msgs:
                with self._lock:
                    try:
                        self._transforms(msgs, False, self.t.now(), time.monotonic())
                    except Exception as exc:  # noqa: BLE001 - a bug here must not end the thread silently
                        self._count("tf_error", repr(exc))

    def _transforms(self, msgs: list, static: bool, wall: float, now: float) -> None:
        for msg in msgs:
            self.counts["tf_messages"] += 1
            transforms = msg.transforms
            if len(transforms) > MAX_TRANSFORMS_PER_MSG:
                self._count("transforms_over_limit")
                transforms = transforms[:MAX_TRANSFORMS_PER_MSG]
            for ts in transforms:
                held = now if static else self._held_at(ts.header.stamp, wall, now)
                if held is None:
                    continue
                tr, q = ts.transform.translation, ts.transform.rotation
                if not self.tf.set(
                    ts.header.frame_id, ts.child_frame_id, (tr.x, tr.y, tr.z), (q.x, q.y, q.z, q.w), held, static
                ):
                    self._count("invalid_transform", f"{ts.header.frame_id} -> {ts.child_frame_id}")

    def poll(self, t: float) -> None:
        with self._lock:
            self._poll(t)

    def _poll(self, t: float) -> None:
        start = time.perf_counter()
        now = time.monotonic()
        deadline = start + DRAIN_BUDGET_S
        fresh = False
        lists = self._take(self.r_tracked, 10)
        if lists:
            fresh = True
            self.tracked = valid_ids(lists[-1].ids, MAX_TRACKED_IDS, self._count, "tracked")
        self._transforms(self._take(self.r_tf_static, 100, deadline), True, self.t.now(), now)
        voice_lists = self._take(self.r_voices, 10)
        if voice_lists:
            self.voices = set(valid_ids(voice_lists[-1].ids, MAX_TRACKED_IDS, self._count, "voice"))
            self._voices_at = now
        person_lists = self._take(self.r_persons, 10)
        if person_lists:
            self.persons.track(valid_ids(person_lists[-1].ids, MAX_TRACKED_IDS, self._count, "person"))
        for msg in self._take(self.r_stimuli, 64, deadline + DRAIN_BUDGET_S / 2):
            self._stimulus(msg.data, now)
        self._manage_readers()
        for body, reader in self._skeleton_readers.items():
            got = self._take(reader, 5)
            if got:
                self._skeletons[body] = (now, got[-1].skeleton)
        for voice, reader in self._voice_readers.items():
            got = self._take(reader, 5)
            if got:
                self._speaking[voice] = (now, bool(got[-1].data))
        for (person, field), reader in self._person_readers.items():
            got = self._take(reader, 4)
            if got:
                self.persons.associate(person, field, got[-1].data)
        self._voice_body = self.persons.voice_bodies()
        if fresh:
            frame = self._frame(t, now)
            if self.tracked and not frame.people:
                # ids still listed, no position for any of them (TF stopped): perception that stops in part is
                # silence, so the head holds and then eases, rather than the model steering on an empty room
                self.counts["ids_without_positions"] += 1
            elif self.scene.update(frame):
                self.counts["frames"] += 1
                self.last_update = t
                self._dirty = True

    def _held_at(self, header_stamp, wall: float, now: float) -> float | None:
        """When a /tf transform holds, on our monotonic clock, by its header stamp against the transport's ROS
        time (`wall`: the wall clock, so both PCs' clocks must agree, e.g. by NTP; or the node's /clock with
        use_sim_time, a rosbag replay's); None for one stamped more than
        tf_timeout in the past (stale) or more than FUTURE_STAMP_S ahead (refused), each counted. An
        unstamped one (0) holds when it arrives (counted: tf2 would take it as the latest)."""
        stamp = float(header_stamp.sec) + float(header_stamp.nanosec) * 1e-9
        if stamp == 0.0:
            self.counts["tf_unstamped"] += 1
            return now
        age = wall - stamp
        if age > self.spec.tf_timeout_s:
            self.counts["tf_stale_stamp"] += 1
            return None
        if age < -FUTURE_STAMP_S:
            self.counts["tf_future_stamp"] += 1
            return None
        return now - max(age, 0.0)

    def identity(self, entity: str) -> str | None:
        """The ROS4HRI id of the person in `entity`'s slot: the person's id where a person manager links one
        to the body (REP-155), else the body id; None when nobody is there."""
        body = self.scene.body_of(entity)
        return None if body is None else self.persons.person_of(body) or body

    def _stimulus(self, data: str, now: float) -> None:
        try:
            raw = json.loads(data) if len(data) <= 4096 else None
        except ValueError:
            raw = None
        if (
            not isinstance(raw, dict)
            or not isinstance(raw.get("entity"), str)
            or not isinstance(raw.get("stimulus"), str)
            or not isinstance(raw.get("on"), bool)
            or not 0 < len(raw["entity"]) <= MAX_NAME_CHARS
            or not 0 < len(raw["stimulus"]) <= MAX_NAME_CHARS
        ):
            self._count("bad_stimulus", data[:80])
            return
        key = (raw["entity"], raw["stimulus"])
        if key not in self.stimulus_keys:
            self._count("unknown_stimulus", f"{key}")
            return
        if raw["on"]:
            self._stimuli.setdefault(key, now)
        else:
            self._stimuli.pop(key, None)

    def _manage_readers(self) -> None:
        """Per-id readers follow who is kept and tracked. New ones share one budget a step (each costs
        a discovery round): voices first, those that can speak for a kept body ahead of the rest, then
        the persons' ids (what makes a voice reach a body), then the skeletons."""
        spec, kept = self.spec, set(self._kept)
        theirs = [v for v, b in self._voice_body.items() if b in kept]
        listed = sorted(self.voices)
        # the voices of kept bodies, then every listed voice (a newcomer who speaks is heard), then the kept
        # bodies' own ids (stacks that list no voices)
        want_voice = list(dict.fromkeys([*theirs, *(v for v in listed if v in kept), *listed, *self._kept]))[
            : self.p.max_people + MORE_VOICES
        ]
        want_person = [(p, f) for p in self.persons.tracked[:MAX_PERSONS] for f in FIELDS]
        budget = NEW_READERS_PER_STEP
        budget -= _sync(
            self._voice_readers,
            want_voice,
            self._speaking.pop,
            lambda i: self._per_id(f"{spec.voices}/{i}/is_speaking", self.m.Bool, 5),
            budget,
        )
        budget -= _sync(
            self._person_readers,
            want_person,
            lambda _k, _d: None,
            lambda k: self._per_id(f"{spec.persons}/{k[0]}/{k[1]}", self.m.String, 1, latched=True),
            budget,
        )
        _sync(
            self._skeleton_readers,
            self._kept,
            self._skeletons.pop,
            lambda i: self._per_id(f"{spec.bodies}/{i}/skeleton2d", self.m.Skeleton2D, 5),
            budget,
        )

    # --- ROS4HRI -> one PerceptionFrame ---

    def _locate(self, frame: str, now: float):
        """`frame`'s origin in the robot's frame (REP-103), or None."""
        return self.tf.origin_in(self.spec.frame, frame, now, self.spec.tf_timeout_s)

    def _place(self, frame: str, now: float):
        """Where `frame` stands in the robot's frame: its origin where TF has a fresh path to it and it is not
        on the robot's own vertical axis (no direction there); else None."""
        p = self._locate(frame, now) if self.tf.has(frame) else None
        return None if p is None or math.hypot(p[0], p[1]) < 1e-3 else p

    def _frame(self, t: float, now: float) -> PerceptionFrame:
        kept = set(self._kept)
        speaking = self._speaking_voices(now)
        # whose voice speaks comes first (a newcomer who speaks is not cut off by the max_people already
        # kept), then those already kept, then the nearest ahead
        voiced = {self._voice_body.get(v, v) for v in speaking}
        order = sorted(
            (i for i in self.tracked if self.tf.has(f"body_{i}")), key=lambda i: (i not in voiced, i not in kept)
        )
        if len(order) < len(self.tracked):
            self.counts["bodies_without_tf"] += len(self.tracked) - len(order)
        located = {}
        for i in order[:MAX_CANDIDATES]:
            hip = self._place(f"body_{i}", now)
            if hip is None:
                self.counts["bodies_without_tf"] += 1
                continue
            located[i] = hip
        chosen = sorted(located, key=lambda i: (i not in voiced, i not in kept, abs(azimuth_deg(located[i]))))[
            : self.p.max_people
        ]
        if len(located) > self.p.max_people:
            self.counts["bodies_over_limit"] += len(located) - self.p.max_people
        self._kept = chosen
        heads = {}
        for i in chosen:
            head = self._locate(f"head_{i}", now) if self.tf.has(f"head_{i}") else None
            heads[i] = located[i] if head is None else head
        talking, sounds = set(), []
        for voice in speaking:
            body = next((b for b in (self._voice_body.get(voice), voice) if b in heads), None)
            if body is not None:
                talking.add(body)
                continue
            sound = self._voice_sound(voice, now)
            if sound is None:
                self.counts["speaking_unplaced"] += 1
            else:
                sounds.append(sound)
        cues = self._gestures(t, chosen, located, heads, now)
        people = tuple(
            Person(
                i,
                heads[i],
                ground=(located[i][0], located[i][1]),
                speaking=i in talking,
                **cues.get(i, {}),
            )
            for i in chosen
        )
        for key, since in list(self._stimuli.items()):
            if now - since > STIMULUS_MAX_S:
                del self._stimuli[key]
                self._count("stimulus_expired", f"{key}")
        objects = self._objects(now) if self.spec.objects == "tf" else None
        return PerceptionFrame(t, people, objects=objects, events=tuple(self._stimuli), sounds=tuple(sounds))

    def _speaking_voices(self, now: float) -> list[str]:
        """The voices speaking now: `is_speaking` true, and the voice still tracked (or its last true
        within `SPEAKING_TIMEOUT_S`)."""
        out = []
        for voice, (received, speaking) in sorted(self._speaking.items()):
            in_list = voice in self.voices and now - self._voices_at <= self.spec.tf_timeout_s * 4 + 1.0
            if speaking and (in_list or now - received <= SPEAKING_TIMEOUT_S):
                out.append(voice)
        return out

    def _objects(self, now: float) -> tuple[SeenObject, ...]:
        """The room's objects whose `object_<id>` frame is located now."""
        seen = []
        for obj in self.scene.objects:
            p = self._place(f"object_{obj.id}", now)
            if p is None:
                self.counts["objects_unseen"] += 1
            else:
                seen.append(SeenObject(obj.id, p))
        return tuple(seen)

    def _voice_sound(self, voice: str, now: float) -> float | None:
        """The azimuth (deg, + = right) a speaking voice with no kept body is heard at: its `voice_<id>`
        frame; None when there is none."""
        p = self._place(f"voice_{voice}", now)
        return None if p is None else azimuth_deg(p)

    def _gestures(self, t: float, chosen: list, located: dict, heads: dict, now: float) -> dict:
        """body -> its skeleton's gestures (rules.SkeletonGestures) for the bodies with a fresh, whole
        Skeleton2D; the others get none (unknown)."""
        floors = {i: base_to_camera(located[i])[::2] for i in chosen}  # camera (x, z): what can be pointed at
        skeletons = {}
        for i in chosen:
            sk = self._skeletons.get(i)
            if sk is None or now - sk[0] > self.spec.skeleton_timeout_s:
                self.counts["gestures_unknown"] += 1  # a body without a (fresh) skeleton: no arms are invented
                continue
            hip = base_to_camera(located[i])
            arms = lift_arms(sk[1], hip, self.spec.hfov_deg, self.spec.vfov_deg)
            if arms is None:
                self.counts["skeleton_incomplete"] += 1
                continue
            skeletons[i] = {"head": base_to_camera(heads[i]), "spine_base": hip, **arms}
            self.counts["gestures_from_skeleton"] += 1
        return self.gestures.observe(t, skeletons, floors)

    # --- the loop's side ---

    def stats(self) -> dict:
        return {
            **{k: int(v) for k, v in self.counts.items()},
            "tracked": len(self.tracked),
            "kept": list(self._kept),
            "persons": len(self.persons.tracked),
            "voice_bodies": dict(self._voice_body),
            **{f"tf_{k}": v for k, v in self.tf.counts.items()},
            **{f"scene_{k}": v for k, v in self.scene.counts.items()},
        }

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._tf_stop.set()
        if self._tf_thread is not None and self._tf_thread is not threading.current_thread():
            self._tf_thread.join(timeout=2.0)
        for name in ("r_tracked", "r_tf", "r_tf_static", "r_voices", "r_persons", "r_stimuli"):
            reader = self.__dict__.pop(name, None)
            if reader is not None:
                reader.close()
        for name in ("_skeleton_readers", "_voice_readers", "_person_readers"):
            for reader in self.__dict__.pop(name, {}).values():
                reader.close()
        self.t.release()


def _sync(readers: dict, wanted: list, drop, open_reader, budget: int) -> int:
    """Close the readers no longer wanted (dropping what they stored), open up to `budget` of the
    missing ones; returns how many were opened."""
    want = set(wanted)
    for gone in [k for k in readers if k not in want]:
        readers.pop(gone).close()
        drop(gone, None)
    new = 0
    for k in wanted:
        if k not in readers and new < budget:
            readers[k] = open_reader(k)
            new += 1
    return new


def _across(hip):
    d = math.hypot(hip[0], hip[2])
    right = (hip[2] / d, 0.0, -hip[0] / d)  # the viewer's right, across the line of sight

    def at(base, lateral: float, up: float):
        return (base[0] + right[0] * lateral, base[1] + up, base[2] + right[2] * lateral)

    return d, at


def lift_arms(points, hip, hfov_deg: float, vfov_deg: float) -> dict | None:
    """A Skeleton2D's arms (normalised image coordinates, x right, y down) in metres at the body's
    distance, in the plane across the line of sight through `hip`; None when a point is missing."""
    if len(points) != SKELETON_POINTS:
        return None

    def ok(k):
        q = points[SK[k]]
        return (
            math.isfinite(q.x)
            and math.isfinite(q.y)
            and -0.5 <= q.x <= 1.5
            and -0.5 <= q.y <= 1.5
            and not (q.x == 0 and q.y == 0)
        )

    hips = ok("hip_left") and ok("hip_right")
    if not all(ok(k) for k in ARMS) or not (hips or ok("neck")):
        return None
    d, at = _across(hip)
    sx = 2 * d * math.tan(math.radians(hfov_deg) / 2)
    sy = 2 * d * math.tan(math.radians(vfov_deg) / 2)
    if hips:
        hl, hr = points[SK["hip_left"]], points[SK["hip_right"]]
        u0, v0, anchor = (hl.x + hr.x) / 2, (hl.y + hr.y) / 2, hip
    else:
        u0, v0, anchor = points[SK["neck"]].x, points[SK["neck"]].y, at(hip, 0.0, SHOULDER_UP_M)
    return {k: at(anchor, (points[SK[k]].x - u0) * sx, -(points[SK[k]].y - v0) * sy) for k in ARMS}
