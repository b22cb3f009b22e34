"""What several subcommands share: the argparse number type with its ranges, common options, params."""

from __future__ import annotations

import argparse
import math
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from gazemimic.config import Params

MODEL_CHOICES = ("lstm", "transformer", "pointer")  # gazemimic.config.ModelChoice (no torch import here)
BEHAVIOUR_CHOICES = ("salience", "race")  # gazemimic.data.simulate.BEHAVIOURS, simulate.behaviour in params


def number(kind: type, *, low: float | None = None, high: float | None = None, low_open: bool = False):
    """An argparse type: an int or a finite float within [low, high] ((low, high] with `low_open`).

    NaN and inf are refused here, before any handler runs: a NaN speed limit once pinned the head
    (every comparison with NaN is false, so a `<= 0` check let it through)."""
    what = "an integer" if kind is int else "a number"
    lo = "-inf" if low is None else format(low, "g")
    hi = "inf" if high is None else format(high, "g")
    bounds = f"{'(' if low_open else '['}{lo}, {hi}]"

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
        if (
            not math.isfinite(value)
            or (low is not None and (value < low or (low_open and value == low)))
            or (high is not None and value > high)
        ):
            raise argparse.ArgumentTypeError(f"{text!r} is not {what} in {bounds}")
        return value

    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


POSITIVE: dict[str, Any] = {"low": 0.0, "low_open": True}  # number()'s keywords: a float and a bool


def setting_number(key: str):
    """number() with the range the params.yaml setting `key` (e.g. "runtime.max_speed_deg_s") declares in
    `gazemimic.config` (its ge/gt/le): a CLI option that overrides a setting is held to the bounds of
    params.yaml, from one table."""
    from gazemimic.config import Params

    model: Any = Params
    *sections, name = key.split(".")
    for section in sections:
        model = model.model_fields[section].annotation
    field = model.model_fields[name]
    kw: dict[str, Any] = {}
    for bound in field.metadata:
        if getattr(bound, "gt", None) is not None:
            kw.update(low=float(bound.gt), low_open=True)
        if getattr(bound, "ge", None) is not None:
            kw["low"] = float(bound.ge)
        if getattr(bound, "le", None) is not None:
            kw["high"] = float(bound.le)
    return number(int if field.annotation is int else float, **kw)


def params(args: argparse.Namespace) -> Params:
    """The typed params.yaml of `gazemimic --params`."""
    from gazemimic.config import load_params

    return load_params(args.params)


def scenario_option(p: argparse.ArgumentParser, help: str = "scenario YAML", *, required: bool = True) -> None:
    p.add_argument("--scenario", required=required, help=help)


def model_option(p: argparse.ArgumentParser, help: str | None = None, *, required: bool = True) -> None:
    """--model naming one of the models (train, evaluate, model-info); other commands take a file."""
    p.add_argument("--model", required=required, choices=list(MODEL_CHOICES), help=help)
