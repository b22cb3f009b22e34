"""`gazemimic replay-video`: the runtime loop's gaze on the scenario, human gaze from frames, GIF + strip."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gazemimic.analysis import replay_video as rv
from gazemimic.analysis.responses import replay_log, robot_records
from gazemimic.cli import main
from gazemimic.config import RuntimeParams
from gazemimic.data.scenario import load_scenario
from gazemimic.errors import GazemimicError

REPO = Path(__file__).resolve().parents[2]
SCENARIO = REPO / "data" / "scenarios" / "scenario2.yaml"
EDGES = [-90.0, -64.0, -38.0, -13.0, 13.0, 38.0, 64.0, 90.0]
CENTRES = [(a + b) / 2 for a, b in zip(EDGES, EDGES[1:])]

# the exporters warn about themselves; the checks below are the real ones
pytestmark = pytest.mark.filterwarnings("ignore")


def make_model(folder: Path, scenario: Path = SCENARIO, seed: int = 0) -> Path:
    """A tiny softmax classifier (a Linear on the window's last step) exported with its card."""
    torch = pytest.importorskip("torch")
    from torch import nn

    from gazemimic.models.onnx_export import export_onnx
    from gazemimic.runtime.card import ModelCard, seal

    class Tiny(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.lin = nn.Linear(24, len(CENTRES))

        def forward(self, x):
            return torch.softmax(self.lin(x[:, -1, :]) * 4.0, dim=-1)

    torch.manual_seed(seed)
    path = export_onnx(Tiny().eval(), folder / "model.onnx", exporter="legacy")
    sc = load_scenario(scenario)
    card = ModelCard(
        scenario=sc.name,
        model="lstm",
        feature_names=sc.feature_names,
        window=30,
        step_s=0.1,
        class_edges_deg=EDGES,
        class_centres_deg=CENTRES,
        scenario_spec=sc.model_dump(mode="json", by_alias=True),
    )
    seal(path, card)
    return path


def make_frames(path: Path, n_steps: int = 1200, participants: int = 4, seed: int = 0) -> Path:
    import pandas as pd

    rng = np.random.default_rng(seed)
    t = np.arange(n_steps) * 0.1
    rows = []
    for p in range(participants):
        yaw = 40 * np.sin(t / 6 + p * 0.3) + rng.normal(0, 8, n_steps)
        yaw[rng.random(n_steps) < 0.05] = np.nan
        label = np.where(np.isnan(yaw), -1, np.searchsorted(EDGES[1:-1], np.nan_to_num(yaw)))
        rows.append(
            pd.DataFrame(
                {
                    "participant": f"P{p + 1:02d}",
                    "step": np.arange(n_steps, dtype=np.int32),
                    "time_s": t,
                    "yaw_deg": yaw,
                    "label": label.astype(np.int8),
                }
            )
        )
    pd.concat(rows).to_parquet(path)
    return path


@pytest.fixture(scope="module")
def model(tmp_path_factory) -> Path:
    return make_model(tmp_path_factory.mktemp("model"))


@pytest.fixture(scope="module")
def frames(tmp_path_factory) -> Path:
    return make_frames(tmp_path_factory.mktemp("frames") / "frames.parquet")


def test_the_robot_rests_ahead_then_follows_class_centres_at_its_speed_limit(model):
    track = rv.robot_track(model, RuntimeParams())
    n = load_scenario(SCENARIO).n_steps
    assert len(track.target_deg) == len(track.head_deg) == n and track.attended is None
    assert np.all(track.target_deg[:29] == 0.0) and np.all(track.head_deg[:29] == 0.0)
    assert set(np.unique(track.target_deg[29:])) <= set(CENTRES)
    assert len(np.unique(track.target_deg[29:])) > 1  # the scene changes, and so does the class
    assert np.max(np.abs(np.diff(track.head_deg))) <= 12.0 + 1e-3  # 120 deg/s at 0.1 s steps (4-decimal log)
    slow = rv.robot_track(model, RuntimeParams(max_speed_deg_s=40.0))
    assert np.max(np.abs(np.diff(slow.head_deg))) <= 4.0 + 1e-3
    np.testing.assert_array_equal(slow.target_deg[:29], 0.0)


def test_the_video_draws_what_the_responses_stage_scores(model, frames):
    """One offline driver of the runtime loop: the video's head track is the responses stage's."""
    rp, card = rv.replay_of(SCENARIO, model, frames, RuntimeParams())
    scored = robot_records(model, SCENARIO)
    assert [r["step"] for r in scored] == list(range(len(rp.robot_deg))) and len(scored) == rp.state.n_steps
    np.testing.assert_array_equal(rp.robot_deg, [r["yaw_deg"] for r in scored])
    assert card.window == 30


def test_human_gaze_is_the_circular_mean_ignoring_nan(tmp_path):
    import pandas as pd

    path = tmp_path / "frames.parquet"
    pd.DataFrame(
        {
            "participant": ["A", "B", "C", "A", "B"],
            "step": [0, 0, 0, 1, 1],
            "time_s": [0.0, 0.0, 0.0, 0.1, 0.1],
            "yaw_deg": [170.0, -170.0, np.nan, np.nan, np.nan],
            "label": [0, 0, -1, -1, -1],
        }
    ).to_parquet(path)
    mean, sd, n = rv.human_gaze(path, 3)
    assert abs(abs(mean[0]) - 180.0) < 1e-6  # 170 and -170 meet at 180, not at 0
    assert n.tolist() == [2, 0, 0]
    assert np.isnan(mean[1]) and np.isnan(sd[2])
    with pytest.raises(GazemimicError, match="another scenario"):
        rv.human_gaze(path, 0)


def test_moments_are_six_onsets_plus_one_second_spread_over_the_scenario():
    sc = load_scenario(SCENARIO)
    moments = rv.choose_moments(sc, first_step=29)
    steps = [s for s, _ in moments]
    assert len(steps) == 6 == len(set(steps)) and steps == sorted(steps)
    onsets = {int(round((ev.t + 1.0) / sc.step_s)) for ev in sc.events}
    assert set(steps) <= onsets and min(steps) >= 29
    assert steps[0] < sc.n_steps / 4 and steps[-1] > 3 * sc.n_steps / 4
    assert all(caption for _, caption in moments)


def test_gif_and_strip(tmp_path, model, frames):
    from PIL import Image

    out = tmp_path / "reports" / "replay.gif"
    assert rv.run_replay_video(SCENARIO, model, frames, out, every=250) == out
    with Image.open(out) as im:
        assert im.format == "GIF"
        assert im.n_frames == len(range(0, 1200, 250))
        assert im.size == (512, 384)
    strip = tmp_path / "reports" / "replay_strip.png"
    with Image.open(strip) as im:
        assert im.format == "PNG"
        steps = im.text["gazemimic_steps"].split(",")
    assert len(steps) == 6


def test_cli_gif(tmp_path, model, frames):
    out = tmp_path / "r.gif"
    rc = main(
        [
            "replay-video",
            "--scenario",
            str(SCENARIO),
            "--model",
            str(model),
            "--frames",
            str(frames),
            "--out",
            str(out),
            "--every",
            "600",
        ]
    )
    assert rc == 0 and out.exists() and (tmp_path / "r_strip.png").exists()


def _one_line_error(capsys, argv) -> str:
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


def test_mp4_without_ffmpeg_is_one_line(tmp_path, model, frames, capsys, monkeypatch):
    monkeypatch.setattr(rv, "_ffmpeg_path", lambda: None)
    err = _one_line_error(
        capsys,
        [
            "replay-video",
            "--scenario",
            str(SCENARIO),
            "--model",
            str(model),
            "--frames",
            str(frames),
            "--out",
            str(tmp_path / "r.mp4"),
        ],
    )
    assert "ffmpeg" in err and ".gif" in err
    assert not (tmp_path / "r.mp4").exists()


def test_bad_inputs_are_one_line(tmp_path, model, frames, capsys):
    base = ["replay-video", "--scenario", str(SCENARIO), "--model", str(model), "--frames", str(frames)]
    assert ".gif or .mp4" in _one_line_error(capsys, [*base, "--out", str(tmp_path / "r.avi")])
    assert "nope.parquet" in _one_line_error(
        capsys,
        [
            "replay-video",
            "--scenario",
            str(SCENARIO),
            "--model",
            str(model),
            "--frames",
            str(tmp_path / "nope.parquet"),
            "--out",
            str(tmp_path / "r.gif"),
        ],
    )
    other = load_scenario(REPO / "data" / "scenarios" / "scenario1.yaml")
    assert (
        "scenario2"
        in _one_line_error(
            capsys,
            [
                "replay-video",
                "--scenario",
                str(REPO / "data" / "scenarios" / "scenario1.yaml"),
                "--model",
                str(model),
                "--frames",
                str(frames),
                "--out",
                str(tmp_path / "r.gif"),
            ],
        )
        and other.name == "scenario1"
    )
    tampered = tmp_path / "tampered"
    tampered.mkdir()
    (tampered / "model.onnx").write_bytes(model.read_bytes() + b"\0")
    (tampered / "model.json").write_text((model.parent / "model.json").read_text())
    assert "sha256" in _one_line_error(
        capsys, [*base[:3], "--model", str(tampered / "model.onnx"), *base[5:], "--out", str(tmp_path / "r.gif")]
    )


def test_mp4_pipes_raw_frames_into_ffmpeg(tmp_path, model, frames, monkeypatch):
    """No ffmpeg here: a stand-in records its arguments and the bytes it was fed."""
    import json
    import stat
    import sys

    fake = tmp_path / "ffmpeg"
    fake.write_text(
        f"#!{sys.executable}\n"
        "import json, sys\n"
        "data = sys.stdin.buffer.read()\n"
        "open(sys.argv[-1], 'w').write(json.dumps({'args': sys.argv[1:], 'bytes': len(data)}))\n"
    )
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setattr(rv, "_ffmpeg_path", lambda: str(fake))
    out = tmp_path / "replay.mp4"
    rv.run_replay_video(SCENARIO, model, frames, out, every=400)
    record = json.loads(out.read_text())
    n_frames = len(range(0, 1200, 400))
    assert record["bytes"] == n_frames * 512 * 384 * 3
    args = record["args"]
    assert args[args.index("-s") + 1] == "512x384" and args[args.index("-pix_fmt") + 1] == "rgb24"
    assert args[args.index("-r") + 1] == "0.025"  # real time: one frame per 400 steps of 0.1 s
    assert (tmp_path / "replay_strip.png").exists()


# --- a model with attention (the pointer) ---------------------------------------------------------------------


def _texts(artists) -> list[str]:
    return [a.get_text() for a in artists if hasattr(a, "get_text")]


def _replay(model_path: Path, frames: Path) -> rv.Replay:
    """The Replay run_replay_video draws (for looking at single steps)."""
    return rv.replay_of(SCENARIO, model_path, frames, RuntimeParams())[0]


def test_the_robot_track_of_a_pointer_carries_what_the_loop_says_it_attends_to(pointer_model, model):
    from gazemimic.runtime.card import verified_card

    card = verified_card(pointer_model)
    track = rv.robot_track(pointer_model, RuntimeParams())
    logged = replay_log(pointer_model, None, RuntimeParams())
    assert track.attended == [r["attended"] for r in logged]  # all finite here: no "unknown" to rename
    assert track.attended[:29] == [None] * 29 and set(track.attended[29:]) <= set(card.attention_names)
    assert np.isnan(track.attended_p[:29]).all() and ((track.attended_p[29:] > 0) & (track.attended_p[29:] <= 1)).all()
    np.testing.assert_array_equal(track.head_deg, [r["yaw_deg"] for r in logged])
    plain = rv.robot_track(model, RuntimeParams())  # the lstm-like model: no attention
    assert plain.attended is None and plain.attended_p is None


def test_a_non_finite_attention_is_drawn_as_a_question_mark(monkeypatch):
    records = [
        {"step": 0, "target_deg": 0.0, "yaw_deg": 0.0, "attended": None, "attention_p": None},
        {"step": 1, "target_deg": 51.0, "yaw_deg": 12.0, "attended": "door", "attention_p": 0.7},
        {"step": 2, "target_deg": 51.0, "yaw_deg": 24.0, "attended": "unknown", "attention_p": None},
    ]
    monkeypatch.setattr("gazemimic.analysis.responses.replay_log", lambda model, scenario, params: records)
    track = rv.robot_track(Path("m.onnx"), RuntimeParams())
    assert track.attended == [None, "door", "?"]
    assert np.isnan(track.attended_p[[0, 2]]).all() and track.attended_p[1] == pytest.approx(0.7)
    assert track.head_deg.tolist() == [0.0, 12.0, 24.0] and track.target_deg.tolist() == [0.0, 51.0, 51.0]


def test_a_pointer_frame_labels_what_the_robot_attends_to(pointer_model, model, frames):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    rp = _replay(pointer_model, frames)
    fig, ax = plt.subplots()
    try:
        rv.setup_axes(ax, rp)
        assert "robot's model attends to" in [t.get_text() for t in ax.get_legend().get_texts()]
        step = 400
        who = rp.attended[step]
        artists = rv.draw_step(ax, rp, step)
        st = rp.state
        name = "ahead" if who == "ahead" else rv._short_label(st.scenario.entity(who))
        label = f"{name} {rp.attended_p[step]:.0%}"
        assert label in _texts(artists)  # beside the robot's gaze ray
        assert any(f"attends: {label}" in t for t in _texts(artists))  # in the corner text
        rings = [a for a in artists if isinstance(a, Circle) and not a.get_fill() and a.get_linestyle() == "--"]
        assert len(rings) == (0 if who == "ahead" else 1)  # the dashed ring on the attended entity
        if who != "ahead":
            i = st.index(who)
            assert rings[0].center == pytest.approx(rv._xy(st.distance_m[i, step], st.azimuth_deg[i, step]))
        for artist in artists:
            artist.remove()
        assert not any("attends" in t for t in _texts(rv.draw_step(ax, rp, 10)))  # before the first window
        plain = _replay(model, frames)  # a model without attention: nothing of the sort
        rv.setup_axes(ax, plain)
        assert "robot's model attends to" not in [t.get_text() for t in ax.get_legend().get_texts()]
        artists = rv.draw_step(ax, plain, step)
        assert not any("attends" in t for t in _texts(artists))
        assert not [a for a in artists if isinstance(a, Circle) and not a.get_fill()]
    finally:
        plt.close(fig)


def test_pointer_gif_and_strip(tmp_path, pointer_model, frames):
    from PIL import Image

    out = tmp_path / "replay.gif"
    assert rv.run_replay_video(SCENARIO, pointer_model, frames, out, every=300) == out
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames == len(range(0, 1200, 300)) and im.size == (512, 384)
    with Image.open(tmp_path / "replay_strip.png") as im:
        assert im.format == "PNG" and len(im.text["gazemimic_steps"].split(",")) == 6
