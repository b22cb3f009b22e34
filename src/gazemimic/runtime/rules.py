"""Perception rules: Kinect bodies and the audio beam -> the scenario entities' state at one instant.

Pure (no I/O, no clock: time is the frames' own `t`), so the rules can be tested on recorded and
synthetic frames. `RulesEngine.update` takes each sensor frame (about 30 Hz); `RulesEngine.step` says,
for the card scenario's entities in their order, what `gazemimic.data.scene.SceneState` holds for one
step: present, azimuth_deg, distance_m, action code, talking, pointed_at, moving and the objects'
stimuli. `features.FeatureBuilder` turns that into the room's model inputs with the training code's own
`feature_matrix`.

The rules (thresholds in params.yaml `runtime:`):

* azimuth of a body = atan2(x, z) of its head, degrees, + = right; distance = |(x, z)| of its hip.
* person slots = the scenario's person entities in the order `features` names them; tracked bodies
  take them left to right by azimuth, with hysteresis: two people swap slots only once they are more
  than `slot_hysteresis_deg` out of order, so people crossing do not swap every frame. With more
  people than slots, whoever is speaking comes first: a newcomer who speaks takes the slot of a silent
  person (the one furthest from ahead), so that a speaker is never outside the model's view; then
  those already slotted, then the ones nearest ahead.
* moving: hip (spine_base) ground speed over `moving_window_s` above `moving_speed_m_s`.
* waving: a hand above its shoulder with lateral oscillation (travel >= `waving_min_amplitude_m` and
  >= `waving_min_reversals` changes of direction within `waving_window_s`).
* pointing: an arm extended (elbow angle >= `pointing_elbow_deg`) and away from the body (raised
  >= `pointing_min_raise_deg` from hanging down); the entity nearest the arm's direction, within
  `pointing_target_max_deg`, is pointed at.
* arms crossed: each hand at the other arm's elbow.
* speaking: an audio beam with confidence >= `speaking_confidence` within `speaking_max_deg` of a
  body; talking lasts `speaking_hold_s` past the last such beam.
* a confident beam at least `sound_min_separation_deg` from every body is a non-human sound at that
  azimuth: the scenario object nearest in azimuth (within `sound_object_max_deg`) among those with a
  'sound' stimulus switches on its first sound stimulus for `object_event_hold_s`.
* object events of other sensors (`objects` in the message) switch that stimulus on for
  `object_event_hold_s` past the last report.
* entering: a body first tracked at |azimuth| >= `entering_edge_deg` (the edge of the sensor's view)
  is entering for `entering_s`.
* conversation: a present person who spoke within `conversation_window_s` while another did too.

When several actions hold, the action code is the most conspicuous one, in the scene matrix's own
priority (pointing > waving > entering > walking > conversation > arms crossed).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from itertools import combinations

import numpy as np

from gazemimic.config import RuntimeParams
from gazemimic.data.scenario import ACTION_CODES, Scenario
from gazemimic.data.scene import ACTION_PRIORITY  # one priority for training and runtime
from gazemimic.runtime.messages import Body, KinectFrame

ARMS_CROSSED_REACH_M = 0.2  # a hand this close to the other arm's elbow
OUT_OF_ORDER_S = 2.0  # a frame older than the last by less than this is dropped; by more, the bridge restarted


@dataclass
class EntityStep:
    """One instant of every scenario entity, arrays (E,) in the scenario's entity order."""

    t: float
    present: np.ndarray
    azimuth_deg: np.ndarray
    distance_m: np.ndarray
    action: np.ndarray
    talking: np.ndarray
    pointed_at: np.ndarray
    moving: np.ndarray
    stimuli: dict[tuple[str, str], bool]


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


def assign_slots(
    previous: dict, azimuths: dict, n_slots: int, hysteresis_deg: float, speaking: frozenset | set = frozenset()
) -> dict:
    """Body id -> person slot (0 = leftmost). Bodies keep their slots unless two of them are more than
    `hysteresis_deg` out of left-to-right order; new bodies take free slots, in order where they can.
    With more bodies than slots the `speaking` ones are slotted first (a silent body gives its slot up
    to a newcomer who speaks), then the slotted ones, then those nearest ahead."""

    def out_of_order(slots: dict) -> bool:
        by_slot = sorted(slots, key=slots.__getitem__)
        return any(azimuths[a] > azimuths[b] + hysteresis_deg for a, b in combinations(by_slot, 2))

    def resort(slots: dict) -> dict:
        return dict(zip(sorted(slots, key=azimuths.__getitem__), sorted(slots.values())))

    # at most n_slots bodies: the speakers, those already slotted, then the ones nearest ahead
    ids = sorted(azimuths, key=lambda i: (i not in speaking, i not in previous, abs(azimuths[i]), str(i)))[:n_slots]
    slots = {i: previous[i] for i in ids if i in previous and 0 <= previous[i] < n_slots}
    if out_of_order(slots):
        slots = resort(slots)
    for body in sorted((i for i in ids if i not in slots), key=azimuths.__getitem__):
        free = [s for s in range(n_slots) if s not in slots.values()]
        fits = [s for s in free if not out_of_order({**slots, body: s})]
        slots[body] = fits[0] if fits else free[0]
    if out_of_order(slots):
        slots = resort(slots)
    return slots


# --- per-body tracks ------------------------------------------------------------------------------


@dataclass
class _Track:
    first_t: float
    first_az: float
    hips: deque = field(default_factory=deque)  # (t, x, z)
    hands: dict = field(default_factory=lambda: {"left": deque(), "right": deque()})  # (t, above, lateral)
    last_spoke: float | None = None
    body: Body | None = None
    az: float = 0.0
    dist: float = 0.0

    def spoke_within(self, t: float, window_s: float) -> bool:
        """Whether a beam was placed on this body within `window_s` before `t`."""
        return self.last_spoke is not None and t - self.last_spoke <= window_s


class RulesEngine:
    def __init__(self, scenario: Scenario, params: RuntimeParams | None = None):
        self.sc = scenario
        self.p = params or RuntimeParams()
        self.entity_ids = [e.id for e in scenario.entities]
        kinds = {e.id: e.kind for e in scenario.entities}
        # person slots: the person entities in the order the features name them
        self.person_slots: list[str] = []
        for feat in scenario.features:
            if kinds[feat.entity] == "person" and feat.entity not in self.person_slots:
                self.person_slots.append(feat.entity)
        for e in scenario.entities:  # persons without a feature still get a slot, after the others
            if e.kind == "person" and e.id not in self.person_slots:
                self.person_slots.append(e.id)
        self.objects = [e for e in scenario.entities if e.kind == "object"]
        self.object_xz = {
            e.id: (
                e.distance_m * math.sin(math.radians(e.azimuth_deg)),
                e.distance_m * math.cos(math.radians(e.azimuth_deg)),
            )
            for e in self.objects
        }
        # the first stimulus with a sound of each object that has one
        self.sound_stimulus = {
            e.id: next(s for s, mods in e.stimuli.items() if "sound" in mods)
            for e in self.objects
            if any("sound" in m for m in e.stimuli.values())
        }
        self.stimulus_keys = [(e.id, s) for e in self.objects for s in e.stimuli]
        self._stimulus_set = set(self.stimulus_keys)
        self.counts = {"frames": 0, "out_of_order": 0, "resets": 0, "unknown_object_events": 0}
        self.reset()

    def reset(self) -> None:
        self._tracks: dict = {}
        self._slots: dict = {}
        self._until: dict[tuple[str, str], float] = {}
        self._pointed: set[str] = set()
        self._actions: dict = {}
        self.t: float | None = None

    def body_of(self, entity: str) -> str | None:
        """The sensor's body id in the person slot of `entity` now (None: nobody there, or not a person)."""
        if entity not in self.person_slots:
            return None
        slot = self.person_slots.index(entity)
        return next((str(body) for body, s in self._slots.items() if s == slot), None)

    # --- update ---

    def update(self, frame: KinectFrame) -> bool:
        """Take one sensor frame; False if it was dropped as out of order."""
        if self.t is not None and frame.t < self.t:
            if frame.t > self.t - OUT_OF_ORDER_S:
                self.counts["out_of_order"] += 1
                return False
            self.counts["resets"] += 1
            self.reset()
        self.t = t = frame.t
        self.counts["frames"] += 1
        p = self.p
        horizon = max(p.moving_window_s, p.waving_window_s) + 0.5

        tracked = [b for b in frame.bodies if b.tracked]
        seen = {b.id for b in tracked}
        for gone in [i for i in self._tracks if i not in seen]:
            del self._tracks[gone]
        for b in tracked:
            j = b.joints
            az = azimuth_deg(j["head"])
            tr = self._tracks.get(b.id)
            if tr is None:
                tr = self._tracks[b.id] = _Track(first_t=t, first_az=az)
            tr.body, tr.az = b, az
            hip = j["spine_base"]
            tr.dist = math.hypot(hip[0], hip[2])
            tr.hips.append((t, hip[0], hip[2]))
            sl, sr = j["shoulder_left"], j["shoulder_right"]
            axis = (sr[0] - sl[0], sr[2] - sl[2])
            axis_n = math.hypot(*axis)
            axis = (axis[0] / axis_n, axis[1] / axis_n) if axis_n > 1e-6 else (1.0, 0.0)
            for side, shoulder in (("left", sl), ("right", sr)):
                hand = j[f"hand_{side}"]
                lateral = (hand[0] - shoulder[0]) * axis[0] + (hand[2] - shoulder[2]) * axis[1]
                tr.hands[side].append((t, hand[1] > shoulder[1], lateral))
            for dq in (tr.hips, tr.hands["left"], tr.hands["right"]):
                while dq and dq[0][0] < t - horizon:
                    dq.popleft()

        # speaking as of the frames before this one: the beam of this frame is placed on the bodies below
        speaking = {i for i, tr in self._tracks.items() if tr.spoke_within(t, p.speaking_hold_s)}
        self._slots = assign_slots(
            self._slots,
            {i: tr.az for i, tr in self._tracks.items()},
            len(self.person_slots),
            p.slot_hysteresis_deg,
            speaking,
        )

        if frame.audio is not None and frame.audio.confidence >= p.speaking_confidence:
            self._hear(math.degrees(frame.audio.beam_angle_rad), t)
        for obj, event in frame.objects:
            if (obj, event) in self._stimulus_set:
                self._until[(obj, event)] = t + p.object_event_hold_s
            else:
                self.counts["unknown_object_events"] += 1
        self._classify(t)
        return True

    def _hear(self, beam_deg: float, t: float) -> None:
        p = self.p
        nearest, gap = None, math.inf
        for i, tr in self._tracks.items():
            d = abs(tr.az - beam_deg)
            if d < gap:
                nearest, gap = i, d
        if nearest is not None and gap <= p.speaking_max_deg:
            self._tracks[nearest].last_spoke = t
        elif gap >= p.sound_min_separation_deg:
            best, best_gap = None, math.inf
            for e in self.objects:
                if e.id in self.sound_stimulus:
                    d = abs(e.azimuth_deg - beam_deg)
                    if d < best_gap:
                        best, best_gap = e.id, d
            if best is not None and best_gap <= p.sound_object_max_deg:
                self._until[(best, self.sound_stimulus[best])] = t + p.object_event_hold_s

    def _moving(self, tr: _Track, t: float) -> bool:
        window = self.p.moving_window_s
        for ts, x, z in tr.hips:
            if ts >= t - window - 1e-6:
                dt = t - ts
                if dt < window / 2:
                    return False
                _, x1, z1 = tr.hips[-1]
                return math.hypot(x1 - x, z1 - z) / dt > self.p.moving_speed_m_s
        return False

    def _waving(self, tr: _Track, side: str, t: float) -> bool:
        p = self.p
        samples = [s for s in tr.hands[side] if s[0] >= t - p.waving_window_s - 1e-6]
        if len(samples) < 3 or not samples[-1][1] or t - samples[0][0] < p.waving_window_s / 2:
            return False
        above = [s[2] for s in samples if s[1]]
        if len(above) < 0.7 * len(samples) or max(above) - min(above) < p.waving_min_amplitude_m:
            return False
        return count_reversals(above, p.waving_min_amplitude_m / 3) >= p.waving_min_reversals

    def _pointing(self, b: Body, side: str) -> tuple | None:
        """The arm's (origin xz, direction xz) if it points, else None."""
        j = b.joints
        shoulder, elbow, hand = j[f"shoulder_{side}"], j[f"elbow_{side}"], j[f"hand_{side}"]
        if elbow_angle_deg(shoulder, elbow, hand) < self.p.pointing_elbow_deg:
            return None
        if raise_angle_deg(shoulder, hand) < self.p.pointing_min_raise_deg:
            return None
        return (hand[0], hand[2]), (hand[0] - shoulder[0], hand[2] - shoulder[2])

    def _target(self, origin, direction, own_id) -> str | None:
        if math.hypot(*direction) < 0.05:  # pointing straight up or down: no direction on the floor
            return None
        candidates = dict(self.object_xz)
        slot_of = {body: self.person_slots[s] for body, s in self._slots.items()}
        for body, ent in slot_of.items():
            if body != own_id:
                hip = self._tracks[body].body.joints["spine_base"]
                candidates[ent] = (hip[0], hip[2])
        best, best_angle = None, self.p.pointing_target_max_deg
        for ent, xz in candidates.items():
            to = (xz[0] - origin[0], xz[1] - origin[1])
            if math.hypot(*to) < 1e-6:
                continue
            angle = _ground_angle_deg(direction, to)
            if angle <= best_angle:
                best, best_angle = ent, angle
        return best

    def _classify(self, t: float) -> None:
        p = self.p
        spoke_recently = {
            i for i, tr in self._tracks.items() if i in self._slots and tr.spoke_within(t, p.conversation_window_s)
        }
        self._pointed = set()
        self._actions = {}
        for body, tr in self._tracks.items():
            if body not in self._slots:
                continue
            b = tr.body
            j = b.joints
            waving = {side: self._waving(tr, side, t) for side in ("left", "right")}
            pointing = False
            for side in ("left", "right"):
                if waving[side]:
                    continue
                arm = self._pointing(b, side)
                if arm is not None:
                    pointing = True
                    target = self._target(arm[0], arm[1], body)
                    if target is not None:
                        self._pointed.add(target)
            moving = self._moving(tr, t)
            flags = {
                "pointing": pointing,
                "waving": any(waving.values()),
                "entering": abs(tr.first_az) >= p.entering_edge_deg and t - tr.first_t <= p.entering_s,
                "walking": moving,
                "conversation": body in spoke_recently and len(spoke_recently) >= 2,
                "arms_crossed": (
                    _norm(_sub(j["hand_left"], j["elbow_right"])) < ARMS_CROSSED_REACH_M
                    and _norm(_sub(j["hand_right"], j["elbow_left"])) < ARMS_CROSSED_REACH_M
                ),
            }
            code = next((ACTION_CODES[name] for name in ACTION_PRIORITY if flags[name]), ACTION_CODES["idle"])
            talking = tr.spoke_within(t, p.speaking_hold_s)
            self._actions[body] = (code, talking, moving)

    # --- output ---

    def slots(self) -> dict:
        """Body id -> the person entity id it stands for now."""
        return {body: self.person_slots[s] for body, s in self._slots.items()}

    def step(self) -> EntityStep | None:
        """The entities' state at the last frame's time (None before the first frame)."""
        if self.t is None:
            return None
        n = len(self.entity_ids)
        index = {e: i for i, e in enumerate(self.entity_ids)}
        present = np.zeros(n, dtype=bool)
        azimuth = np.zeros(n)
        distance = np.zeros(n)
        action = np.zeros(n, dtype=np.int8)
        talking = np.zeros(n, dtype=bool)
        pointed = np.zeros(n, dtype=bool)
        moving = np.zeros(n, dtype=bool)
        for e in self.objects:
            i = index[e.id]
            present[i], azimuth[i], distance[i] = True, e.azimuth_deg, e.distance_m
        for body, slot in self._slots.items():
            i = index[self.person_slots[slot]]
            tr = self._tracks[body]
            code, talk, move = self._actions.get(body, (0, False, False))
            present[i], azimuth[i], distance[i] = True, tr.az, tr.dist
            action[i], talking[i], moving[i] = code, talk, move
        for ent in self._pointed:
            pointed[index[ent]] = True
        stimuli = {key: self._until.get(key, -math.inf) >= self.t for key in self.stimulus_keys}
        return EntityStep(self.t, present, azimuth, distance, action, talking, pointed, moving, stimuli)
