"""The typed view of `params.yaml`: every stage reads its settings from one `Params` object.

Each section is a pydantic model that refuses unknown keys, so a typo in params.yaml is a clear
error naming the key instead of a silently ignored setting.
"""

from __future__ import annotations

import json
import os
import types
import typing
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import yaml
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from gazemimic.errors import GazemimicError

if TYPE_CHECKING:
    from gazemimic.data.scenario import Scenario

DEFAULT_PARAMS = Path("params.yaml")
# the paper's two networks: the only ones its predecessor code's (leaky) protocol is reproduced for
PAPER_MODELS = ("lstm", "transformer")
# where metrics.json and the score files keep the paper-leaky variant, apart from the honest protocols
PAPER_LEAKY_KEY = "paper_leaky"
PAPER_LEAKY_PROTOCOL = "time_block_paper_leaky"  # its `protocol` value in predictions.parquet


# A file that collects which params keys a run reads (one JSON line per key and DVC stage): how
# tests/test_dvc_params.py holds each stage's `params:` in dvc.yaml to what its code reads.
TRACE_ENV = "GAZEMIMIC_PARAMS_TRACE"


class ParamsTrace:
    """The keys read so far, appended to the trace file as they are first read (from every process a
    stage runs: it pickles along with the params into a fit's worker)."""

    def __init__(self, path: str) -> None:
        self.path = path
        self.stage = os.environ.get("DVC_STAGE", "")
        self.seen: set[str] = set()

    def read(self, key: str) -> None:
        if key in self.seen:
            return
        self.seen.add(key)
        with open(self.path, "a", encoding="utf-8") as out:  # one short line: O_APPEND keeps it whole
            out.write(json.dumps({"stage": self.stage, "key": key}) + "\n")


def _kinds(annotation: Any) -> set[Any]:
    """The plain types an annotation admits: int | None -> {int, NoneType}; Annotated and unions unwrapped."""
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        return _kinds(typing.get_args(annotation)[0])
    if origin in (typing.Union, types.UnionType):
        return set().union(*(_kinds(a) for a in typing.get_args(annotation)))
    return {origin or annotation}


class _Section(BaseModel):
    # NaN and inf are no setting's value: a NaN compares false with every bound, and an infinite speed
    # limit once let the head jump 74 deg in one step (#27 case 1)
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
    _trace: ParamsTrace | None = PrivateAttr(None)
    _trace_key: str = PrivateAttr("")

    @field_validator("*", mode="before")
    @classmethod
    def _numbers_are_numbers(cls, value: Any, info: ValidationInfo) -> Any:
        """A number setting is not true/false, which pydantic would read as 1 or 0 (the hostile sweep of
        #27). Text that spells a number stays a number: PyYAML reads `1e-4` (no dot) as the text '1e-4'."""
        field = cls.model_fields.get(info.field_name or "")
        kinds = _kinds(field.annotation) if field is not None else set()
        if isinstance(value, bool) and kinds & {int, float} and bool not in kinds:
            raise ValueError("a number is required, not true/false")
        return value

    def __getattribute__(self, name: str) -> Any:
        value = object.__getattribute__(self, name)
        if name[0] == "_":
            return value
        private = object.__getattribute__(self, "__pydantic_private__")
        trace = private.get("_trace") if private else None
        if trace is not None and name in type(self).model_fields:
            key = f"{private['_trace_key']}.{name}".lstrip(".")
            if isinstance(value, _Section):  # a section is read where its own fields are
                value.trace_into(trace, key)
            else:
                trace.read(key)
        return value

    def trace_into(self, trace: ParamsTrace, key: str) -> None:
        private = object.__getattribute__(self, "__pydantic_private__")
        if private is not None and private.get("_trace") is not trace:
            private["_trace"], private["_trace_key"] = trace, key

    def model_dump(self, *args: Any, **kwargs: Any) -> dict[str, Any]:
        private = object.__getattribute__(self, "__pydantic_private__") or {}
        if private.get("_trace") is not None:  # every field at once: the whole section is read
            private["_trace"].read(private["_trace_key"] or "*")
        return super().model_dump(*args, **kwargs)


def traced(section: _Section, key: str = "") -> Any:
    """`section` (params.yaml's `key`) recording its reads when GAZEMIMIC_PARAMS_TRACE names a file."""
    path = os.environ.get(TRACE_ENV)
    if path:
        section.trace_into(ParamsTrace(path), key)
    return section


def _not_a_bool(value: Any) -> Any:
    if isinstance(value, bool):
        raise ValueError("a number is required, not true/false")
    return value


# A real number: YAML's true/false and .nan/.inf are refused (pydantic would read true as 1).
FiniteNumber = Annotated[float, Field(allow_inf_nan=False), BeforeValidator(_not_a_bool)]


# --- ingest -----------------------------------------------------------------------------------

# A header name, or a 0-based index; strict, so `time: true` is not read as column 1.
ColumnRef = Annotated[str, Field(strict=True, min_length=1)] | Annotated[int, Field(strict=True, ge=0, le=10_000)]


class FormatColumns(_Section):
    """Canonical field -> source column (a header name, or a 0-based index when there is no header)."""

    time: ColumnRef
    yaw: ColumnRef | None = None
    pitch: ColumnRef | None = None
    roll: ColumnRef | None = None
    qx: ColumnRef | None = None
    qy: ColumnRef | None = None
    qz: ColumnRef | None = None
    qw: ColumnRef | None = None
    tracked: ColumnRef | None = None

    @model_validator(mode="after")
    def _orientation_mapped(self) -> FormatColumns:
        quat = [self.qx, self.qy, self.qz, self.qw]
        if self.yaw is None and any(q is None for q in quat):
            raise ValueError("map either 'yaw' or all of 'qx', 'qy', 'qz', 'qw'")
        return self

    @property
    def uses_quaternion(self) -> bool:
        return self.yaw is None

    def mapped(self) -> dict[str, ColumnRef]:
        """The fields that name a source column, in a fixed order."""
        return {k: v for k, v in self.model_dump().items() if v is not None}


class FormatProfile(_Section):
    """How one lab's head-tracking logs are laid out (see the README, 'Format profiles')."""

    # Every key is required: a forgotten `time_unit` silently read as seconds would scale every time.
    delimiter: Literal["auto", ",", ";", "\t", " "]
    header: Annotated[bool, Field(strict=True)]
    skip_rows: Annotated[int, Field(strict=True, ge=0, le=10_000)]
    columns: FormatColumns
    time_unit: Literal["s", "ms", "us", "ns", "dotnet_ticks"]
    angle_unit: Literal["deg", "rad"]
    time_origin: Literal["first_sample", "file"]
    yaw_offset_deg: FiniteNumber = Field(ge=-360, le=360)

    @model_validator(mode="after")
    def _indices_without_header(self) -> FormatProfile:
        refs = self.columns.mapped()
        if not self.header:
            named = [k for k, v in refs.items() if not isinstance(v, int)]
            if named:
                raise ValueError(
                    f"header is false, so columns must be 0-based indices (not names) for: {', '.join(named)}"
                )
        return self


class IngestParams(_Section):
    max_bad_fraction: float = Field(0.25, ge=0.0, le=1.0)
    # A file that loses more than this share of its rows is kept but marked `degraded` (a WARNING).
    max_drop_fraction: float = Field(0.2, ge=0.0, le=1.0)
    # Decompressed bytes one file may have; more is quarantined unread (a gzip bomb, a wrong folder).
    max_file_mb: float = Field(512.0, gt=0, le=1_000_000)
    # Either the profile itself or the path of a profile YAML file (e.g. data/formats/my_lab.yaml).
    format: FormatProfile | str

    def profile(self) -> FormatProfile:
        if isinstance(self.format, FormatProfile):
            return self.format
        return load_format_profile(Path(self.format))


# --- data, simulate, frames, labels ------------------------------------------------------------


class DataParams(_Section):
    scenarios_dir: str = "data/scenarios"
    raw_dir: str = "data/raw/sim"
    interim_dir: str = "data/interim"
    processed_dir: str = "data/processed"


class SimulateParams(_Section):
    participants: int = Field(41, ge=1, le=999)
    seed: int = Field(7, ge=0, le=2**32 - 1)  # numpy and torch seeds are unsigned 32-bit
    damaged_files: bool = True
    # how a simulated participant chooses what to look at: a softmax over salience (gazemimic.data.simulate)
    # or a leaky competing-accumulator race (gazemimic.data.race)
    behaviour: Literal["salience", "race"] = "salience"


class FramesParams(_Section):
    max_gap_s: float = Field(0.5, gt=0, le=3600)
    min_coverage: float = Field(0.8, ge=0, le=1)


class WindowParams(_Section):
    # steps of 0.1 s; a window longer than a scenario is refused by `frames` (no window would fit)
    length: int = Field(30, ge=1, le=3000)
    stride: int = Field(1, ge=1, le=3000)


class AugmentParams(_Section):
    max_shift: int = Field(3, ge=0, le=100)
    noise_std: float = Field(0.05, ge=0, le=10)
    # the candidate pool is pool_factor x the windows needed: 1e9 once asked for more memory than exists
    pool_factor: float = Field(2.0, ge=1.0, le=100)
    tolerance: float = Field(0.05, ge=0, le=1)
    seed: int = Field(7, ge=0, le=2**32 - 1)  # numpy and torch seeds are unsigned 32-bit


def edges_problem(edges: list[float]) -> str | None:
    """Why `edges` cannot be class edges (None when they can): the one rule for params.yaml `labels` and a
    scenario file's `class_edges_deg`."""
    if len(edges) < 3:
        return f"needs at least 3 angles (2 classes), got {len(edges)}"
    if not all(-180 <= e <= 180 for e in edges):  # false for NaN and the infinities too
        return f"angles are finite degrees in [-180, 180], got {edges}"
    if any(b <= a for a, b in zip(edges, edges[1:])):
        return f"angles must increase strictly, got {edges}"
    return None


class LabelSpec(_Section):
    edges: list[FiniteNumber]

    @model_validator(mode="after")
    def _increasing(self) -> LabelSpec:
        problem = edges_problem(self.edges)
        if problem:
            raise ValueError(f"edges {problem}")
        return self

    @property
    def n_classes(self) -> int:
        return len(self.edges) - 1

    @property
    def centres(self) -> list[float]:
        return [(a + b) / 2 for a, b in zip(self.edges, self.edges[1:])]


class CVParams(_Section):
    protocols: list[Literal["time_block", "participant", "window"]] = ["time_block", "participant", "window"]
    default: Literal["time_block", "participant", "window"] = "time_block"
    k: int = Field(4, ge=2)
    val_fraction: float = Field(0.15, gt=0, lt=0.5)
    seed: int = Field(7, ge=0, le=2**32 - 1)  # numpy and torch seeds are unsigned 32-bit
    # training seeds of the default protocol's folds: its scores are the mean over seeds, with the SD
    # over seeds beside the SD over folds; the registry promotes on that mean
    seeds: int = Field(1, ge=1, le=10)
    one_seed: list[Literal["lstm", "transformer", "pointer"]] = []  # models kept at one seed (the budget)
    # the predecessor code's protocol, leaks included, as its own labelled rows (never promoted on)
    paper_leaky: Annotated[bool, Field(strict=True)] = True

    def runs_paper_leaky(self, model: str) -> bool:
        """Whether `model` also gets the paper-leaky time_block variant: the paper's networks only."""
        return self.paper_leaky and "time_block" in self.protocols and model in PAPER_MODELS

    @model_validator(mode="after")
    def _default_is_run(self) -> CVParams:
        if self.default not in self.protocols:
            raise ValueError(f"cv.default '{self.default}' must be one of cv.protocols {self.protocols}")
        return self


class PointerTrainParams(_Section):
    """The entity pointer's own fit settings (it trains on one soft-target row per distinct step)."""

    max_epochs: int = Field(100, ge=1)
    patience: int = Field(20, ge=1)
    batch_size: int = Field(128, ge=1)
    lr: float = Field(3e-3, gt=0, le=1)
    hidden: int = Field(16, ge=1, le=1024)
    # what early stopping and the restored weights follow: the soft-target cross-entropy on the
    # validation part reads every participant's class there, top-1 only each step's modal one
    monitor: Literal["val_loss", "val_acc"] = "val_loss"


class TrainParams(_Section):
    max_epochs: int = Field(100, ge=1)
    patience: int = Field(10, ge=1)
    batch_size: int = Field(32, ge=1)
    lr: float = Field(1e-3, gt=0, le=1)
    seed: int = Field(7, ge=0, le=2**32 - 1)  # numpy and torch seeds are unsigned 32-bit
    # passed straight to lightning.Trainer
    accelerator: str = "cpu"
    devices: int | str | list[int] = 1
    strategy: str = "auto"
    num_nodes: int = Field(1, ge=1)
    pointer: PointerTrainParams = PointerTrainParams()

    @field_validator("devices")
    @classmethod
    def _device_count(cls, value: int | str | list[int]) -> int | str | list[int]:
        if isinstance(value, int) and not (value == -1 or 1 <= value <= 1024):
            raise ValueError("a device count is 1 to 1024, or -1 for every device (Lightning's convention)")
        return value


class MachineParams(_Section):
    """How a run uses this machine and what it prints: no stage tracks this section, so changing it
    reruns nothing (DVC would retrain every model for a progress bar). `threads` is not bit-neutral
    (torch sums in another order on another count): exact reproduction needs the same count."""

    threads: int = Field(0, ge=0, le=1024, description="torch intra-op threads on CPU; 0 = torch's default")
    processes: int = Field(
        1,
        ge=0,
        le=256,
        description="a stage's fits run side by side in this many worker processes (0 = one per CPU core; "
        "1 = one after another in the stage's own process); see gazemimic/training/fits.py",
    )
    progress_bar: bool = True


class MlflowParams(_Section):
    experiment_prefix: str = "gazemimic-"


class RegistryParams(_Section):
    # a key of models/<s>/<m>/metrics.json (dotted for nested ones, e.g. protocols.participant.test_top1);
    # higher is better; {mean, sd} entries compare by their mean
    promote_metric: str = "test_top1"
    min_gain: float = Field(0.01, ge=0, le=1)  # a gain of a score in [0, 1]

    @field_validator("promote_metric")
    @classmethod
    def _not_leaky(cls, key: str) -> str:
        if key.split(".")[0] == PAPER_LEAKY_KEY:
            raise ValueError(
                f"'{key}' is a paper-leaky score (the test block chose its weights): the registry never promotes on it"
            )
        return key


# NAO's HeadYaw is rated at about 8.3 rad/s (475 deg/s): no speed limit above what the joint can do
MAX_HEAD_SPEED_DEG_S = 480.0


class RuntimeParams(_Section):
    """`gazemimic robot`: loop rate, head limits and smoothing, fault handling, and the perception rules'
    thresholds (the paper's "kinematic energy" cut-offs). The runtime reads only this section. Each
    field's meaning is its `description`, here only (params.yaml lists the values)."""

    hz: float = Field(10.0, gt=0, le=100, description="decisions per second (the model card's 0.1 s step: 10)")
    max_yaw_deg: float = Field(
        119.5,
        gt=0,
        le=180,
        description="|head pan| limit in degrees; each robot caps it at its own joint's range (NAO's HeadYaw, "
        "nao:// and ros2:type=joint_angles: +-119.5; other ros2: robots: their limit=)",
    )
    max_pitch_deg: float = Field(
        25.0,
        ge=0,
        le=90,
        description="|head tilt| limit in degrees (aim entity: the head tilts to the attended person's head or a seen "
        "object's height); each robot caps it at its own tilt joint's range (NAO's HeadPitch: 29.5 down, ros2: "
        "pitch_limit=); 0: the head never tilts",
    )
    head_height_m: float = Field(
        0.0,
        ge=-5,
        le=5,
        description="the robot's head (its tilt axis) above the origin of the perception's frame, m: what a "
        "person's or an object's height is seen from (the Kinect's frame: the sensor; ros2: frame=)",
    )
    # the one range of each setting: params.yaml is checked against it, and the CLI options that override a
    # setting take their bounds from here (stages.options.setting_number)
    max_speed_deg_s: float = Field(
        120.0, gt=0, le=MAX_HEAD_SPEED_DEG_S, description="rate limit of the commanded head yaw, deg/s"
    )
    min_move_s: float = Field(
        0.3, ge=0.1, le=10, description="shortest minimum-jerk approach to a new target, s (one 0.1 s step at least)"
    )
    deadband_deg: float = Field(2.0, ge=0, le=45, description="target changes smaller than this are ignored, deg")
    top_k_min_ratio: float = Field(
        0.5, gt=0, le=1, description="--top-k > 1: a candidate class needs >= this share of the best probability"
    )
    aim: Literal["entity", "class"] = Field(
        "entity",
        description="where the head goes: `entity`, the live direction of the entity the model attends to (a "
        "model with an attention output, the pointer; a model without one aims by class), or `class`, the centre "
        "of the predicted class's bin (the paper's networks)",
    )
    aim_margin_deg: float = Field(
        20.0,
        ge=0,
        le=180,
        description="aim entity: an attended entity more than this outside the predicted class's bin is not "
        "trusted, and the head goes to the bin's centre, deg",
    )
    silence_timeout_s: float = Field(
        1.0, gt=0, le=60, description="perception silent longer than this: hold the head ..."
    )
    silence_hold_s: float = Field(1.0, ge=0, le=60, description="... this long, then ease back ahead")
    max_people: int = Field(
        16,
        ge=1,
        le=64,
        description="people one perception frame keeps (a source that tracks more keeps the speakers first, then "
        "those already kept, then the nearest ahead); the room's person slots are filled from them",
    )
    # perception (gazemimic.runtime.people, .rules): who is where, doing what -> the room's entity state
    slot_hysteresis_deg: float = Field(
        8.0, ge=0, le=180, description="two people swap person slots only once this far out of left-to-right order, deg"
    )
    moving_speed_m_s: float = Field(
        0.2, gt=0, le=100, description="hip (spine_base) speed that counts as moving, over moving_window_s"
    )
    moving_window_s: float = Field(0.4, gt=0, le=60, description="the window of moving_speed_m_s, s")
    waving_window_s: float = Field(
        1.2,
        gt=0,
        le=60,
        description="waving: hand above the shoulder within this window, s, "
        "with lateral travel >= waving_min_amplitude_m and >= waving_min_reversals",
    )
    waving_min_amplitude_m: float = Field(0.08, gt=0, le=10, description="waving: lateral hand travel, m")
    waving_min_reversals: int = Field(2, ge=1, le=100, description="waving: direction changes of the hand")
    pointing_elbow_deg: float = Field(150.0, gt=90, le=180, description="pointing: elbow at least this straight, deg")
    pointing_min_raise_deg: float = Field(
        40.0, gt=0, lt=180, description="pointing: the arm at least this far from hanging down, deg"
    )
    pointing_target_max_deg: float = Field(
        30.0,
        gt=0,
        le=180,
        description="pointing: the pointed-at entity lies within this angle of the arm's direction, deg",
    )
    speaking_confidence: float = Field(0.5, ge=0, le=1, description="audio beam confidence that counts as a sound")
    speaking_max_deg: float = Field(
        15.0, gt=0, le=180, description="a beam within this of a body is that person speaking, deg"
    )
    speaking_hold_s: float = Field(0.3, ge=0, le=60, description="speaking stays on this long after the beam, s")
    sound_min_separation_deg: float = Field(
        25.0, gt=0, le=180, description="a beam this far from every body is a non-human sound ..."
    )
    sound_object_max_deg: float = Field(
        45.0, gt=0, le=180, description="... of the sounding scenario object nearest in azimuth (within this), deg"
    )
    object_event_hold_s: float = Field(
        0.5, ge=0, le=60, description="an object event (or attributed sound) stays on this long, s"
    )
    entering_edge_deg: float = Field(
        25.0, ge=0, le=180, description="a body first tracked beyond this azimuth is entering, for entering_s"
    )
    entering_s: float = Field(3.0, gt=0, le=60, description="how long a body counts as entering, s")
    conversation_window_s: float = Field(
        2.5, gt=0, le=600, description="two present people who both spoke within this are in conversation, s"
    )
    # robot connection
    reconnect_initial_s: float = Field(0.25, gt=0, le=3600, description="NAO reconnect backoff: doubles from this ...")
    reconnect_max_s: float = Field(5.0, gt=0, le=3600, description="... up to this, s")
    udp_max_per_step: int = Field(
        512,
        ge=1,
        le=1_000_000,
        description="Kinect datagrams parsed per step at most (the newest; older ones are skipped as stale)",
    )
    udp_allow_from: list[str] = Field(
        default_factory=list,
        max_length=64,
        description="the Kinect bridges (IP addresses) whose frames are read; empty: the first sender, until it has "
        "been silent for silence_timeout_s. Frames of any other sender are counted and dropped",
    )

    @field_validator("udp_allow_from")
    @classmethod
    def _ip_addresses(cls, value: list[str]) -> list[str]:
        import ipaddress

        for address in value:
            try:
                ipaddress.ip_address(address)
            except ValueError:
                raise ValueError(f"{address!r} is not an IP address (e.g. 192.168.1.20 or ::1)") from None
        return value


# the registered model (registry.json key, `gazemimic-pooled`) of the pointer fit on every study and laid
# out for `package.room`; `package.scenario: pooled` ships it
POOLED = "pooled"


class PackageParams(_Section):
    """`gazemimic package`: the robot runtime image (Dockerfile) with one exported model."""

    # auto: python:3.11-slim when its registry answers, else the local Debian base (gazemimic base-image)
    base_image: str = Field("auto", min_length=1)
    # whose registered model goes into the image: a scenario of `scenarios`, or `pooled` (the pointer fit on
    # every study, laid out for `room`)
    scenario: str = "scenario2"
    # the room the pooled pointer is laid out for (stage pooled-export): a scenario file, with a study or not
    room: str = Field("data/rooms/lab.yaml", min_length=1)
    # champion: the registry's (models/registry.json); or a folder name under models/<scenario>/
    model: str = Field("champion", pattern=r"^[A-Za-z0-9_.-]+$")
    tag_prefix: str = Field(
        "gazemimic-runtime", pattern=r"^[a-z0-9]+([._/:-][a-z0-9]+)*$"
    )  # <prefix>:<version>-<scenario>
    # image variants built beside the default one, each by its own stage package-variant@<variant>
    # (models/image-<variant>/): [ros2] = the ROS 2 image too (extras runtime,ros2; docs/ros2.md); [] = none
    variants: list[Literal["ros2"]] = Field([], max_length=1)


ModelChoice = Literal["lstm", "transformer", "pointer"]


class ReplayParams(_Section):
    """`replay`: the model whose gaze the replay video draws beside the humans' (one of `models`)."""

    model: ModelChoice = "pointer"


class TransferParams(_Section):
    """`transfer`: the models that are re-targeted to the other studies' rooms and scored there (only the
    pointer can be: the paper's networks read anonymous columns); [] when the pointer is not trained."""

    models: list[Literal["pointer"]] = Field(["pointer"], max_length=1)


class RobustnessParams(_Section):
    """`robustness`: the models trained and scored again on a study simulated under another account of
    attention (stages robustness@<scenario>-<behaviour>, then robustness-report: reports/robustness.md
    beside the main pipeline's salience scores). `behaviours: []` runs none of it."""

    # the other accounts of attention (the main pipeline's study is simulate.behaviour's); one at most:
    # its report is one file
    behaviours: list[Literal["race"]] = Field(["race"], max_length=1)
    seed: int = Field(11, ge=0, le=2**32 - 1)  # the robustness study's own simulation seed
    participants: int | None = Field(None, ge=1, le=999)  # None: simulate.participants
    # training seeds of each time_block fold; None: the main pipeline's (cv.seeds, cv.one_seed models one)
    seeds: int | None = Field(None, ge=1, le=10)
    # trained under time_block with the main pipeline's settings; each must be in `models` (its salience
    # scores come from the evaluate stages)
    models: list[ModelChoice] = Field(["lstm", "pointer"], min_length=1)


# where the robustness stages keep a study simulated under another behaviour model (dvc.yaml's
# data/robustness/<room>-<behaviour>/{raw,interim,processed,augment})
ROBUSTNESS_DATA = "data/robustness"


class Params(_Section):
    # the rooms with the paper's reproduction: every model of `models` cross-validated, evaluated, exported
    scenarios: list[str] = Field(min_length=1)
    # every room with a study (simulate, ingest, frames, augment, and the robustness studies): `scenarios`
    # and the rooms only the transfer and pooled (leave-one-room-out) pointer fits learn from
    studies: list[str] = Field(min_length=1)
    # the models every per-model stage (train, export, responses) runs for, and evaluate/register read
    models: list[ModelChoice] = Field(["lstm", "transformer", "pointer"], min_length=1)
    transfer: TransferParams = TransferParams()
    replay: ReplayParams = ReplayParams()
    robustness: RobustnessParams = RobustnessParams()
    data: DataParams = DataParams()
    simulate: SimulateParams = SimulateParams()
    ingest: IngestParams
    frames: FramesParams = FramesParams()
    windows: WindowParams = WindowParams()
    augment: AugmentParams = AugmentParams()
    cv: CVParams = CVParams()
    train: TrainParams = TrainParams()
    machine: MachineParams = MachineParams()
    mlflow: MlflowParams = MlflowParams()
    registry: RegistryParams = RegistryParams()
    labels: dict[str, LabelSpec] = {}  # overrides of a scenario file's class_edges_deg
    runtime: RuntimeParams = RuntimeParams()
    package: PackageParams = PackageParams()

    @model_validator(mode="after")
    def _distinct_lists(self) -> Params:
        for name in ("scenarios", "studies", "models"):
            values = getattr(self, name)
            if len(set(values)) != len(values):
                raise ValueError(f"{name} lists an entry twice: {values}")
        unstudied = [s for s in self.scenarios if s not in self.studies]
        if unstudied:
            raise ValueError(
                f"scenarios {unstudied} must also be in studies {self.studies}: their study is simulated there"
            )
        if self.replay.model not in self.models:
            raise ValueError(f"replay.model '{self.replay.model}' must be one of models {self.models}")
        untrained: list[str] = [m for m in self.transfer.models if m not in self.models]
        if untrained:
            raise ValueError(
                f"transfer.models {untrained} must also be in models {self.models} (set transfer.models: [])"
            )
        robust = self.robustness.models
        if len(set(robust)) != len(robust):
            raise ValueError(f"robustness.models lists an entry twice: {robust}")
        untrained = [m for m in robust if m not in self.models]
        if untrained:
            raise ValueError(
                f"robustness.models {untrained} must also be in models {self.models}: their salience "
                "scores come from the evaluate stages"
            )
        if self.package.scenario == POOLED and not self.transfer.models:
            raise ValueError("package.scenario 'pooled' needs the pooled pointer: transfer.models [pointer]")
        if self.package.scenario not in [*self.scenarios, POOLED]:
            raise ValueError(
                f"package.scenario '{self.package.scenario}' must be one of scenarios {self.scenarios} or "
                f"'{POOLED}': the registered model whose champion goes into the runtime image"
            )
        stray = [s for s in self.labels if s not in self.studies]
        if stray:
            raise ValueError(f"labels overrides the class edges of {stray}, not in studies {self.studies}")
        return self

    def study_files(self, room: str, behaviour: str) -> tuple[Path, Path]:
        """(frames.parquet, augmented.npz) of a room's study under a behaviour model: the main study's for
        `simulate.behaviour`, the robustness stages' for the others (as dvc.yaml lays them out)."""
        if behaviour == self.simulate.behaviour:
            root = Path(self.data.processed_dir) / room
            return root / "frames.parquet", root / "augment" / "augmented.npz"
        root = Path(ROBUSTNESS_DATA) / f"{room}-{behaviour}"
        return root / "processed" / "frames.parquet", root / "augment" / "augmented.npz"

    def label_spec(self, scenario: Scenario) -> LabelSpec:
        """The scenario's class edges: `labels.<name>` in params.yaml where it is given, else the scenario
        file's `class_edges_deg` (a room's classes are part of the room; params may override them)."""
        override = self.labels.get(scenario.name)
        if override is not None:
            return override
        if scenario.class_edges_deg is None:
            raise GazemimicError(
                f"scenario '{scenario.name}': no class edges: give class_edges_deg in its scenario file "
                f"(or labels.{scenario.name}.edges in params.yaml)"
            )
        return LabelSpec(edges=list(scenario.class_edges_deg))


# --- loading ------------------------------------------------------------------------------------


def validation_message(source: object, exc: ValidationError) -> str:
    """One line per pydantic error, each naming the file and the dotted field."""
    errors = exc.errors()
    # a union (a section or a file name) fails in each branch: the branch that was given a mapping where
    # it wanted a string or a number says nothing the other branch does not say better
    relevant = [e for e in errors if not (e["type"].endswith("_type") and isinstance(e.get("input"), (dict, list)))]
    lines = []
    for err in relevant or errors:
        # pydantic names a union's branch in the location (`function-after[...]`, `str`, a class name)
        parts = [str(p) for p in err["loc"] if not _is_branch_tag(p)]
        field = ".".join(parts) or "(top level)"
        lines.append(f"{source}: {field}: {err['msg']}")
    return "; ".join(lines)


_BRANCH_TYPES = frozenset({"str", "int", "float", "bool", "list", "dict", "none", "tuple"})


def _is_branch_tag(part: object) -> bool:
    if not isinstance(part, str):
        return False
    return "[" in part or part in _BRANCH_TYPES or part in _model_names(BaseModel)


def _model_names(cls: type) -> set[str]:
    """The names of the pydantic models (the branch tags of a union of models)."""
    names: set[str] = set()
    sub: type
    for sub in cls.__subclasses__():
        names |= {sub.__name__} | _model_names(sub)
    return names


# No YAML input of ours is near these (params.yaml ~10 kB, a scenario ~20 kB): a file beyond them is not
# one, and a few hundred bytes of nested aliases once expanded to 2.6 GB inside the validation (#27 case 13).
MAX_YAML_BYTES = 4 << 20
MAX_YAML_VALUES = 200_000


def _expanded_values(node: Any, memo: dict[int, int]) -> int:
    """How many values the document holds once every alias is expanded (each shared node counted at each
    use, but computed once: the count of a billion-laughs file is a big number, not a big walk)."""
    key = id(node)
    if key in memo:
        return memo[key]
    memo[key] = 1  # a node that contains itself (a recursive alias) is counted once
    if isinstance(node, yaml.SequenceNode):
        memo[key] = 1 + sum(_expanded_values(child, memo) for child in node.value)
    elif isinstance(node, yaml.MappingNode):
        memo[key] = 1 + sum(_expanded_values(k, memo) + _expanded_values(v, memo) for k, v in node.value)
    return memo[key]


def read_yaml(path: Path) -> Any:
    """A YAML input (params.yaml, a scenario, a format profile): a regular file under MAX_YAML_BYTES whose
    aliases expand to at most MAX_YAML_VALUES values, or one line naming the file."""
    import stat

    try:
        info = path.stat()
    except FileNotFoundError:
        raise GazemimicError(f"{path}: file not found") from None
    except OSError as exc:
        raise GazemimicError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if not stat.S_ISREG(info.st_mode):  # a FIFO would block the read forever, a device never end
        raise GazemimicError(f"{path}: not a regular file")
    try:
        with path.open("rb") as f:
            data = f.read(MAX_YAML_BYTES + 1)
        if len(data) > MAX_YAML_BYTES:
            raise GazemimicError(f"{path}: over {MAX_YAML_BYTES >> 20} MiB: not a settings file")
        text = data.decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise GazemimicError(f"{path}: cannot read: {exc}") from None
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        if _expanded_values(node, {}) > MAX_YAML_VALUES:
            raise GazemimicError(f"{path}: more than {MAX_YAML_VALUES:,} values once its aliases are expanded")
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        row = f":{mark.line + 1}" if mark is not None else ""
        raise GazemimicError(f"{path}{row}: not valid YAML: {getattr(exc, 'problem', exc)}") from None
    except RecursionError:
        raise GazemimicError(f"{path}: nested too deeply to be a settings file") from None
    finally:
        loader.dispose()


def read_json(path: Path, *, what: str, missing: str, hint: str) -> Any:
    """The content of a JSON file another stage wrote, or one GazemimicError naming the file, what is wrong
    and `hint` (the rerun that makes it)."""
    import json

    if not path.exists():
        raise GazemimicError(f"{path}: {missing} ({hint})")
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise GazemimicError(f"{path}: unreadable {what} ({exc}; {hint})") from None


def load_params(path: Path | str = DEFAULT_PARAMS) -> Params:
    path = Path(path)
    raw = read_yaml(path)
    if not isinstance(raw, dict):
        raise GazemimicError(f"{path}: expected a mapping of sections at the top level")
    try:
        params = Params.model_validate(raw)
    except ValidationError as exc:
        raise GazemimicError(validation_message(path, exc)) from None
    return traced(params)


def load_format_profile(path: Path | str) -> FormatProfile:
    path = Path(path)
    raw = read_yaml(path)
    try:
        return FormatProfile.model_validate(raw)
    except ValidationError as exc:
        raise GazemimicError(validation_message(path, exc)) from None
