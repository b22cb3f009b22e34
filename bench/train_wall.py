"""Training wall time in `make repro`: the pointer against the LSTM.

Two ways, both printing per scenario and model the fits and their seconds per protocol, and the
pointer/LSTM ratio over what both models run (the honest protocols and the final fit; the LSTM's
paper-leaky variant, which the pointer does not run, is counted apart). Target (issue #10): the
pointer costs no more wall time than the LSTM, ratio <= 1.00 on what both run.

- From the train stages' own records (default): every fit's wall time is in
  models/<scenario>/<model>/train.json (`seconds`, measured around `Trainer.fit`), written by one
  `dvc repro` on one machine. On a machine whose load changes during the run, the two models trained
  at different times saw different loads.
- `--fit`: the fits themselves, here and now, the LSTM's and the pointer's of each fold one after
  the other (the same folds, seeds and settings as the train stage, from params.yaml and the frames
  and augment outputs), so both sides see the same load. No MLflow, nothing written.

    .venv/bin/python bench/train_wall.py [--models models] [--scenarios scenario1 scenario2]
    .venv/bin/python bench/train_wall.py --fit [--scenarios scenario2] [--params params.yaml]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LEAKY = "time_block_paper_leaky"


def fit_seconds(train_json: Path) -> dict[str, tuple[int, float]]:
    """{protocol or "final": (fits, seconds)} of one train stage."""
    runs = json.loads(train_json.read_text())["runs"]
    out = {}
    for name, run in runs.items():
        fits = [run] if name == "final" else run["folds"]
        out[name] = (len(fits), sum(float(f["seconds"]) for f in fits))
    return out


def fit_side_by_side(scenario: str, params_path: Path) -> dict[str, dict[str, tuple[int, float]]]:
    """{model: {protocol or "final": (fits, seconds)}}: every fit of the train stage for the LSTM and the
    pointer, the two models' fits of each fold back to back."""
    from gazemimic.config import PAPER_LEAKY_PROTOCOL, load_params
    from gazemimic.data.scenario import load_scenario
    from gazemimic.models import PointerLayout
    from gazemimic.models.checkpoint import Scaler
    from gazemimic.training.fit import fit_one
    from gazemimic.training.train import (
        data_folds,
        final_fold,
        fit_seed,
        leaky_part,
        load_training_data,
        training_part,
        training_seeds,
    )

    params = load_params(params_path)
    params = params.model_copy(update={"machine": params.machine.model_copy(update={"progress_bar": False})})
    sc = load_scenario(ROOT / params.data.scenarios_dir / f"{scenario}.yaml")
    spec = params.label_spec(sc)
    processed = ROOT / params.data.processed_dir / scenario
    data = load_training_data(sc, processed / "frames.parquet", processed / "augment" / "augmented.npz", params)
    cv = params.cv
    layout = PointerLayout.from_scenario(sc, spec.edges).to_dict()
    out: dict[str, dict[str, tuple[int, float]]] = {"lstm": {}, "pointer": {}}

    def part(model: str, fold, protocol: str, seed: int):
        pointer = model == "pointer"
        return training_part(data, fold, spec.n_classes, params, pointer=pointer, seed=seed, protocol=protocol)[0]

    def layout_of(model: str) -> dict | None:
        return layout if model == "pointer" else None

    def add(model: str, name: str, seconds: float) -> None:
        n, total = out[model].get(name, (0, 0.0))
        out[model][name] = (n + 1, total + seconds)

    for protocol in cv.protocols:
        for fold in data_folds(data, protocol, params):
            for model in ("lstm", "pointer"):
                arrays = part(model, fold, protocol, cv.seed + fold.index)
                for s in range(training_seeds(cv, protocol, model)):
                    _, _, info = fit_one(
                        arrays,
                        model,
                        spec.n_classes,
                        params,
                        seed=fit_seed(params, fold.index, s),
                        layout=layout_of(model),
                    )
                    add(model, protocol, info["seconds"])
            print(
                f"{scenario} {protocol} fold {fold.index}: lstm {out['lstm'][protocol][1]:.0f} s, "
                f"pointer {out['pointer'][protocol][1]:.0f} s so far",
                file=sys.stderr,
            )
    if cv.runs_paper_leaky("lstm"):
        leaky_scaler = Scaler.fit(data.X)
        for fold in data_folds(data, "time_block", params):
            arrays, _ = leaky_part(data, fold, spec.n_classes, params, seed=cv.seed + fold.index)
            for s in range(training_seeds(cv, "time_block", "lstm")):
                _, _, info = fit_one(
                    arrays, "lstm", spec.n_classes, params, seed=fit_seed(params, fold.index, s), scaler=leaky_scaler
                )
                add("lstm", PAPER_LEAKY_PROTOCOL, info["seconds"])
    fold = final_fold(data, params)
    for model in ("lstm", "pointer"):
        # the final fit's training part is drawn with cv.seed, as the train stage draws it
        _, _, info = fit_one(
            part(model, fold, cv.default, cv.seed),
            model,
            spec.n_classes,
            params,
            seed=params.train.seed,
            layout=layout_of(model),
        )
        add(model, "final", info["seconds"])
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", type=Path, default=ROOT / "models")
    ap.add_argument("--scenarios", nargs="+", default=["scenario1", "scenario2"])
    ap.add_argument(
        "--fit", action="store_true", help="fit both models here, fold by fold, instead of reading train.json"
    )
    ap.add_argument("--params", type=Path, default=ROOT / "params.yaml")
    args = ap.parse_args(argv)
    totals = {"lstm": [0.0, 0.0], "pointer": [0.0, 0.0]}  # [shared protocols + final, all]
    for scenario in args.scenarios:
        fitted = fit_side_by_side(scenario, args.params) if args.fit else None
        for model in totals:
            path = args.models / scenario / model / "train.json"
            if fitted is None and not path.exists():
                print(f"{path}: not found (run dvc repro train@{scenario}-{model})", file=sys.stderr)
                return 1
            per = fitted[model] if fitted is not None else fit_seconds(path)
            shared = sum(s for name, (_, s) in per.items() if name != LEAKY)
            totals[model][0] += shared
            totals[model][1] += sum(s for _, s in per.values())
            parts = ", ".join(f"{name} {n} fits {s:.0f} s" for name, (n, s) in per.items())
            print(f"{scenario:10s} {model:8s} {shared:7.1f} s without the paper-leaky variant ({parts})")
    (lstm_shared, lstm_all), (ptr_shared, _) = totals["lstm"], totals["pointer"]
    print(
        f"pointer / LSTM wall time, what both run: {ptr_shared:.0f} / {lstm_shared:.0f} s = "
        f"{ptr_shared / lstm_shared:.2f}"
    )
    print(
        f"pointer / LSTM wall time, the LSTM's paper-leaky fits counted: {ptr_shared:.0f} / {lstm_all:.0f} s "
        f"= {ptr_shared / lstm_all:.2f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
