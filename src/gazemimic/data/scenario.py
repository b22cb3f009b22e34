"""Scenario files: the entities, timed events and feature columns of one study scenario.

A scenario is data (data/scenarios/*.yaml). This module reads and validates it; `scene` turns it into
per-step state. Every check here names the file, the event and the reason, because a scenario author
should be able to fix a file from one line of output.
"""

from __future__ import annotations

import logging
import numbers
from pathlib import Path
from typing import Annotated, Literal

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StrictBool,
    ValidationError,
    field_validator,
    model_validator,
)

from gazemimic.config import edges_problem, read_yaml, validation_message
from gazemimic.data.timeline import event_warnings
from gazemimic.errors import GazemimicError

log = logging.getLogger("gazemimic.scenario")

# A room's size: the paper's rooms have 7 and 8 entities and 24 feature columns; the caps keep every stage's
# (entities x steps) and (columns x window) arrays, and the ONNX input, within a robot PC's means.
MAX_ENTITIES = 64
MAX_FEATURES = 512

# Every stage allocates (entities x steps) arrays: a million steps is 28 h at 0.1 s and stays within a few
# hundred MB; `step_s: 1e-7` once grew past 11 GB before anything was refused.
MAX_STEPS = 1_000_000
# Step times are rounded to the microsecond on the grid (scene_state), and the headset samples at most
# every ~8 ms, so a step under a millisecond only repeats samples.
MIN_STEP_S = 1e-3

# Human stimuli a person can show (Table I). Objects declare their own stimuli in the scenario file.
PERSON_STIMULI = ("stand", "enter", "exit", "walk", "speak", "wave", "arms_crossed", "point", "converse")

# The person action code of the predecessor code; the `action` feature is code / max code in [0, 1].
ACTION_CODES = {
    "idle": 0,
    "walking": 1,
    "waving": 2,
    "arms_crossed": 3,
    "conversation": 4,
    "entering": 5,
    "pointing": 6,
}
MAX_ACTION_CODE = max(ACTION_CODES.values())

FeatureKind = Literal["present", "azimuth", "near", "action", "talking", "pointed_at", "moving", "stimulus"]
PERSON_FEATURE_KINDS = ("present", "azimuth", "near", "action", "talking", "pointed_at", "moving")


def _number(value: object) -> object:
    # pydantic's lax mode reads YAML `true` as 1 and "30" as 30.0: an author's slip, not a number
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"must be a number, not {type(value).__name__} {value!r}")
    return value


Number = Annotated[float, BeforeValidator(_number), Field(allow_inf_nan=False)]
# a room: nothing in it is further than this from the viewer (a distance of 1e308 m is no room)
MAX_DISTANCE_M = 100.0


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)


class Entity(_Model):
    id: str
    kind: Literal["person", "object"]
    label: str = ""
    azimuth_deg: Number = Field(ge=-180, le=180)
    distance_m: Number = Field(gt=0, le=MAX_DISTANCE_M)
    present: StrictBool = True  # persons only: present at t = 0
    # objects only: stimulus name -> modalities, e.g. {news: [visual, sound]}
    stimuli: dict[str, list[Literal["visual", "sound"]]] = {}

    @model_validator(mode="after")
    def _kind_fields(self) -> Entity:
        if self.kind == "person" and self.stimuli:
            raise ValueError("persons take the human stimuli of events; 'stimuli' is for objects")
        if self.kind == "object" and not self.stimuli:
            raise ValueError("an object must declare its stimuli, e.g. {ring: [sound]}")
        return self


class Event(_Model):
    t: Number = Field(ge=0, description="onset, seconds from the scenario start")
    entity: str
    stimulus: str
    duration_s: Number = Field(0.5, gt=0)
    to_deg: Number | None = Field(None, ge=-180, le=180)  # enter / walk / exit: where the person ends up
    from_deg: Number | None = Field(None, ge=-180, le=180)  # enter: where the person appears
    to_distance_m: Number | None = Field(None, gt=0, le=MAX_DISTANCE_M)  # walk straight ahead / away
    target: str | None = None  # point: the entity pointed at
    with_: list[str] = Field(default_factory=list, alias="with")  # converse: the other speakers
    turn_s: Number = Field(1.5, gt=0, le=600)  # converse: length of one speaking turn

    @property
    def end(self) -> float:
        return self.t + self.duration_s


class Feature(_Model):
    name: str
    entity: str
    kind: FeatureKind
    stimuli: list[str] = []  # kind 'stimulus': on while any of these stimuli of the entity is on
    doc: str = ""


class Scenario(_Model):
    name: str
    description: str = ""
    duration_s: Number = Field(gt=0)
    step_s: Number = Field(0.1, ge=MIN_STEP_S, le=10)  # a model card's step is at most 10 s too
    near_m: Number = Field(2.5, gt=0, le=MAX_DISTANCE_M, description="closer than this counts as near")
    entities: list[Entity] = Field(min_length=1, max_length=MAX_ENTITIES)
    events: list[Event]
    features: list[Feature] = Field(min_length=1, max_length=MAX_FEATURES)
    # the gaze classes' edges in degrees, outer classes open-ended; params.yaml `labels` may override them
    class_edges_deg: list[Number] | None = None

    @field_validator("class_edges_deg")
    @classmethod
    def _class_edges(cls, edges: list[float] | None) -> list[float] | None:
        problem = None if edges is None else edges_problem(edges)
        if problem:
            raise ValueError(problem)
        return edges

    @property
    def n_steps(self) -> int:
        return int(round(self.duration_s / self.step_s))

    @property
    def feature_names(self) -> list[str]:
        return [f.name for f in self.features]

    def entity(self, entity_id: str) -> Entity:
        return self._entities_by_id()[entity_id]

    def _entities_by_id(self) -> dict[str, Entity]:
        return {e.id: e for e in self.entities}


def _event_problem(ev: Event, entities: dict[str, Entity], sc: Scenario) -> str | None:
    ent = entities.get(ev.entity)
    if ent is None:
        return f"unknown entity '{ev.entity}'"
    if ev.end > sc.duration_s + 1e-9:
        return f"ends at {ev.end:g} s, beyond the scenario's duration_s {sc.duration_s:g}"
    if ent.kind == "person":
        if ev.stimulus not in PERSON_STIMULI:
            return f"unknown human stimulus '{ev.stimulus}' (one of: {', '.join(PERSON_STIMULI)})"
        if ev.stimulus == "point":
            if ev.target is None:
                return "a 'point' event needs a target"
            if ev.target not in entities:
                return f"unknown target entity '{ev.target}'"
            if ev.target == ev.entity:
                return "a person cannot point at itself"
        if ev.stimulus == "converse":
            if not ev.with_:
                return "a 'converse' event needs 'with' (the other speakers)"
            if ev.turn_s < sc.step_s - 1e-9:
                return (
                    f"turn_s {ev.turn_s:g} is shorter than one step ({sc.step_s:g} s): turns would fall between steps"
                )
            for other in ev.with_:
                if entities.get(other) is None or entities[other].kind != "person":
                    return f"'with' names '{other}', which is not a person of this scenario"
    elif ev.stimulus not in ent.stimuli:
        return f"object '{ent.id}' has no stimulus '{ev.stimulus}' (it declares: {', '.join(ent.stimuli)})"
    return None


def check_scenario(sc: Scenario, source: object) -> None:
    """Cross-field checks pydantic cannot express; raise one located GazemimicError."""
    steps = sc.duration_s / sc.step_s
    # first, so that no stage allocates its (entities x steps) arrays for a scenario it will refuse
    if steps > MAX_STEPS:
        raise GazemimicError(
            f"{source}: duration_s {sc.duration_s:g} / step_s {sc.step_s:g} = {steps:.4g} steps, "
            f"more than the {MAX_STEPS:,} a scenario may have (shorten duration_s or raise step_s)"
        )
    entities: dict[str, Entity] = {}
    ent: Entity | None  # the features' loop below looks its entity up
    for i, ent in enumerate(sc.entities):
        if ent.id in entities:
            raise GazemimicError(f"{source}: entities[{i}]: duplicate entity id '{ent.id}'")
        entities[ent.id] = ent
    for i, ev in enumerate(sc.events):
        problem = _event_problem(ev, entities, sc)
        if problem:
            raise GazemimicError(f"{source}: {_where(i, ev)}: {problem}")
    seen: set[str] = set()
    for i, feat in enumerate(sc.features):
        where = f"{source}: features[{i}] ({feat.name})"
        if feat.name in seen or feat.name in ("step", "time_s"):
            raise GazemimicError(f"{where}: duplicate or reserved column name")
        seen.add(feat.name)
        ent = entities.get(feat.entity)
        if ent is None:
            raise GazemimicError(f"{where}: unknown entity '{feat.entity}'")
        if feat.kind == "stimulus":
            unknown = [s for s in feat.stimuli if s not in ent.stimuli] if ent.kind == "object" else feat.stimuli
            if not feat.stimuli or unknown:
                raise GazemimicError(
                    f"{where}: a 'stimulus' feature needs stimuli declared by object '{ent.id}', got {feat.stimuli}"
                )
        elif ent.kind != "person" and feat.kind != "pointed_at":
            raise GazemimicError(
                f"{where}: kind '{feat.kind}' applies to persons; objects take 'stimulus' or 'pointed_at'"
            )
    if abs(steps - round(steps)) > 1e-6:
        raise GazemimicError(
            f"{source}: duration_s {sc.duration_s:g} is not a whole number of steps of {sc.step_s:g} s"
        )


def _where(i: int, ev: Event) -> str:
    return f"events[{i}] (t={ev.t:g} s, entity '{ev.entity}', {ev.stimulus})"


def warn_scenario(sc: Scenario, source: object) -> None:
    """One WARNING per event that is valid but likely a slip (timeline.event_warnings says which and why)."""
    for i, why in event_warnings(sc):
        log.warning("%s: %s: %s", source, _where(i, sc.events[i]), why)


def load_scenario(path: Path | str) -> Scenario:
    path = Path(path)
    raw = read_yaml(path)
    if not isinstance(raw, dict):
        raise GazemimicError(f"{path}: a scenario file is a mapping (name, duration_s, entities, events, features)")
    try:
        sc = Scenario.model_validate(raw)
    except ValidationError as exc:
        raise GazemimicError(validation_message(path, exc)) from None
    check_scenario(sc, path)
    warn_scenario(sc, path)
    return sc
