"""A trained model on disk: its weights and everything needed to rebuild it and feed it.

The `train` stage writes one per scenario and model (`model.ckpt`); `export`, `retarget` and the
benches read it. On disk it is a plain dict (`torch.load(weights_only=True)` reads it: a checkpoint
that needs pickled objects is not one of ours); in code it is a `Checkpoint`, so a reader names its
fields instead of string keys. The `Scaler` lives here because it is part of the model: the exported
ONNX graph and the robot's runtime apply the same standardisation the network was trained behind.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gazemimic.artifacts import atomic_path
from gazemimic.errors import GazemimicError

FORMAT = "gazemimic-checkpoint/1"
DEFAULT_HIDDEN = 32  # the pointer's scorer width in checkpoints that predate the `hidden` field


@dataclass(frozen=True)
class Scaler:
    """Per-feature standardisation. Fitted on training windows only: fitting on everything leaks."""

    mean: np.ndarray  # (F,)
    std: np.ndarray  # (F,)

    @classmethod
    def identity(cls, n_features: int) -> Scaler:
        """No scaling: for models that read the raw features' meaning (the pointer's 0/1 cues)."""
        return cls(np.zeros(n_features, np.float32), np.ones(n_features, np.float32))

    @classmethod
    def fit(cls, X: np.ndarray) -> Scaler:
        flat = X.reshape(-1, X.shape[-1]).astype(np.float64)
        std = flat.std(axis=0)
        # a feature constant over the training part carries no information there; do not divide by ~0
        return cls(flat.mean(axis=0).astype(np.float32), np.where(std < 1e-6, 1.0, std).astype(np.float32))

    def transform(self, X: np.ndarray) -> np.ndarray:
        return ((X - self.mean) / self.std).astype(np.float32)

    def to_dict(self) -> dict:
        return {"mean": self.mean.tolist(), "std": self.std.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> Scaler:
        return cls(np.asarray(d["mean"], np.float32), np.asarray(d["std"], np.float32))


@dataclass(frozen=True)
class Checkpoint:
    """One trained (or re-targeted) network with its input contract and where it came from."""

    model: str  # a name of gazemimic.models.MODEL_NAMES
    n_classes: int
    state_dict: dict[str, Any]
    scaler: Scaler
    class_edges_deg: list[float]
    class_centres_deg: list[float]
    feature_names: list[str]  # the scenario's feature columns, in input order
    window: int
    step_s: float
    scenario: str  # the study whose room (columns, classes) the network is laid out for
    params: dict[str, Any]  # the windows/augment/cv/train sections it was trained with
    fit: dict[str, Any]  # the final fit's record (train.json's `final`: epochs, run_id, ...)
    provenance: dict[str, Any]  # git commit and the md5s of the data it was trained on
    layout: dict[str, Any] | None = None  # the pointer's entity layout (None for the paper's networks)
    hidden: int = DEFAULT_HIDDEN  # the pointer's scorer width
    # a re-targeted or pooled pointer: the studies (rooms) that trained it ([] = [`scenario`])
    trained_on: list[str] = dataclasses.field(default_factory=list)

    @property
    def training_rooms(self) -> list[str]:
        return list(self.trained_on) or [self.scenario]

    def network(self):
        """The network with these weights, in eval mode."""
        from gazemimic.models import build_model

        net = build_model(
            self.model,
            self.n_classes,
            n_features=len(self.feature_names),
            window=self.window,
            layout=self.layout,
            hidden=self.hidden,
        )
        net.load_state_dict(self.state_dict)
        return net.eval()

    def to_dict(self) -> dict[str, Any]:
        out = {"format": FORMAT, **{f.name: getattr(self, f.name) for f in dataclasses.fields(self)}}
        out["scaler"] = self.scaler.to_dict()
        if not self.trained_on:  # only a re-targeted or pooled one says so
            del out["trained_on"]
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any], *, source: str = "checkpoint") -> Checkpoint:
        if d.get("format") != FORMAT:
            raise GazemimicError(f"{source}: not a gazemimic checkpoint")
        try:
            return cls(
                model=str(d["model"]),
                n_classes=int(d["n_classes"]),
                state_dict=d["state_dict"],
                scaler=Scaler.from_dict(d["scaler"]),
                class_edges_deg=[float(e) for e in d["class_edges_deg"]],
                class_centres_deg=[float(c) for c in d["class_centres_deg"]],
                feature_names=[str(f) for f in d["feature_names"]],
                window=int(d["window"]),
                step_s=float(d["step_s"]),
                scenario=str(d["scenario"]),
                params=d.get("params") or {},
                fit=d.get("fit") or {},
                provenance=d.get("provenance") or {},
                layout=d.get("layout"),
                hidden=int(d.get("hidden") or DEFAULT_HIDDEN),
                trained_on=_rooms(d.get("trained_on")),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise GazemimicError(f"{source}: incomplete gazemimic checkpoint ({type(exc).__name__}: {exc})") from None

    def save(self, path: Path) -> None:
        import torch

        with atomic_path(path) as tmp:
            torch.save(self.to_dict(), tmp)

    @classmethod
    def load(cls, path: Path) -> Checkpoint:
        import torch

        path = Path(path)
        if not path.exists():
            raise GazemimicError(f"{path}: checkpoint not found (run the train stage first)")
        try:  # plain values only: a checkpoint that needs pickled objects is not one of ours
            raw = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as exc:  # noqa: BLE001 - torch raises UnpicklingError, RuntimeError or EOFError here
            raise GazemimicError(
                f"{path}: not a readable gazemimic checkpoint ({str(exc).splitlines()[0][:200]})"
            ) from None
        if not isinstance(raw, dict):
            raise GazemimicError(f"{path}: not a gazemimic checkpoint")
        return cls.from_dict(raw, source=str(path))


def _rooms(value: Any) -> list[str]:
    """`trained_on` as a list: a checkpoint of one study may carry it as a string."""
    if not value:
        return []
    return [str(value)] if isinstance(value, str) else [str(v) for v in value]
