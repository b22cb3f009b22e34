"""The model card: what an exported ONNX model needs to be used without its training code.

`model.json` lies beside `model.onnx` (and is copied into the ONNX file's metadata_props, without the
file's own hash, which it cannot contain). The runtime reads only this card and the ONNX file.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from gazemimic.artifacts import CARD, ONNX
from gazemimic.errors import GazemimicError

CARD_FORMAT = "gazemimic-model-card/1"
METADATA_KEY = "gazemimic_model_card"  # key of the card in the ONNX metadata_props

Angle = Annotated[float, Field(ge=-180.0, le=180.0, allow_inf_nan=False)]
Name = Annotated[str, Field(min_length=1, max_length=256)]


class CardCheck(BaseModel):
    """What the runtime relies on in a card, checked before it is used: a card is input like any file
    (a class centre of 1000 deg or NaN must be refused here, not clamped somewhere later)."""

    model_config = ConfigDict(extra="ignore")

    scenario: Name
    model: Name
    feature_names: list[Name] = Field(min_length=1, max_length=4096)
    window: int = Field(ge=1, le=10_000)
    step_s: float = Field(gt=0.0, le=10.0, allow_inf_nan=False)
    class_edges_deg: list[Angle] = Field(min_length=3, max_length=65)
    class_centres_deg: list[Angle] = Field(min_length=2, max_length=64)
    input_name: Name
    output_name: Name
    opset: int = Field(ge=1, le=1000)
    onnx_sha256: str = Field(pattern=r"^([0-9a-f]{64})?$")
    attention_output: str = Field("", max_length=256)
    attention_names: list[Name] = Field(default_factory=list, max_length=4096)
    trained_on: Name | list[Name] = Field(default_factory=list)

    @field_validator("window", "step_s", "class_edges_deg", "class_centres_deg", "opset", mode="before")
    @classmethod
    def _numbers_are_numbers(cls, value):
        # JSON true would otherwise pass as 1
        values = value if isinstance(value, list) else [value]
        if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in values):
            raise ValueError("must be a number (or a list of numbers), not a boolean or a string")
        return value

    @model_validator(mode="after")
    def _consistent(self) -> CardCheck:
        e, c = self.class_edges_deg, self.class_centres_deg
        if any(b <= a for a, b in zip(e, e[1:])):
            raise ValueError("class_edges_deg must increase strictly")
        if len(e) != len(c) + 1:
            raise ValueError(
                f"class_edges_deg has {len(e)} entries, class_centres_deg {len(c)}: edges must be one more"
            )
        outside = [k for k, centre in enumerate(c) if not e[k] <= centre <= e[k + 1]]
        if outside:
            raise ValueError(f"class_centres_deg[{outside[0]}] = {c[outside[0]]:g} lies outside its class's edges")
        if bool(self.attention_output) != bool(self.attention_names):
            raise ValueError("attention_output and attention_names go together")
        return self


@dataclass(frozen=True)
class ModelCard:
    scenario: str
    model: str  # "lstm" | "transformer" | "pointer"
    feature_names: list[str]  # the model input's columns (the room's), in order, as the scene matrix names them
    window: int  # steps per input window (30)
    step_s: float  # seconds per step (0.1)
    class_edges_deg: list[float]
    class_centres_deg: list[float]  # the yaw each class stands for (viewer's frame, + = right)
    # the scenario file's content (entities, events, features, near_m): the runtime rebuilds the 24
    # features from perception exactly as the scene matrix defines them (gazemimic.data.scene)
    scenario_spec: dict[str, Any] = field(default_factory=dict)
    input_name: str = "x"
    output_name: str = "proba"
    opset: int = 17
    exporter: str = "legacy"
    onnx_sha256: str = ""  # sha256 of model.onnx (empty inside the ONNX metadata copy)
    training_data: dict[str, str] = field(default_factory=dict)  # DVC content hashes of the data it learned from
    params: dict[str, Any] = field(default_factory=dict)
    cv_results: dict[str, Any] = field(default_factory=dict)  # per protocol: test/ceiling scores
    package_version: str = ""
    git_commit: str = ""  # the commit it was trained at (git_commit() of the train stage; "-dirty": with local changes)
    # the MLflow run of the final fit that made these weights (its checkpoint's fit.run_id; train.json
    # runs.final.run_id): the training run a registered version and the image lead back to
    training_run_id: str = ""
    # the pointer: its second ONNX output, the names of its columns (the entities, then "ahead"), and
    # the layout it reads (entities, directions, modalities); empty for the paper's networks
    attention_output: str = ""
    attention_names: list[str] = field(default_factory=list)
    layout: dict[str, Any] = field(default_factory=dict)
    # the studies (rooms) whose participants trained it, and the room (scenario) it is laid out for; they
    # differ for a model re-targeted with `gazemimic retarget` and for a pooled pointer
    trained_on: list[str] = field(default_factory=list)
    targeted_to: str = ""
    format: str = CARD_FORMAT

    @property
    def n_classes(self) -> int:
        return len(self.class_centres_deg)

    # Not named `scenario`: a method of that name would replace the `scenario` field's default (the
    # dataclass then refuses the fields after it, and the module does not import).
    def scenario_definition(self):
        """The scenario this model was trained on, as a validated `Scenario`."""
        from gazemimic.data.scenario import Scenario

        return Scenario.model_validate(self.scenario_spec)

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2, sort_keys=False) + "\n"

    def without_hash(self) -> ModelCard:
        from dataclasses import replace

        return replace(self, onnx_sha256="")

    @classmethod
    def from_dict(cls, data: dict, source: object = "model card") -> ModelCard:
        if not isinstance(data, dict) or data.get("format") != CARD_FORMAT:
            raise GazemimicError(f"{source}: not a gazemimic model card (format {CARD_FORMAT} expected)")
        try:
            CardCheck.model_validate(data)
        except ValidationError as exc:
            from gazemimic.config import validation_message

            raise GazemimicError(validation_message(source, exc)) from None
        known = set(cls.__dataclass_fields__)
        fields = {k: v for k, v in data.items() if k in known}
        if isinstance(fields.get("trained_on"), str):  # a card of one study may name it as a string
            fields["trained_on"] = [fields["trained_on"]] if fields["trained_on"] else []
        try:
            card = cls(**fields)
        except TypeError as exc:
            raise GazemimicError(f"{source}: incomplete model card: {exc}") from None
        if len(card.class_edges_deg) != card.n_classes + 1:
            raise GazemimicError(f"{source}: class_edges_deg must have one more entry than class_centres_deg")
        return card

    @classmethod
    def load(cls, path: Path) -> ModelCard:
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise GazemimicError(f"{path}: model card not found") from None
        except (OSError, ValueError) as exc:
            raise GazemimicError(f"{path}: unreadable model card: {exc}") from None
        return cls.from_dict(data, path)


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with Path(path).open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


# ModelProto.metadata_props (field 14), each a StringStringEntryProto {key = 1, value = 2}: read and
# written here from the file's bytes, since the runtime has onnxruntime but not the onnx package
_METADATA_FIELD, _ENTRY_KEY, _ENTRY_VALUE = 14, 1, 2


def _varint(buf: bytes, i: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        if i >= len(buf) or shift > 63:
            raise ValueError("a truncated or overlong varint")
        byte = buf[i]
        i += 1
        value |= (byte & 0x7F) << shift
        if byte < 0x80:
            return value, i
        shift += 7


def _fields(buf: bytes, start: int, end: int):
    """(number, payload span or None, field span) of each field of a protobuf message in buf[start:end]."""
    i = start
    while i < end:
        first = i
        key, i = _varint(buf, i)
        number, wire = key >> 3, key & 7
        payload = None
        if wire == 0:
            _, i = _varint(buf, i)
        elif wire == 1:
            i += 8
        elif wire == 5:
            i += 4
        elif wire == 2:
            n, i = _varint(buf, i)
            payload, i = (i, i + n), i + n
        else:
            raise ValueError(f"wire type {wire}")
        if i > end:
            raise ValueError("a field runs past the end")
        yield number, payload, (first, i)


def _entry(buf: bytes, span: tuple[int, int]) -> tuple[str, str]:
    key = value = ""
    for number, payload, _ in _fields(buf, *span):
        if payload is not None and number in (_ENTRY_KEY, _ENTRY_VALUE):
            text = buf[payload[0] : payload[1]].decode("utf-8")
            key, value = (text, value) if number == _ENTRY_KEY else (key, text)
    return key, value


def onnx_metadata(onnx_path: Path) -> dict[str, str]:
    """The metadata_props of an ONNX file, read from its bytes (no model is loaded)."""
    buf = Path(onnx_path).read_bytes()
    try:
        return {
            k: v
            for number, payload, _ in _fields(buf, 0, len(buf))
            if number == _METADATA_FIELD and payload is not None
            for k, v in [_entry(buf, payload)]
        }
    except (ValueError, UnicodeDecodeError) as exc:
        raise GazemimicError(f"{onnx_path}: not a readable ONNX file ({exc})") from None


def _length_delimited(number: int, payload: bytes) -> bytes:
    def varint(n: int) -> bytes:
        out = bytearray()
        while n >= 0x80:
            out.append((n & 0x7F) | 0x80)
            n >>= 7
        out.append(n)
        return bytes(out)

    return varint(number << 3 | 2) + varint(len(payload)) + payload


def seal(onnx_path: Path, card: ModelCard) -> ModelCard:
    """Embed `card` (without its hash) in the ONNX file's metadata, replacing an earlier copy, and write
    it beside the file with the file's new sha256: a card the runtime accepts (`verified_card`)."""
    from dataclasses import replace

    from gazemimic.artifacts import write_bytes, write_text

    buf = Path(onnx_path).read_bytes()
    kept = bytearray()
    for number, payload, (a, b) in _fields(buf, 0, len(buf)):
        if number == _METADATA_FIELD and payload is not None and _entry(buf, payload)[0] == METADATA_KEY:
            continue
        kept += buf[a:b]
    entry = _length_delimited(_ENTRY_KEY, METADATA_KEY.encode()) + _length_delimited(
        _ENTRY_VALUE, card.without_hash().to_json().encode()
    )
    write_bytes(onnx_path, bytes(kept) + _length_delimited(_METADATA_FIELD, entry))
    sealed = replace(card, onnx_sha256=sha256_file(onnx_path))
    write_text(card_path_for(onnx_path), sealed.to_json())
    return sealed


def _differing_fields(card: ModelCard, other: ModelCard) -> list[str]:
    a, b = asdict(card.without_hash()), asdict(other.without_hash())
    return [k for k in a if a[k] != b.get(k)]


def card_path_for(onnx_path: Path) -> Path:
    return Path(onnx_path).with_name(CARD) if Path(onnx_path).name == ONNX else Path(onnx_path).with_suffix(".json")


def verified_card(onnx_path: Path, card_path: Path | None = None) -> ModelCard:
    """The card of an ONNX file, after checking the file's sha256 against it (a tampered or
    mismatched model is refused with one line saying so)."""
    onnx_path = Path(onnx_path)
    card = ModelCard.load(card_path or card_path_for(onnx_path))
    if not onnx_path.exists():
        raise GazemimicError(f"{onnx_path}: model file not found")
    actual = sha256_file(onnx_path)
    if actual != card.onnx_sha256:
        raise GazemimicError(
            # full digests: two that differ in their last digit look alike when cut short
            f"{onnx_path}: sha256 {actual} does not match its model card's {card.onnx_sha256 or 'none'}: "
            "the file was changed or belongs to another card; refusing to load it"
        )
    # the sha256 protects the ONNX file only: the card beside it must be the one the export embedded
    # in it, or an edited card (shifted class centres) would steer the head (#27 case 2)
    raw = onnx_metadata(onnx_path).get(METADATA_KEY)
    if raw is None:
        raise GazemimicError(
            f"{onnx_path}: no model card embedded in the file (metadata '{METADATA_KEY}'): not a gazemimic "
            "export; export it again (gazemimic export)"
        )
    try:
        embedded = ModelCard.from_dict(json.loads(raw), f"{onnx_path} (embedded card)")
    except ValueError as exc:
        raise GazemimicError(f"{onnx_path}: unreadable embedded model card: {exc}") from None
    differ = _differing_fields(card, embedded)
    if differ:
        raise GazemimicError(
            f"{card_path or card_path_for(onnx_path)}: differs from the card embedded in {onnx_path.name} in "
            f"{', '.join(differ)}: the card was edited; refusing to load it (restore the exported model.json)"
        )
    return card
