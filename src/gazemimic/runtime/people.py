"""PerceptionFrame -> the room's entity state at one instant: the sensor-neutral half of perception.

Pure (no I/O, no clock: time is the frames' own `t`). `SceneTracker.update` takes each perception frame;
`SceneTracker.step` says, for the card room's entities in their order, what
`gazemimic.data.scene.SceneState` holds for one step: present, azimuth_deg, distance_m, action code,
talking, pointed_at, moving and the objects' stimuli. What it judges (thresholds in params.yaml
`runtime:`) needs only positions, ids and the cues a source reports, whatever the sensor:

* person slots = the room's person entities in the order `features` names them; people take them left
  to right by azimuth, with hysteresis: two people swap slots only once they are more than
  `slot_hysteresis_deg` out of order, so people crossing do not swap every frame. With more people than
  slots, whoever is speaking comes first: a newcomer who speaks takes the slot of a silent person (the
  one furthest from ahead), so that a speaker is never outside the model's view; then those already
  slotted, then the ones nearest ahead.
* azimuth = the person's `position`; distance = |(x, y)| of their place on the floor.
* moving: as the source says, else the floor speed over `moving_window_s` above `moving_speed_m_s`.
* speaking: as the source says (a voice's `is_speaking`, a Kinect beam on the body); talking lasts
  `speaking_hold_s` past the last speaking frame. A sound the source could not put on anyone goes to the
  person within `speaking_max_deg` of it; one at least `sound_min_separation_deg` from everybody is a
  non-human sound: the room's object nearest in azimuth (within `sound_object_max_deg`) among those with
  a 'sound' stimulus switches on its first sound stimulus for `object_event_hold_s`.
* object events switch that stimulus on for `object_event_hold_s` past the last report.
* entering: a person first seen at |azimuth| >= `entering_edge_deg` (the edge of the sensor's view) is
  entering for `entering_s`.
* conversation: a present person who spoke within `conversation_window_s` while another did too.
* pointing, waving, arms crossed: as the source says (unknown counts as no).
* objects: where the source sees them, when it reports objects (the others are absent); else present
  where the room file puts them.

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
from gazemimic.runtime.perception_frame import PerceptionFrame, Person

OUT_OF_ORDER_S = 2.0  # a frame older than the last by less than this is dropped; by more, the source restarted


@dataclass
class EntityStep:
    """One instant of every room entity, arrays (E,) in the room's entity order."""

    t: float
    present: np.ndarray
    azimuth_deg: np.ndarray
    distance_m: np.ndarray
    action: np.ndarray
    talking: np.ndarray
    pointed_at: np.ndarray
    moving: np.ndarray
    stimuli: dict[tuple[str, str], bool]


def assign_slots(
    previous: dict, azimuths: dict, n_slots: int, hysteresis_deg: float, speaking: frozenset | set = frozenset()
) -> dict:
    """Person id -> person slot (0 = leftmost). People keep their slots unless two of them are more than
    `hysteresis_deg` out of left-to-right order; newcomers take free slots, in order where they can.
    With more people than slots the `speaking` ones are slotted first (a silent person gives their slot
    up to a newcomer who speaks), then the slotted ones, then those nearest ahead."""

    def out_of_order(slots: dict) -> bool:
        by_slot = sorted(slots, key=slots.__getitem__)
        return any(azimuths[a] > azimuths[b] + hysteresis_deg for a, b in combinations(by_slot, 2))

    def resort(slots: dict) -> dict:
        return dict(zip(sorted(slots, key=azimuths.__getitem__), sorted(slots.values())))

    # at most n_slots people: the speakers, those already slotted, then the ones nearest ahead
    ids = sorted(azimuths, key=lambda i: (i not in speaking, i not in previous, abs(azimuths[i]), str(i)))[:n_slots]
    slots = {i: previous[i] for i in ids if i in previous and 0 <= previous[i] < n_slots}
    if out_of_order(slots):
        slots = resort(slots)
    for person in sorted((i for i in ids if i not in slots), key=azimuths.__getitem__):
        free = [s for s in range(n_slots) if s not in slots.values()]
        fits = [s for s in free if not out_of_order({**slots, person: s})]
        slots[person] = fits[0] if fits else free[0]
    if out_of_order(slots):
        slots = resort(slots)
    return slots


@dataclass
class _Track:
    first_t: float
    first_az: float
    person: Person
    floors: deque = field(default_factory=deque)  # (t, x, y)
    last_spoke: float | None = None
    az: float = 0.0
    dist: float = 0.0

    def spoke_within(self, t: float, window_s: float) -> bool:
        """Whether this person was speaking within `window_s` before `t`."""
        return self.last_spoke is not None and t - self.last_spoke <= window_s


class SceneTracker:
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
        self._object_ids = {e.id for e in self.objects}
        # the first stimulus with a sound of each object that has one
        self.sound_stimulus = {
            e.id: next(s for s, mods in e.stimuli.items() if "sound" in mods)
            for e in self.objects
            if any("sound" in m for m in e.stimuli.values())
        }
        self.stimulus_keys = [(e.id, s) for e in self.objects for s in e.stimuli]
        self._stimulus_set = set(self.stimulus_keys)
        self.counts = {"frames": 0, "out_of_order": 0, "resets": 0, "unknown_object_events": 0, "unknown_objects": 0}
        self.reset()

    def reset(self) -> None:
        self._tracks: dict[str | int, _Track] = {}
        self._slots: dict = {}
        self._until: dict[tuple[str, str], float] = {}
        self._pointed: set[str] = set()
        self._actions: dict = {}
        self._seen: dict[str, tuple[float, float, float]] | None = None  # object -> (azimuth, distance, height)
        self.t: float | None = None

    def body_of(self, entity: str) -> str | None:
        """The source's id of the person in the slot of `entity` now (None: nobody there, or not a person)."""
        if entity not in self.person_slots:
            return None
        slot = self.person_slots.index(entity)
        return next((str(person) for person, s in self._slots.items() if s == slot), None)

    # --- update ---

    def admit(self, t: float) -> str:
        """Whether a frame at `t` comes next ("next"), is dropped as out of order ("drop"), or follows a
        restarted source ("reset": the tracker starts again)."""
        if self.t is not None and t < self.t:
            if t > self.t - OUT_OF_ORDER_S:
                self.counts["out_of_order"] += 1
                return "drop"
            self.counts["resets"] += 1
            self.reset()
            return "reset"
        return "next"

    def update(self, frame: PerceptionFrame, admitted: bool = False) -> bool:
        """Take one perception frame; False if it was dropped as out of order (`admitted`: the caller
        already asked `admit`)."""
        if not admitted and self.admit(frame.t) == "drop":
            return False
        self.t = t = frame.t
        self.counts["frames"] += 1
        p = self.p
        seen = {person.id for person in frame.people}
        for gone in [i for i in self._tracks if i not in seen]:
            del self._tracks[gone]
        for person in frame.people:
            az = person.azimuth_deg
            tr = self._tracks.get(person.id)
            if tr is None:
                tr = self._tracks[person.id] = _Track(first_t=t, first_az=az, person=person)
            x, y = person.floor
            tr.person, tr.az, tr.dist = person, az, math.hypot(x, y)
            tr.floors.append((t, x, y))
            while tr.floors and tr.floors[0][0] < t - p.moving_window_s - 0.5:
                tr.floors.popleft()

        # speaking as of the frames before this one: this frame's speech is placed on the people below
        speaking = {i for i, tr in self._tracks.items() if tr.spoke_within(t, p.speaking_hold_s)}
        self._slots = assign_slots(
            self._slots,
            {i: tr.az for i, tr in self._tracks.items()},
            len(self.person_slots),
            p.slot_hysteresis_deg,
            speaking,
        )
        for person in frame.people:
            if person.speaking:
                self._tracks[person.id].last_spoke = t
        for azimuth in frame.sounds:
            self._hear(azimuth, t)
        if frame.objects is None:
            self._seen = None
        else:
            self._seen = {}
            for o in frame.objects:
                if o.id in self._object_ids:
                    self._seen[o.id] = (o.azimuth_deg, math.hypot(o.position[0], o.position[1]), o.position[2])
                else:
                    self.counts["unknown_objects"] += 1
        for obj, event in frame.events:
            if (obj, event) in self._stimulus_set:
                self._until[(obj, event)] = t + p.object_event_hold_s
            else:
                self.counts["unknown_object_events"] += 1
        self._classify(t)
        return True

    def _hear(self, sound_deg: float, t: float) -> None:
        p = self.p
        nearest, gap = None, math.inf
        for i, tr in self._tracks.items():
            d = abs(tr.az - sound_deg)
            if d < gap:
                nearest, gap = i, d
        if nearest is not None and gap <= p.speaking_max_deg:
            self._tracks[nearest].last_spoke = t
        elif gap >= p.sound_min_separation_deg:
            best, best_gap = None, math.inf
            for e in self.objects:
                if e.id in self.sound_stimulus:
                    d = abs(e.azimuth_deg - sound_deg)
                    if d < best_gap:
                        best, best_gap = e.id, d
            if best is not None and best_gap <= p.sound_object_max_deg:
                self._until[(best, self.sound_stimulus[best])] = t + p.object_event_hold_s

    def _moving(self, tr: _Track, t: float) -> bool:
        if tr.person.moving is not None:
            return tr.person.moving
        window = self.p.moving_window_s
        for ts, x, y in tr.floors:
            if ts >= t - window - 1e-6:
                dt = t - ts
                if dt < window / 2:
                    return False
                _, x1, y1 = tr.floors[-1]
                return math.hypot(x1 - x, y1 - y) / dt > self.p.moving_speed_m_s
        return False

    def _classify(self, t: float) -> None:
        p = self.p
        spoke_recently = {
            i for i, tr in self._tracks.items() if i in self._slots and tr.spoke_within(t, p.conversation_window_s)
        }
        slot_of = self.slots()
        self._pointed = set()
        self._actions = {}
        for pid, tr in self._tracks.items():
            if pid not in self._slots:
                continue
            person = tr.person
            target = person.pointing_at
            if person.pointing and target is not None and target != pid:
                entity = slot_of.get(target) if target in self._tracks else target
                if entity in self._object_ids or entity in self.person_slots:
                    self._pointed.add(entity)
            moving = self._moving(tr, t)
            flags = {
                "pointing": bool(person.pointing),
                "waving": bool(person.waving),
                "entering": abs(tr.first_az) >= p.entering_edge_deg and t - tr.first_t <= p.entering_s,
                "walking": moving,
                "conversation": pid in spoke_recently and len(spoke_recently) >= 2,
                "arms_crossed": bool(person.arms_crossed),
            }
            code = next((ACTION_CODES[name] for name in ACTION_PRIORITY if flags[name]), ACTION_CODES["idle"])
            talking = tr.spoke_within(t, p.speaking_hold_s)
            self._actions[pid] = (code, talking, moving)

    # --- output ---

    def object_directions(self) -> dict[str, float] | None:
        """The azimuth (deg) of each room object the source sees now (the others are absent); None where
        the source reports no objects (the room file's places hold)."""
        return None if self._seen is None else {k: az for k, (az, _d, _z) in self._seen.items()}

    def elevation_deg(self, entity: str, eye_height_m: float = 0.0) -> float | None:
        """How far above the horizontal (deg, + = up) `entity` is seen from a head `eye_height_m` above the
        frame's origin: a person's position (the head where the source has one), a seen object's; None for
        nobody there or an object at the room file's place (no height)."""
        if entity in self.person_slots:
            body = self.body_of(entity)
            track = None if body is None else next((tr for i, tr in self._tracks.items() if str(i) == body), None)
            if track is None:
                return None
            x, y, z = track.person.position
        elif self._seen is not None and entity in self._seen:
            _az, dist, z = self._seen[entity]
            x, y = dist, 0.0
        else:
            return None
        ground = math.hypot(x, y)
        return math.degrees(math.atan2(z - eye_height_m, ground)) if ground > 1e-3 else None

    def slots(self) -> dict:
        """Person id -> the person entity id they stand for now."""
        return {pid: self.person_slots[s] for pid, s in self._slots.items()}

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
            if self._seen is None:
                present[i], azimuth[i], distance[i] = True, e.azimuth_deg, e.distance_m
            elif e.id in self._seen:
                present[i], (azimuth[i], distance[i], _z) = True, self._seen[e.id]
        for pid, slot in self._slots.items():
            i = index[self.person_slots[slot]]
            tr = self._tracks[pid]
            code, talk, move = self._actions.get(pid, (0, False, False))
            present[i], azimuth[i], distance[i] = True, tr.az, tr.dist
            action[i], talking[i], moving[i] = code, talk, move
        for ent in self._pointed:
            pointed[index[ent]] = True
        stimuli = {key: self._until.get(key, -math.inf) >= self.t for key in self.stimulus_keys}
        return EntityStep(self.t, present, azimuth, distance, action, talking, pointed, moving, stimuli)
