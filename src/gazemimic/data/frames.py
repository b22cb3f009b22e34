"""Frames: head-tracking samples resampled to the scenario's 0.1 s grid, labelled, joined with the scene.

Yaw is interpolated on the circle (179 and -179 meet at 180, never at 0). Steps inside a gap of the
log longer than `frames.max_gap_s` stay missing (yaw NaN, label -1) rather than being invented, and a
window that touches a missing step is never used for training.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gazemimic.artifacts import atomic_path, write_json
from gazemimic.config import LabelSpec, Params
from gazemimic.data.angles import wrap180
from gazemimic.data.scenario import Scenario, load_scenario
from gazemimic.data.scene import SceneState, feature_matrix, scene_state
from gazemimic.errors import GazemimicError

log = logging.getLogger("gazemimic.frames")

MISSING = -1  # label of a missing step


# --- numerics -----------------------------------------------------------------------------------------


def resample_circular(time_s: np.ndarray, yaw_deg: np.ndarray, grid_s: np.ndarray, max_gap_s: float) -> np.ndarray:
    """Yaw at each grid time, interpolated along the shorter arc; NaN inside long gaps and off the ends."""
    out = np.full(len(grid_s), np.nan)
    if len(time_s) == 0:
        return out
    unwrapped = np.unwrap(np.asarray(yaw_deg, dtype=np.float64), period=360.0)
    values = np.interp(grid_s, time_s, unwrapped)
    # neighbours: the last sample at or before each grid time and the first at or after it (the same
    # sample when one falls exactly on the grid)
    right = np.searchsorted(time_s, grid_s, side="left")
    left = np.searchsorted(time_s, grid_s, side="right") - 1
    inside = (left >= 0) & (right < len(time_s))
    gap = np.full(len(grid_s), np.inf)
    gap[inside] = time_s[right[inside]] - time_s[left[inside]]
    ok = gap <= max_gap_s
    out[ok] = wrap180(values[ok])
    return out


def label_yaw(yaw_deg: np.ndarray, spec: LabelSpec) -> np.ndarray:
    """Class index per yaw; beyond the outer edges falls in the outer classes; NaN -> MISSING."""
    inner = np.asarray(spec.edges[1:-1], dtype=np.float64)
    labels = np.searchsorted(inner, np.nan_to_num(yaw_deg), side="right").astype(np.int8)
    labels[np.isnan(yaw_deg)] = MISSING
    return labels


def consensus_shares(labels: np.ndarray, n_classes: int) -> np.ndarray:
    """Per step (column), the share of participants (rows) in the modal class; NaN where nobody is valid."""
    counts = np.stack([(labels == c).sum(axis=0) for c in range(n_classes)])
    valid = counts.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(valid > 0, counts.max(axis=0) / valid, np.nan)


def circular_mean_sd(yaw_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per column: circular mean and circular SD in degrees, ignoring NaN."""
    rad = np.deg2rad(yaw_deg)
    s, c = np.nanmean(np.sin(rad), axis=0), np.nanmean(np.cos(rad), axis=0)
    r = np.clip(np.hypot(s, c), 1e-12, 1.0)
    return np.rad2deg(np.arctan2(s, c)), np.rad2deg(np.sqrt(-2.0 * np.log(r)))


# --- windows ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class WindowIndex:
    """Windows of `window` steps: window i covers steps end_step[i]-window+1 .. end_step[i]."""

    participant: np.ndarray  # str
    end_step: np.ndarray  # int
    label: np.ndarray  # int, the class at the window's last step


def window_index(
    participant: np.ndarray, step: np.ndarray, label: np.ndarray, window: int, stride: int = 1
) -> WindowIndex:
    """Windows ending at every `stride`-th step, skipping those that touch a missing step.

    End steps are window-1, window-1+stride, ... for every participant alike, so windows of different
    participants line up step for step (the per-step baselines and the ceiling rely on it).
    """
    parts, ends, labels = [], [], []
    for pid in np.unique(participant):
        rows = participant == pid
        steps, labs = step[rows], label[rows]
        order = np.argsort(steps)
        steps, labs = steps[order], labs[order]
        n = int(steps.max()) + 1
        dense = np.full(n, MISSING, dtype=np.int16)
        dense[steps] = labs
        bad = np.concatenate([[0], np.cumsum(dense == MISSING)])
        end = np.arange(window - 1, n, stride)
        clean = bad[end + 1] - bad[end + 1 - window] == 0
        end = end[clean]
        parts.append(np.full(len(end), pid, dtype=object))
        ends.append(end)
        labels.append(dense[end])
    if not parts:
        return WindowIndex(np.array([], dtype=object), np.array([], dtype=np.int64), np.array([], dtype=np.int64))
    return WindowIndex(
        np.concatenate(parts), np.concatenate(ends).astype(np.int64), np.concatenate(labels).astype(np.int64)
    )


def frames_window_index(frames, window: int, stride: int = 1) -> WindowIndex:
    """`window_index` over a frames table (pandas)."""
    return window_index(
        frames["participant"].to_numpy(), frames["step"].to_numpy(), frames["label"].to_numpy(), window, stride
    )


def window_features(scene: np.ndarray, end_step: np.ndarray, window: int) -> np.ndarray:
    """(N, window, F) windows of the scene matrix ending at each step: every window the pipeline feeds a
    model (training, augmentation, the export's parity sets, transfer) is cut here. The windows of a
    whole scene are those ending at `np.arange(window - 1, len(scene), stride)`: inputs are scene-only and
    every participant's windows end at these same steps (`window_index`), so at the training stride they
    are all the distinct inputs of the training data, held-out windows included."""
    offsets = np.arange(-window + 1, 1)
    return scene[np.asarray(end_step)[:, None] + offsets[None, :]]


def windows(
    frames, scenario: Scenario, window: int = 30, stride: int = 1
) -> tuple[np.ndarray, np.ndarray, WindowIndex]:
    """(X (N, window, F), y (N,), index) for a frames table (pandas) of one scenario."""
    idx = frames_window_index(frames, window, stride)
    scene = feature_matrix(scene_state(scenario))
    return window_features(scene, idx.end_step, window), idx.label, idx


# --- reading a frames table -------------------------------------------------------------------------------


def frames_scene(frames_path: Path, scenario: Scenario) -> np.ndarray:
    """The scene matrix (n_steps, F) that the frames stage joined into `frames_path`: the stages after it
    (augment, train, export, transfer) read it here rather than computing it again from the scenario
    file, so that what they feed a model is what `frames` wrote. Every participant's rows carry the same
    scene, so the first participant's are read."""
    import pandas as pd
    import pyarrow.parquet as pq

    names = list(scenario.feature_names)
    try:
        first = pq.read_table(frames_path, columns=["participant"]).column(0)[0].as_py()
        table = pd.read_parquet(frames_path, columns=["step", *names], filters=[("participant", "==", first)])
    except (OSError, ValueError, KeyError, IndexError) as exc:  # pyarrow: missing columns, not Parquet
        raise GazemimicError(
            f"{frames_path}: not a frames table of {scenario.name} with its {len(names)} feature columns "
            f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}; run its frames stage)"
        ) from None
    steps = table["step"].to_numpy()
    if not np.array_equal(steps, np.arange(scenario.n_steps)):
        raise GazemimicError(
            f"{frames_path}: participant {first} has {len(steps)} steps, not {scenario.name}'s "
            f"0..{scenario.n_steps - 1} (frames of another scenario: run its frames stage)"
        )
    return table[names].to_numpy()


def participant_steps(
    path: Path, n_steps: int, column: str, *, fill, kind: str, written_by: str, dtype=np.float64
) -> np.ndarray:
    """One column of a participant/step table (frames.parquet's `yaw_deg`, the simulated study's
    truth.parquet's `target`) as participants (sorted by id) x steps, `fill` where a step is missing. Rows
    beyond the scenario's `n_steps` are ignored with a warning; none inside it is one clear error (the
    table belongs to another scenario). `kind` names the table in errors, `written_by` its stage."""
    import pandas as pd

    if not Path(path).exists():
        raise GazemimicError(f"{path}: {kind} file not found (the {written_by} stage writes it)")
    try:
        table = pd.read_parquet(path, columns=["participant", "step", column])
    except Exception as exc:  # noqa: BLE001 - pyarrow: missing columns or not a Parquet file
        raise GazemimicError(
            f"{path}: not a {kind} table with columns participant, step, {column} "
            f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})"
        ) from None
    step = table["step"].to_numpy()
    inside = (step >= 0) & (step < n_steps)
    if not inside.any():
        raise GazemimicError(f"{path}: no step in 0..{n_steps - 1}: the {kind} table belongs to another scenario")
    if not inside.all():
        log.warning("%s: %d rows with steps beyond the scenario's %d are ignored", path, int((~inside).sum()), n_steps)
    table = table[inside]
    pid, rows = np.unique(table["participant"].astype(str).to_numpy(), return_inverse=True)
    out = np.full((len(pid), n_steps), fill, dtype=dtype)
    values = table[column]
    out[rows, table["step"].to_numpy().astype(np.int64)] = (
        values.astype(str).to_numpy() if dtype is object else values.to_numpy(dtype=dtype)
    )
    return out


def participant_yaw(frames_path: Path, n_steps: int) -> np.ndarray:
    """Yaw in deg of a frames.parquet as participants (sorted by id) x steps, NaN where a step is missing."""
    return participant_steps(frames_path, n_steps, "yaw_deg", fill=np.nan, kind="frames", written_by="frames")


# --- the stage ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ParticipantFrames:
    participant: str
    yaw_deg: np.ndarray
    coverage: float


# the columns of ingest's samples.parquet that frames reads, and the kind of values each must hold
SAMPLE_COLUMNS = {"participant": "string", "time_s": "number", "yaw_deg": "number", "tracked": "bool"}


def samples_problem(samples) -> str | None:
    """Why a table is not samples frames can use (a Parquet file of something else, #27 case 18), or None:
    a missing column, a column of the wrong kind, or the first row whose time or yaw is not finite."""
    from pandas.api import types

    kinds = {"string": types.is_string_dtype, "number": types.is_numeric_dtype, "bool": types.is_bool_dtype}
    for column, kind in SAMPLE_COLUMNS.items():
        if column not in samples.columns:
            return f"not a samples table (gazemimic ingest's samples.parquet): no column '{column}'"
        dtype = samples[column].dtype
        if not kinds[kind](dtype) or (kind == "number" and types.is_bool_dtype(dtype)):
            return f"column '{column}' holds {dtype} values, not {kind}s: not a samples table (gazemimic ingest)"
    for column in ("time_s", "yaw_deg"):
        bad = np.flatnonzero(~np.isfinite(samples[column].to_numpy(dtype=np.float64)))
        if bad.size:
            return f"row index {int(bad[0])}: {column}: not finite ({samples[column].iloc[bad[0]]}), in {bad.size} rows"
    return None


def build_frames(samples, sc: Scenario, spec: LabelSpec, max_gap_s: float, min_coverage: float):
    """Resample and label every participant; returns (kept, excluded {participant: reason})."""
    grid = np.arange(sc.n_steps) * sc.step_s
    kept: list[ParticipantFrames] = []
    excluded: dict[str, str] = {}
    for pid, group in samples.groupby("participant", sort=True):
        g = group[group["tracked"]].sort_values("time_s")
        yaw = resample_circular(g["time_s"].to_numpy(), g["yaw_deg"].to_numpy(), grid, max_gap_s)
        coverage = float(np.mean(~np.isnan(yaw)))
        if coverage < min_coverage:
            excluded[str(pid)] = (
                f"covers {coverage:.1%} of the scenario's steps, below frames.min_coverage {min_coverage:.0%}"
            )
            continue
        kept.append(ParticipantFrames(str(pid), yaw, coverage))
    return kept, excluded


def _plot_mean_sd(path: Path, state: SceneState, yaw: np.ndarray, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mean, sd = circular_mean_sd(yaw)
    t = state.time_s
    fig, ax = plt.subplots(figsize=(12, 4), dpi=110)
    ax.fill_between(t, mean - sd, mean + sd, color="0.8", label="±1 SD")
    ax.plot(t, mean, color="tab:blue", lw=1.2, label="mean yaw")
    sc = state.scenario
    for ev in sc.events:
        person = sc.entity(ev.entity).kind == "person"
        ax.axvline(ev.t, color="tab:green" if person else "tab:red", lw=0.6, alpha=0.6)
    ax.plot([], [], color="tab:green", lw=0.8, label="human stimulus onset")
    ax.plot([], [], color="tab:red", lw=0.8, label="non-human stimulus onset")
    ax.set(xlabel="time (s)", ylabel="head yaw (deg, + = right)", title=title, xlim=(0, sc.duration_s))
    ax.legend(loc="upper right", fontsize=8, ncols=4)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp)
    plt.close(fig)


def _plot_classes(path: Path, counts: np.ndarray, spec: LabelSpec, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [f"{c}\n[{a:g}, {b:g})" for c, (a, b) in enumerate(zip(spec.edges, spec.edges[1:]))]
    fig, ax = plt.subplots(figsize=(7, 3.5), dpi=110)
    ax.bar(names, counts, color="tab:blue")
    ax.set(xlabel="gaze class (yaw range, deg)", ylabel="labelled steps", title=title)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp)
    plt.close(fig)


def run_frames(scenario_path: Path, samples_path: Path, output: Path, params: Params) -> dict:
    import pandas as pd

    sc = load_scenario(scenario_path)
    spec = params.label_spec(sc)
    if params.windows.length > sc.n_steps:  # no window would fit: 0 windows, and every stage after it empty
        raise GazemimicError(
            f"params windows.length: {params.windows.length} steps is longer than {scenario_path} "
            f"({sc.n_steps} steps of {sc.step_s:g} s): no window fits"
        )
    try:
        samples = pd.read_parquet(samples_path)
    except (OSError, ValueError) as exc:
        raise GazemimicError(f"{samples_path}: cannot read samples: {exc}") from None
    problem = samples_problem(samples)
    if problem is not None:
        raise GazemimicError(f"{samples_path}: {problem}")
    kept, excluded = build_frames(samples, sc, spec, params.frames.max_gap_s, params.frames.min_coverage)
    for pid, reason in excluded.items():
        log.warning("%s: excluded: %s", pid, reason)
    if not kept:
        raise GazemimicError(f"{samples_path}: no participant covers enough of {sc.name} (excluded: {excluded})")
    state = scene_state(sc)
    scene = feature_matrix(state)
    yaw = np.stack([p.yaw_deg for p in kept])
    labels = label_yaw(yaw, spec)
    n_t = sc.n_steps
    table = {
        "participant": np.repeat([p.participant for p in kept], n_t),
        "step": np.tile(np.arange(n_t, dtype=np.int32), len(kept)),
        "time_s": np.tile(state.time_s, len(kept)),
        "yaw_deg": yaw.ravel(),
        "label": labels.ravel(),
    }
    for j, name in enumerate(sc.feature_names):
        table[name] = np.tile(scene[:, j], len(kept))
    output.mkdir(parents=True, exist_ok=True)
    frames = pd.DataFrame(table)
    with atomic_path(output / "frames.parquet") as tmp:
        frames.to_parquet(tmp, index=False)

    counts = np.bincount(labels[labels >= 0].ravel(), minlength=spec.n_classes)
    ceiling = float(np.nanmean(consensus_shares(labels, spec.n_classes)))
    n_windows = len(window_index(table["participant"], table["step"], table["label"], params.windows.length).end_step)
    summary = {
        "scenario": sc.name,
        "steps": n_t,
        "participants_kept": [p.participant for p in kept],
        "participants_excluded": excluded,
        "coverage": {p.participant: round(p.coverage, 4) for p in kept},
        "class_edges_deg": spec.edges,
        "class_counts": counts.tolist(),
        "missing_steps": int((labels == MISSING).sum()),
        "windows": n_windows,
        "consensus_ceiling": round(ceiling, 4),
    }
    write_json(output / "summary.json", summary)
    _plot_mean_sd(output / "yaw_mean_sd.png", state, yaw, f"{sc.name}: head yaw of {len(kept)} participants")
    _plot_classes(output / "class_distribution.png", counts, spec, f"{sc.name}: class distribution before augmentation")
    log.info(
        "%s: %d participants kept, %d excluded, %d windows, class counts %s, consensus ceiling %.3f",
        sc.name,
        len(kept),
        len(excluded),
        n_windows,
        counts.tolist(),
        ceiling,
    )
    return summary
