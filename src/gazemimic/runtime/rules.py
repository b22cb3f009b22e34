"""The Kinect adapter: Kinect bodies and the audio beam -> `PerceptionFrame`, and the Kinect path whole.

Pure (no I/O, no clock: time is the frames' own `t`), so the rules can be tested on recorded and
synthetic frames. `KinectAdapter.frame` turns each sensor frame (about 30 Hz) into the runtime's
sensor-neutral `perception_frame.PerceptionFrame`; `RulesEngine` is the Kinect path whole, the adapter
followed by `people.SceneTracker` (person slots, talking, entering, walking, conversation, object
stimuli: what needs no skeleton), whose step `features.FeatureBuilder` turns into the room's model inputs
with the training code's own `feature_matrix`.

What only a skeleton shows (thresholds in params.yaml `runtime:`; `SkeletonGestures`, which the ROS 2
source runs on a Skeleton2D's arms too):

* where a body is = its head (azimuth = atan2(x, z), degrees, + = right); its place on the floor = its
  hip (spine_base).
* waving: a hand above its shoulder with lateral oscillation (travel >= `waving_min_amplitude_m` and
  >= `waving_min_reversals` changes of direction within `waving_window_s`).
* pointing: an arm extended (elbow angle >= `pointing_elbow_deg`) and away from the body (raised
  >= `pointing_min_raise_deg` from hanging down); the room's object or other body nearest the arm's
  direction, within `pointing_target_max_deg`, is pointed at.
* arms crossed: each hand at the other arm's elbow.

The audio beam with confidence >= `speaking_confidence` is a sound at its angle: the tracker puts it on
the body within `speaking_max_deg` (speaking), or on the room's nearest sounding object when nobody is
near it. Object events of other sensors (`objects` in the message) pass on as events.
"""

from __future__ import annotations

import math
from collections import deque

from gazemimic.config import RuntimeParams
from gazemimic.data.scenario import Scenario
from gazemimic.runtime.messages import KinectFrame
from gazemimic.runtime.people import EntityStep, SceneTracker
from gazemimic.runtime.perception_frame import PerceptionFrame, Person, camera_to_base

ARMS_CROSSED_REACH_M = 0.2  # a hand this close to the other arm's elbow


# --- geometry -------------------------------------------------------------------------------------


def azimuth_deg(p) -> float:
    """Azimuth of a camera-space point in the robot's frame: degrees, 0 = ahead, + = right."""
    return math.degrees(math.atan2(p[0], p[2]))


def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _norm(v) -> float:
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def _angle_deg(u, v) -> float:
    nu, nv = _norm(u), _norm(v)
    if nu < 1e-9 or nv < 1e-9:
        return 0.0
    c = (u[0] * v[0] + u[1] * v[1] + u[2] * v[2]) / (nu * nv)
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def elbow_angle_deg(shoulder, elbow, hand) -> float:
    """180 = arm fully straight."""
    return _angle_deg(_sub(shoulder, elbow), _sub(hand, elbow))


def raise_angle_deg(shoulder, hand) -> float:
    """Angle of the shoulder->hand direction from hanging straight down: 0 = down, 90 = horizontal."""
    return _angle_deg(_sub(hand, shoulder), (0.0, -1.0, 0.0))


def _ground_angle_deg(direction_xz, to_xz) -> float:
    a = math.atan2(direction_xz[0], direction_xz[1])
    b = math.atan2(to_xz[0], to_xz[1])
    return abs(math.degrees((b - a + math.pi) % (2 * math.pi) - math.pi))


def count_reversals(values, threshold: float) -> int:
    """Changes of direction of a 1-D series, ignoring wiggles smaller than `threshold`."""
    if not values:
        return 0
    ref, direction, n = values[0], 0, 0
    lo = hi = values[0]
    for v in values[1:]:
        if direction == 0:
            lo, hi = min(lo, v), max(hi, v)
            if v - lo >= threshold:
                direction, ref = 1, v
            elif hi - v >= threshold:
                direction, ref = -1, v
        elif direction == 1:
            if v > ref:
                ref = v
            elif ref - v >= threshold:
                direction, ref, n = -1, v, n + 1
        else:
            if v < ref:
                ref = v
            elif v - ref >= threshold:
                direction, ref, n = 1, v, n + 1
    return n


# --- gestures from a skeleton (Kinect camera space: x right, y up, z ahead) -------------------------


class SkeletonGestures:
    """Waving, pointing (and at what) and arms crossed of the bodies that have a skeleton, frame by frame.
    Waving is judged over each hand's recent history; a body absent from a frame loses its history."""

    def __init__(self, params: RuntimeParams, objects_xz: dict[str, tuple[float, float]]):
        self.p = params
        self.objects_xz = objects_xz  # the room's objects on the floor (camera x, z)
        self.reset()

    def reset(self) -> None:
        self._hands: dict = {}  # id -> {"left": deque, "right": deque} of (t, above, lateral)

    def observe(self, t: float, skeletons: dict, floors: dict) -> dict:
        """id -> {waving, pointing, pointing_at, arms_crossed} for each body of `skeletons` (id -> joints);
        `floors` (id -> camera (x, z)) are every body's places, the skeleton-less too: what can be pointed at."""
        p = self.p
        horizon = p.waving_window_s + 0.5
        for gone in [i for i in self._hands if i not in skeletons]:
            del self._hands[gone]
        out = {}
        for body, j in skeletons.items():
            hands = self._hands.setdefault(body, {"left": deque(), "right": deque()})
            sl, sr = j["shoulder_left"], j["shoulder_right"]
            axis = (sr[0] - sl[0], sr[2] - sl[2])
            axis_n = math.hypot(*axis)
            axis = (axis[0] / axis_n, axis[1] / axis_n) if axis_n > 1e-6 else (1.0, 0.0)
            for side, shoulder in (("left", sl), ("right", sr)):
                hand = j[f"hand_{side}"]
                lateral = (hand[0] - shoulder[0]) * axis[0] + (hand[2] - shoulder[2]) * axis[1]
                hands[side].append((t, hand[1] > shoulder[1], lateral))
                while hands[side] and hands[side][0][0] < t - horizon:
                    hands[side].popleft()
            waving = {side: self._waving(hands[side], t) for side in ("left", "right")}
            pointing, target = False, None
            for side in ("left", "right"):
                if waving[side]:
                    continue
                arm = self._pointing(j, side)
                if arm is not None:
                    pointing = True
                    target = self._target(arm[0], arm[1], body, floors) or target
            out[body] = {
                "waving": any(waving.values()),
                "pointing": pointing,
                "pointing_at": target,
                "arms_crossed": (
                    _norm(_sub(j["hand_left"], j["elbow_right"])) < ARMS_CROSSED_REACH_M
                    and _norm(_sub(j["hand_right"], j["elbow_left"])) < ARMS_CROSSED_REACH_M
                ),
            }
        return out

    def _waving(self, history: deque, t: float) -> bool:
        p = self.p
        samples = [s for s in history if s[0] >= t - p.waving_window_s - 1e-6]
        if len(samples) < 3 or not samples[-1][1] or t - samples[0][0] < p.waving_window_s / 2:
            return False
        above = [s[2] for s in samples if s[1]]
        if len(above) < 0.7 * len(samples) or max(above) - min(above) < p.waving_min_amplitude_m:
            return False
        return count_reversals(above, p.waving_min_amplitude_m / 3) >= p.waving_min_reversals

    def _pointing(self, j: dict, side: str) -> tuple | None:
        """The arm's (origin xz, direction xz) if it points, else None."""
        shoulder, elbow, hand = j[f"shoulder_{side}"], j[f"elbow_{side}"], j[f"hand_{side}"]
        if elbow_angle_deg(shoulder, elbow, hand) < self.p.pointing_elbow_deg:
            return None
        if raise_angle_deg(shoulder, hand) < self.p.pointing_min_raise_deg:
            return None
        return (hand[0], hand[2]), (hand[0] - shoulder[0], hand[2] - shoulder[2])

    def _target(self, origin, direction, own_id, floors: dict):
        if math.hypot(*direction) < 0.05:  # pointing straight up or down: no direction on the floor
            return None
        candidates = {**self.objects_xz, **{body: xz for body, xz in floors.items() if body != own_id}}
        best, best_angle = None, self.p.pointing_target_max_deg
        for ent, xz in candidates.items():
            to = (xz[0] - origin[0], xz[1] - origin[1])
            if math.hypot(*to) < 1e-6:
                continue
            angle = _ground_angle_deg(direction, to)
            if angle <= best_angle:
                best, best_angle = ent, angle
        return best


def room_objects_xz(scenario: Scenario) -> dict[str, tuple[float, float]]:
    """The room file's objects on the floor, camera (x, z)."""
    return {
        e.id: (
            e.distance_m * math.sin(math.radians(e.azimuth_deg)),
            e.distance_m * math.cos(math.radians(e.azimuth_deg)),
        )
        for e in scenario.entities
        if e.kind == "object"
    }


# --- the Kinect adapter and the Kinect path ----------------------------------------------------------


class KinectAdapter:
    """KinectFrame -> PerceptionFrame: bodies with their gestures, the beam as a sound, the objects' events."""

    def __init__(self, scenario: Scenario, params: RuntimeParams | None = None):
        self.p = params or RuntimeParams()
        self.gestures = SkeletonGestures(self.p, room_objects_xz(scenario))

    def reset(self) -> None:
        self.gestures.reset()

    def frame(self, frame: KinectFrame) -> PerceptionFrame:
        tracked = [b for b in frame.bodies if b.tracked]
        floors = {b.id: (b.joints["spine_base"][0], b.joints["spine_base"][2]) for b in tracked}
        cues = self.gestures.observe(frame.t, {b.id: b.joints for b in tracked}, floors)
        people = tuple(
            Person(
                b.id,
                camera_to_base(b.joints["head"]),
                ground=(floors[b.id][1], -floors[b.id][0]),
                **cues[b.id],
            )
            for b in tracked
        )
        audio = frame.audio
        sounds = (
            ()
            if audio is None or audio.confidence < self.p.speaking_confidence
            else (math.degrees(audio.beam_angle_rad),)
        )
        return PerceptionFrame(frame.t, people, events=tuple(frame.objects), sounds=sounds)


class RulesEngine:
    """The Kinect path whole: `KinectAdapter` then `people.SceneTracker` (slots, talking, the stimuli)."""

    def __init__(self, scenario: Scenario, params: RuntimeParams | None = None):
        self.adapter = KinectAdapter(scenario, params)
        self.scene = SceneTracker(scenario, params)

    def update(self, frame: KinectFrame) -> bool:
        """Take one sensor frame; False if it was dropped as out of order."""
        admitted = self.scene.admit(frame.t)
        if admitted == "drop":
            return False
        if admitted == "reset":  # a restarted bridge: the gestures' histories go too
            self.adapter.reset()
        return self.scene.update(self.adapter.frame(frame), admitted=True)

    @property
    def t(self) -> float | None:
        return self.scene.t

    @property
    def counts(self) -> dict:
        return self.scene.counts

    @property
    def person_slots(self) -> list[str]:
        return self.scene.person_slots

    def body_of(self, entity: str) -> str | None:
        return self.scene.body_of(entity)

    def slots(self) -> dict:
        return self.scene.slots()

    def step(self) -> EntityStep | None:
        return self.scene.step()
