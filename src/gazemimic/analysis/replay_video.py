"""`gazemimic replay-video`: a top-down replay of a scenario with the human and the robot gaze (Figs. 10/13).

Per rendered step: the entities at their azimuths and distances (persons while present, objects
always, each labelled), active stimuli highlighted (an object's stimulus in orange, a person's action
and speech under its name, pointing as an arrow), the human participants' circular mean gaze with a
±1 SD wedge (from frames.parquet, NaN ignored), and the robot's commanded gaze.

The robot's gaze is what the robot would do: the runtime loop itself (its `Decider` and `HeadSmoother`,
with the `runtime:` section of params.yaml) replays the card's own scenario on the sim robot, offline,
by the same driver the responses stage scores (`responses.replay_log`), and the video draws each step's
commanded yaw. Before the first full window (step window-1) the robot looks ahead (0 deg).

A model that also says what it attends to (the pointer: its card names an `attention_output`) gets
its attended entity marked, as the loop logs it: a dashed red ring around that entity (the "ahead" mark
boxed in red when it attends to nothing in particular), and its name and probability beside the robot's
gaze ray ("?" when the attention is not finite). Models without attention are drawn as before.

Also writes `<out stem>_strip.png` beside the video: 6 panels at stimulus onsets + 1 s spread over the
scenario, for the README. The strip's PNG text chunk `gazemimic_steps` lists the panels' steps.

Writing: frames are rendered by blitting (the static background once, the moving artists per frame).
.gif with Pillow (frames are palette-quantised as they are rendered, so a 2-minute replay stays small
in memory); .mp4 by piping raw frames into an ffmpeg executable (on PATH, or imageio-ffmpeg's when that
package happens to be installed; it is not a dependency).
"""

from __future__ import annotations

import importlib.util
import logging
import shutil
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gazemimic.artifacts import atomic_path
from gazemimic.config import RuntimeParams
from gazemimic.data.frames import circular_mean_sd, participant_yaw
from gazemimic.errors import GazemimicError

if TYPE_CHECKING:
    from gazemimic.data.scene import SceneState

log = logging.getLogger("gazemimic.replay_video")

N_MOMENTS = 6
MOMENT_DELAY_S = 1.0
OBJECT_SIZE, OBJECT_ACTIVE_SIZE = 0.2, 0.3  # m, half-diagonal of an object's square (a stimulus of it on: larger)
MAX_WEDGE_HALF_DEG = 90.0  # a ±1 SD wedge wider than this says "no consensus" as well as a half-plane does

HUMAN_COLOUR = "#2ca02c"
ROBOT_COLOUR = "#d62728"
OBJECT_COLOUR = "#9a9a9a"
ACTIVE_COLOUR = "#ff7f0e"
PERSON_COLOURS = ("#9467bd", "#1f77b4", "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#7f7f7f")

VIDEO_SIZE_IN, VIDEO_DPI = (6.4, 4.8), 80  # 512 x 384 px (even, as yuv420p needs)


# --- the robot and the humans ---------------------------------------------------------------------------------


@dataclass
class RobotTrack:
    target_deg: np.ndarray  # per step: the loop's target (a class centre; ahead before the first window)
    head_deg: np.ndarray  # per step: the yaw the loop commanded (smoothed and speed-limited)
    # a model with attention: per step the attended entity id ("ahead", "?" where the attention was not
    # finite, None before the first window) and its probability (NaN where none); None without attention
    attended: list[str | None] | None = None
    attended_p: np.ndarray | None = None


def robot_track(model: Path, params: RuntimeParams) -> RobotTrack:
    """The runtime loop's run over the scenario `model`'s card carries (`responses.replay_log`), per step."""
    from gazemimic.analysis.responses import replay_log
    from gazemimic.runtime.loop import UNKNOWN

    records = replay_log(model, None, params)
    target = np.array([r["target_deg"] for r in records], dtype=np.float64)
    head = np.array([r["yaw_deg"] for r in records], dtype=np.float64)
    if not any("attended" in r for r in records):
        return RobotTrack(target, head)
    attended = ["?" if r["attended"] == UNKNOWN else r["attended"] for r in records]
    p = np.array([np.nan if r["attention_p"] is None else r["attention_p"] for r in records], dtype=np.float64)
    return RobotTrack(target, head, attended, p)


def human_gaze(frames_path: Path, n_steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per step: circular mean and SD of the participants' yaw (deg, NaN ignored) and how many are valid."""
    yaw = participant_yaw(frames_path, n_steps)
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN steps: mean of empty slice
        mean, sd = circular_mean_sd(yaw)
    n = (~np.isnan(yaw)).sum(axis=0)
    mean[n == 0] = np.nan
    sd[n == 0] = np.nan
    return mean, sd, n


def choose_moments(
    sc, n: int = N_MOMENTS, delay_s: float = MOMENT_DELAY_S, first_step: int = 0
) -> list[tuple[int, str]]:
    """`n` (step, caption) moments spread over the scenario, each at a stimulus onset + `delay_s`.

    Candidates are the distinct onsets of stimuli lasting longer than `delay_s` (all onsets if there are
    none) whose moment lies inside the scenario at or after `first_step`;
    for each of n evenly spaced target times the nearest unused candidate is taken (evenly spaced
    times fill in when there are too few onsets). Returned in time order.
    """
    labels = {e.id: (e.label or e.id) for e in sc.entities}
    events = sorted(sc.events, key=lambda e: e.t)
    # prefer stimuli still on at the moment (a 1 s knock is over 1 s after its onset)
    lasting = [ev for ev in events if ev.duration_s > delay_s + 1e-9] or events
    candidates: dict[int, str] = {}
    for ev in lasting:
        step = int(round((ev.t + delay_s) / sc.step_s))
        if first_step <= step < sc.n_steps and step not in candidates:
            candidates[step] = f"{labels.get(ev.entity, ev.entity)} {ev.stimulus} at {ev.t:g} s"
    steps = np.array(sorted(candidates), dtype=np.int64)
    chosen: list[tuple[int, str]] = []
    used: set[int] = set()
    for i in range(n):
        target = int(round((i + 0.5) * sc.n_steps / n))
        free = [s for s in steps if s not in used]
        if free:
            best = int(min(free, key=lambda s: (abs(s - target), s)))
            used.add(best)
            chosen.append((best, candidates[best]))
        else:
            chosen.append((min(max(target, first_step), sc.n_steps - 1), ""))
    return sorted(chosen)


# --- drawing --------------------------------------------------------------------------------------------------


@dataclass
class Replay:
    state: SceneState  # of the scenario file (what is drawn)
    target_deg: np.ndarray
    robot_deg: np.ndarray
    human_mean: np.ndarray
    human_sd: np.ndarray
    human_n: np.ndarray
    class_edges_deg: list[float]
    radius_m: float
    action_names: dict[int, str]
    # a model with attention: per step the attended entity id ("ahead", "?", None before the first
    # window) and its probability; None for a model without attention
    attended: list[str | None] | None = None
    attended_p: np.ndarray | None = None


def _xy(distance_m: float, azimuth_deg: float) -> tuple[float, float]:
    a = np.deg2rad(azimuth_deg)
    return float(distance_m * np.sin(a)), float(distance_m * np.cos(a))


def _short_label(ent) -> str:
    return ent.label if ent.label and len(ent.label) <= 18 else ent.id


def _mpl_angle(azimuth_deg: float) -> float:
    """Azimuth (0 ahead = +y, + = right) -> matplotlib angle (0 = +x, counter-clockwise)."""
    return 90.0 - azimuth_deg


def setup_axes(ax, rp: Replay, *, legend: bool = True) -> None:
    """The static part of a panel: limits, distance rings, class edges, the robot, the legend."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Patch

    r = rp.radius_m
    ax.cla()
    ax.set_xlim(-r, r)
    ax.set_ylim(-0.42 * r, r * 1.04)
    ax.set_aspect("equal")
    ax.set_autoscale_on(False)
    ax.axis("off")
    for ring in np.arange(1.0, r, 1.0):
        ax.add_artist(Circle((0, 0), ring, fill=False, color="#e4e4e4", linewidth=0.6, zorder=0))
    for edge in rp.class_edges_deg:
        ex, ey = _xy(r * 0.97, edge)
        ax.add_artist(Line2D([0, ex], [0, ey], color="#d8d8d8", linewidth=0.6, linestyle=(0, (3, 3)), zorder=0))
    ax.text(0, r * 1.0, "ahead", ha="center", va="bottom", fontsize=6, color="#999999")
    ax.add_artist(Circle((0, 0), 0.22, facecolor="#333333", edgecolor="white", zorder=7))
    ax.text(0, -0.3, "NAO", ha="center", va="top", fontsize=6.5, zorder=7)
    st = rp.state
    for i, ent_id in enumerate(st.entity_ids):  # objects do not move: their labels are background
        if not st.is_person[i]:
            ent = st.scenario.entity(ent_id)
            label = _short_label(ent)
            x, y = _xy(st.distance_m[i, 0], st.azimuth_deg[i, 0])
            ax.text(
                x,
                y + OBJECT_ACTIVE_SIZE * 0.75 + 0.04,
                label,
                ha="center",
                va="bottom",
                fontsize=6,
                color="#666666",
                fontstyle="italic",
                zorder=5,
            )
    if legend:
        handles = [
            Patch(color=HUMAN_COLOUR, alpha=0.35, label="humans: mean ± 1 SD"),
            Line2D([], [], color=ROBOT_COLOUR, linewidth=2.4, label="robot (commanded)"),
            Patch(color=ACTIVE_COLOUR, label="active stimulus"),
        ]
        if rp.attended is not None:
            handles.append(
                Line2D(
                    [],
                    [],
                    linestyle="none",
                    marker="o",
                    markersize=8,
                    markerfacecolor="none",
                    markeredgecolor=ROBOT_COLOUR,
                    markeredgewidth=1.2,
                    label="robot's model attends to",
                )
            )
        ax.legend(handles=handles, loc="lower left", fontsize=6, frameon=False, borderaxespad=0.1)


def draw_step(ax, rp: Replay, step: int, *, caption: str = "") -> list:
    """Draw one step's dynamic artists on an axes prepared by `setup_axes`; return them (to remove later)."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, FancyArrowPatch, RegularPolygon, Wedge

    st = rp.state
    sc = st.scenario
    r = rp.radius_m
    artists: list = []

    def add(artist):
        ax.add_artist(artist)
        artists.append(artist)
        return artist

    def text(*args, **kw):
        artists.append(ax.text(*args, **kw))

    # human gaze: circular mean with a ±1 SD wedge
    mean, sd, n = rp.human_mean[step], rp.human_sd[step], int(rp.human_n[step])
    if not np.isnan(mean):
        half = float(np.clip(sd, 1.0, MAX_WEDGE_HALF_DEG))
        add(
            Wedge(
                (0, 0),
                r * 0.92,
                _mpl_angle(mean + half),
                _mpl_angle(mean - half),
                color=HUMAN_COLOUR,
                alpha=0.18,
                linewidth=0,
                zorder=1,
            )
        )
        hx, hy = _xy(r * 0.92, mean)
        add(Line2D([0, hx], [0, hy], color=HUMAN_COLOUR, linewidth=1.6, zorder=2))

    # entities
    time_s = st.time_s[step]
    pointing = [ev for ev in sc.events if ev.stimulus == "point" and ev.t - 1e-9 <= time_s < ev.end - 1e-9]
    person_colour: dict[str, str] = {}
    for i, ent_id in enumerate(st.entity_ids):
        ent = sc.entity(ent_id)
        x, y = _xy(st.distance_m[i, step], st.azimuth_deg[i, step])
        if st.is_person[i]:
            colour = PERSON_COLOURS[len(person_colour) % len(PERSON_COLOURS)]
            person_colour[ent_id] = colour
            if not st.present[i, step]:
                continue
            talking = bool(st.talking[i, step])
            add(
                Circle(
                    (x, y),
                    0.2,
                    facecolor=colour,
                    edgecolor="black" if talking else "white",
                    linewidth=2.0 if talking else 0.8,
                    zorder=4,
                )
            )
            notes = [rp.action_names.get(int(st.action[i, step]), "")] + (["talking"] if talking else [])
            note = ", ".join(s for s in notes if s and s != "idle")
            text(x, y - 0.3, ent.label or ent_id, ha="center", va="top", fontsize=6.5, zorder=5)
            if note:
                text(
                    x,
                    y - 0.58,
                    note,
                    ha="center",
                    va="top",
                    fontsize=6,
                    color=ACTIVE_COLOUR,
                    fontweight="bold",
                    zorder=5,
                )
        else:
            active = [stim for (eid, stim), mask in st.stimuli.items() if eid == ent_id and mask[step]]
            size = OBJECT_ACTIVE_SIZE if active else OBJECT_SIZE
            add(
                RegularPolygon(
                    (x, y),
                    4,
                    radius=size,
                    orientation=np.pi / 4,
                    facecolor=ACTIVE_COLOUR if active else OBJECT_COLOUR,
                    edgecolor="black" if active else "none",
                    linewidth=0.8,
                    zorder=3,
                )
            )
            if active:
                text(
                    x,
                    y - size - 0.05,
                    ", ".join(active),
                    ha="center",
                    va="top",
                    fontsize=6.5,
                    color=ACTIVE_COLOUR,
                    fontweight="bold",
                    zorder=5,
                )
    for ev in pointing:
        assert ev.target is not None  # a point event has one (checked when the scenario is loaded)
        i, j = st.index(ev.entity), st.index(ev.target)
        if not st.present[i, step]:
            continue
        p0 = _xy(st.distance_m[i, step], st.azimuth_deg[i, step])
        p1 = _xy(st.distance_m[j, step], st.azimuth_deg[j, step])
        add(
            FancyArrowPatch(
                p0,
                p1,
                arrowstyle="-|>",
                mutation_scale=8,
                linestyle="--",
                linewidth=0.9,
                color=person_colour.get(ev.entity, "black"),
                shrinkA=6,
                shrinkB=8,
                zorder=3,
            )
        )

    # the robot's commanded gaze
    rx, ry = _xy(r * 0.8, rp.robot_deg[step])
    add(
        FancyArrowPatch(
            (0, 0), (rx, ry), arrowstyle="-|>", mutation_scale=14, linewidth=2.4, color=ROBOT_COLOUR, zorder=6
        )
    )
    attends = ""
    if rp.attended is not None and rp.attended[step] is not None:
        attends = _draw_attention(ax, rp, step, add, text)
    head = f"t = {time_s:.1f} s  ({caption})" if caption else f"{sc.name}   t = {time_s:5.1f} s"
    text(0.5, 1.0, head, transform=ax.transAxes, ha="center", va="bottom", fontsize=8 if caption else 9)
    text(
        1.0,
        0.0,
        f"humans n={n}: {'–' if np.isnan(mean) else f'{mean:+.0f}° ± {min(sd, 180):.0f}°'}\n"
        f"robot: {rp.robot_deg[step]:+.0f}°{attends}",
        transform=ax.transAxes,
        ha="right",
        va="bottom",
        fontsize=6,
        color="#444444",
    )
    return artists


def _draw_attention(ax, rp: Replay, step: int, add, text) -> str:
    """The attended entity of `step`: a dashed ring around it (when it is drawn and present; "ahead" is
    boxed instead), its name and probability beside the robot's gaze ray; returns the corner text's
    addition."""
    from matplotlib.patches import Circle

    st = rp.state
    r = rp.radius_m
    assert rp.attended is not None  # the caller draws attention only for a model with it
    who, p = rp.attended[step], float(rp.attended_p[step]) if rp.attended_p is not None else float("nan")
    share = "" if np.isnan(p) else f" {p:.0%}"
    if who == "?":
        name = "?"
    elif who == "ahead":
        name = "ahead"  # the "ahead" mark at the top, boxed in red (a ring there would leave the axes)
        text(
            0,
            r * 1.0,
            "ahead",
            ha="center",
            va="bottom",
            fontsize=6,
            color=ROBOT_COLOUR,
            fontweight="bold",
            zorder=8,
            bbox={"boxstyle": "round,pad=0.2", "facecolor": "white", "edgecolor": ROBOT_COLOUR, "linestyle": "--"},
        )
    elif who in st.entity_ids:
        i = st.index(who)
        name = _short_label(st.scenario.entity(who))
        if st.present[i, step]:
            x, y = _xy(st.distance_m[i, step], st.azimuth_deg[i, step])
            size = 0.38 if st.is_person[i] else OBJECT_ACTIVE_SIZE + 0.12
            add(Circle((x, y), size, fill=False, edgecolor=ROBOT_COLOUR, linewidth=1.3, linestyle="--", zorder=6))
    else:  # an entity of the model's scenario the drawn scenario file lacks
        name = str(who)
    # the label rides along the ray, beside it on the outer side (clear of the entities at its tip)
    yaw = float(rp.robot_deg[step])
    a = np.deg2rad(yaw)
    side = 1.0 if yaw >= 0 else -1.0
    bx, by = _xy(r * 0.55, yaw)
    tx, ty = bx + side * 0.16 * np.cos(a), by - side * 0.16 * np.sin(a)
    text(
        tx,
        ty,
        f"{name}{share}",
        ha="left" if side > 0 else "right",
        va="top" if abs(yaw) > 20 else "center",
        fontsize=6.5,
        color=ROBOT_COLOUR,
        fontweight="bold",
        zorder=8,
        bbox={"boxstyle": "round,pad=0.15", "facecolor": "white", "edgecolor": "none", "alpha": 0.75},
    )
    return f"\nattends: {name}{share}"


def render_frames(fig, ax, rp: Replay, steps: list[int]):
    """Yield each step's frame as an (H, W, 3) uint8 array: the static background is rendered once and
    restored per frame (blitting), so only the moving artists are drawn."""
    setup_axes(ax, rp)
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)
    for step in steps:
        fig.canvas.restore_region(background)
        artists = draw_step(ax, rp, step)
        for artist in sorted(artists, key=lambda a: a.get_zorder()):
            ax.draw_artist(artist)
        yield np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        for artist in artists:
            artist.remove()


# --- writing --------------------------------------------------------------------------------------------------


def _ffmpeg_path() -> str | None:
    found = shutil.which("ffmpeg")
    if found:
        return found
    if importlib.util.find_spec("imageio_ffmpeg") is not None:  # not a dependency; used when present
        import imageio_ffmpeg

        return imageio_ffmpeg.get_ffmpeg_exe()
    return None


def _check_output(out: Path) -> str | None:
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise GazemimicError(f"{out}: the replay is written as .gif or .mp4, not '{out.suffix or '(no suffix)'}'")
    if suffix == ".mp4":
        ffmpeg = _ffmpeg_path()
        if ffmpeg is None:
            raise GazemimicError(
                f"{out}: writing .mp4 needs ffmpeg, which is not on PATH: install ffmpeg "
                f"(e.g. apt install ffmpeg) or write a GIF instead (--out {out.with_suffix('.gif')})"
            )
        return ffmpeg
    return None


def _write_gif(frames, out: Path, frame_s: float) -> int:
    from PIL import Image

    images = [
        Image.fromarray(rgb).quantize(colors=96, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
        for rgb in frames
    ]
    images[0].save(
        out,
        save_all=True,
        append_images=images[1:],
        duration=max(20, int(round(frame_s * 1000))),
        loop=0,
        optimize=False,
    )
    return len(images)


def _write_mp4(frames, out: Path, frame_s: float, ffmpeg: str, size: tuple[int, int]) -> int:
    """Pipe raw RGB frames into ffmpeg (H.264, yuv420p: plays in browsers and on GitHub)."""
    import subprocess

    width, height = size
    cmd = [
        ffmpeg,
        "-y",
        "-loglevel",
        "error",
        "-f",
        "rawvideo",
        "-pix_fmt",
        "rgb24",
        "-s",
        f"{width}x{height}",
        "-r",
        f"{1.0 / frame_s:g}",
        "-i",
        "-",
        "-an",
        "-c:v",
        "libx264",
        "-pix_fmt",
        "yuv420p",
        str(out),
    ]
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdin is not None and proc.stderr is not None  # both PIPE
    count = 0
    try:
        for rgb in frames:
            proc.stdin.write(rgb.tobytes())
            count += 1
        proc.stdin.close()
    except BrokenPipeError:
        pass
    err = proc.stderr.read().decode(errors="replace").strip()
    if proc.wait() != 0:
        raise GazemimicError(
            f"{out}: ffmpeg ({ffmpeg}) failed: {err.splitlines()[-1] if err else f'exit {proc.returncode}'}"
        )
    return count


def write_strip(rp: Replay, out: Path, moments: list[tuple[int, str]]) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = 3
    rows = int(np.ceil(len(moments) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows))
    axes = np.atleast_1d(axes).ravel()
    for k, (ax, (step, caption)) in enumerate(zip(axes, moments)):
        setup_axes(ax, rp, legend=k == 0)
        draw_step(ax, rp, step, caption=caption or "evenly spaced")
    for ax in axes[len(moments) :]:
        ax.axis("off")
    attends = "; dashed ring and red label: what the robot's model attends to" if rp.attended is not None else ""
    fig.suptitle(
        f"{rp.state.scenario.name}: human gaze (green, mean ± 1 SD) and robot gaze (red), "
        f"{MOMENT_DELAY_S:g} s after stimulus onsets{attends}",
        fontsize=10,
    )
    fig.tight_layout()
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=110, metadata={"gazemimic_steps": ",".join(str(s) for s, _ in moments)})
    plt.close(fig)
    return out


def strip_path_for(out: Path) -> Path:
    return out.with_name(f"{out.stem}_strip.png")


def replay_of(scenario: Path, model: Path, frames: Path, params: RuntimeParams):
    """(the Replay the video and the strip draw, the model's card): `scenario` as drawn, the robot's track
    on the card's scenario (`robot_track`) and the humans' gaze from `frames`."""
    from gazemimic.data.scenario import ACTION_CODES, Scenario, load_scenario
    from gazemimic.data.scene import scene_state
    from gazemimic.runtime.card import verified_card

    sc = load_scenario(scenario)
    card = verified_card(model)
    trained_on = Scenario.model_validate(card.scenario_spec)  # the scenario the model was trained on
    if trained_on.name != sc.name:
        raise GazemimicError(
            f"{model}: the model was trained on scenario '{trained_on.name}', not '{sc.name}' ({scenario})"
        )
    if list(card.feature_names) != trained_on.feature_names:
        raise GazemimicError(f"{model}: its card's feature_names differ from its scenario_spec's features")
    if trained_on != sc:
        log.warning(
            "%s differs from the scenario the model was trained on (its card): the robot gaze follows the "
            "card's scenario, the drawing follows %s",
            scenario,
            scenario,
        )

    state = scene_state(sc)
    mean, sd, count = human_gaze(frames, state.n_steps)  # before the replay: a bad frames file fails fast
    robot = robot_track(model, params)
    n = min(state.n_steps, len(robot.head_deg))
    radius = max(3.0, float(np.max(state.distance_m[state.present])) * 1.12 if state.present.any() else 3.0)
    attended = None if robot.attended is None else robot.attended[:n]
    attended_p = None if robot.attended_p is None else robot.attended_p[:n]
    rp = Replay(
        state,
        robot.target_deg[:n],
        robot.head_deg[:n],
        mean,
        sd,
        count,
        list(card.class_edges_deg),
        radius,
        {code: name.replace("_", " ") for name, code in ACTION_CODES.items()},
        attended,
        attended_p,
    )
    return rp, card


def run_replay_video(
    scenario: Path,
    model: Path,
    frames: Path,
    out: Path,
    every: int = 2,
    max_speed_deg_s: float | None = None,
    params_path: Path | None = None,
) -> Path:
    """Render the replay to `out` (.gif or .mp4) and the 6-moment strip beside it; return `out`.

    The robot runs with the `runtime:` section of `params_path` (its defaults without one), its head speed
    limit `max_speed_deg_s` where given."""
    from gazemimic.runtime.app import load_runtime_params

    scenario, model, frames, out = Path(scenario), Path(model), Path(frames), Path(out)
    if every < 1:
        raise GazemimicError(f"--every must be a whole number of steps >= 1, got {every}")
    if max_speed_deg_s is not None and max_speed_deg_s <= 0:
        raise GazemimicError(f"--max-speed must be > 0 deg/s, got {max_speed_deg_s:g}")
    ffmpeg = _check_output(out)
    params = load_runtime_params(params_path)
    if max_speed_deg_s is not None:
        params = params.model_copy(update={"max_speed_deg_s": float(max_speed_deg_s)})
    rp, card = replay_of(scenario, model, frames, params)
    sc = rp.state.scenario
    n = len(rp.robot_deg)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.parent.mkdir(parents=True, exist_ok=True)
    steps = list(range(0, n, every))
    frame_s = every * sc.step_s
    fig, ax = plt.subplots(figsize=VIDEO_SIZE_IN, dpi=VIDEO_DPI)
    fig.subplots_adjust(left=0.01, right=0.99, bottom=0.01, top=0.94)
    try:
        frames_iter = render_frames(fig, ax, rp, steps)
        if ffmpeg is None:
            _write_gif(frames_iter, out, frame_s)
        else:
            width, height = fig.canvas.get_width_height()
            _write_mp4(frames_iter, out, frame_s, ffmpeg, (width, height))
    finally:
        plt.close(fig)
    moments = choose_moments(sc, first_step=card.window - 1)
    strip = write_strip(rp, strip_path_for(out), moments)
    log.info(
        "%s: %d frames (every %d steps, %.1f s each) -> %s; strip of %d moments -> %s",
        sc.name,
        len(steps),
        every,
        frame_s,
        out,
        len(moments),
        strip,
    )
    return out
