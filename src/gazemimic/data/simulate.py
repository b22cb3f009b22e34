"""A simulated Quest 2 study: participants who attend to a scenario's stimuli like people do.

The paper's recordings are private, so this is the embedded default data. Each participant is drawn
from population-level traits and then *behaves*: attention is a stochastic choice among the stimuli
present (salience weighted by personal priorities, onsets beating ongoing stimuli, with hysteresis),
reactions come after a personal latency, head turns follow minimum-jerk profiles that under-shoot the
gaze target (the eyes cover the rest, the paper's missing-pupils problem), and boredom grows over the
session. The recording then looks like a Unity logger on a Quest 2: 72/90/120 Hz with jitter, dropped
frames, sensor noise, a heading offset, euler angles in [0, 360), and a few deterministically damaged
files. Same seed, same bytes, on every CPU: numpy picks its sin/exp/power kernels by CPU (AVX-512,
AVX2, baseline), and they may differ in the last bit, so the study computes its few transcendental
values with `sin` and `exp` of `data/portable.py`, which use only the IEEE 754 operations that every CPU rounds alike.

That choice (`simulate.behaviour: salience`, the default) is one account of human attention: a
softmax over salience re-drawn whenever something changes, with a drawn latency. `behaviour: race`
(`gazemimic.data.race`) replaces only the attention by a leaky competing-accumulator race, in which the
latency emerges from the race; everything from the head onwards is the same code. The robustness
stages (`reports/robustness.md`) train and score the models on both.
"""

from __future__ import annotations

import logging
import zlib
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from gazemimic.artifacts import atomic_path, output_folder, write_bytes, write_json
from gazemimic.data.portable import exp as _exp
from gazemimic.data.portable import sin as _sin
from gazemimic.data.scenario import ACTION_CODES, load_scenario
from gazemimic.data.scene import SceneState, onsets, scene_state
from gazemimic.errors import GazemimicError

log = logging.getLogger("gazemimic.simulate")

REST = -1  # attention index for "resting direction / looking around"

# Log format written by the simulated Unity logger (the default profile in params.yaml reads it).
LOG_COLUMNS = ("time_s", "yaw_deg", "pitch_deg", "roll_deg", "tracked")

DAMAGE_KINDS = ("truncated_last_line", "duplicated_timestamps", "lost_tracking", "missing_yaw_column")

BEHAVIOURS = ("salience", "race")  # simulate.behaviour: how a participant chooses what to look at


@dataclass(frozen=True)
class Traits:
    """One simulated participant. Drawn once; every later choice uses the participant's own RNG."""

    participant: str
    age: int
    sex: str
    refresh_rate_hz: int
    latency_s: float  # stimulus -> head-turn onset
    prefers_people: float  # 0 = objects first, 1 = people first
    temperature: float  # choice noise of the softmax over stimuli
    hysteresis: float  # bonus of the current target
    eye_range_deg: float  # shifts smaller than this are often made with the eyes alone
    eyes_only_p: float
    head_gain: float  # share of a gaze shift the head covers
    rest_deg: float  # idle resting direction
    heading_offset_deg: float  # headset not quite straight on the head / recentring
    boredom: float  # growth of off-target glances and latency over the session


def _scenario_key(name: str) -> int:
    return zlib.crc32(name.encode())


def draw_traits(rng: np.random.Generator, index: int) -> Traits:
    return Traits(
        participant=f"P{index + 1:02d}",
        age=int(rng.integers(19, 24)),
        sex=str(rng.choice(["female", "male"])),
        refresh_rate_hz=int(rng.choice([72, 90, 120], p=[0.8, 0.12, 0.08])),
        latency_s=float(rng.uniform(0.15, 0.5)),
        prefers_people=float(rng.beta(3.0, 3.0)),
        temperature=float(rng.uniform(0.15, 0.28)),
        hysteresis=float(rng.uniform(0.15, 0.45)),
        eye_range_deg=float(rng.uniform(10.0, 18.0)),
        eyes_only_p=float(rng.uniform(0.3, 0.7)),
        head_gain=float(rng.uniform(0.78, 0.95)),
        rest_deg=float(rng.normal(0.0, 6.0)),
        heading_offset_deg=float(rng.normal(0.0, 2.5)),
        boredom=float(rng.uniform(0.0, 1.0)),
    )


# --- salience --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Salience:
    """Participant-independent salience parts, (E, T) each."""

    ongoing: np.ndarray  # how much an entity draws attention while its stimuli last
    onset: np.ndarray  # a decaying boost after something about the entity starts
    is_onset: np.ndarray  # (E, T) bool: something started at this step
    is_person: np.ndarray  # (E,)


def salience(state: SceneState, onset_tau_s: float = 0.7) -> Salience:
    sc = state.scenario
    step = sc.step_s
    act = state.action
    present = state.present
    person = state.is_person[:, None]
    ongoing = np.where(
        person,
        present
        * (
            0.25
            + 1.0 * state.talking
            + 0.8 * (act == ACTION_CODES["waving"])
            + 0.6 * state.moving
            + 0.6 * (act == ACTION_CODES["entering"])
            + 0.3 * (act == ACTION_CODES["pointing"])
            + 0.15 * (act == ACTION_CODES["conversation"])
            + 0.1 * (act == ACTION_CODES["arms_crossed"])
        ),
        0.0,
    )
    ongoing = ongoing + 1.3 * state.pointed_at
    starts = onsets(state)
    for (ent, stim), mask in state.stimuli.items():
        modalities = set(sc.entity(ent).stimuli[stim])
        ongoing[state.index(ent)] += mask * (0.55 + 0.3 * ("sound" in modalities) + 0.3 * ("visual" in modalities))
    # Onset boost: an exponential kernel run forward over each entity's onsets.
    onset = np.zeros_like(ongoing)
    decay = float(_exp(-step / onset_tau_s))  # not np.exp: its last bit depends on the CPU
    acc = np.zeros(len(state.entity_ids))
    for t in range(state.n_steps):
        acc = acc * decay + 1.4 * starts[:, t]
        onset[:, t] = acc
    return Salience(ongoing, onset, starts, state.is_person.copy())


# --- attention ----------------------------------------------------------------------------------------


def attend(state: SceneState, sal: Salience, tr: Traits, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Per step: the attended entity index (REST for none) and the gaze azimuth in degrees."""
    n_t = state.n_steps
    step = state.scenario.step_s
    weights = np.where(sal.is_person, 0.6 + 0.8 * tr.prefers_people, 1.4 - 0.8 * tr.prefers_people)
    rest_utility = 0.25
    target = np.full(n_t, REST, dtype=np.int32)
    gaze = np.full(n_t, tr.rest_deg)
    current = REST
    glance_until = -1
    glance_deg = tr.rest_deg
    for t in range(n_t):
        progress = t / n_t
        lag = int(round(tr.latency_s * (1.0 + 0.4 * tr.boredom * progress) / step))
        seen = max(t - lag, 0)
        if t < glance_until:
            target[t], gaze[t] = REST, glance_deg
            continue
        utility = weights * (sal.ongoing[:, seen] + sal.onset[:, seen]) * state.present[:, seen]
        lost = current != REST and utility[current] < 0.05
        onset_now = bool(sal.is_onset[:, seen].any()) and t >= lag
        # a slow background re-evaluation: people re-decide now and then even when nothing changes
        if current == REST or lost or onset_now or rng.random() < 0.15 * step or t == glance_until:
            if rng.random() < (0.01 + 0.05 * tr.boredom * progress):
                glance_until = t + int(rng.integers(6, 16))
                glance_deg = float(np.clip(rng.normal(tr.rest_deg, 35.0), -85.0, 85.0))
                target[t], gaze[t] = REST, glance_deg
                current = REST
                continue
            scores = np.append(utility, rest_utility)
            if current != REST:
                scores[current] *= 1.0 + tr.hysteresis
            logits = scores / tr.temperature
            p = _exp(logits - logits.max())  # not np.exp: its last bit depends on the CPU
            p[:-1] *= state.present[:, seen]
            choice = int(rng.choice(len(p), p=p / p.sum()))
            current = REST if choice == len(p) - 1 else choice
        target[t] = current
        gaze[t] = tr.rest_deg if current == REST else state.azimuth_deg[current, t]
    return target, gaze


# --- head movement --------------------------------------------------------------------------------------


def _min_jerk(s: np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)  # not s**3: np.power's last bit depends on the CPU


@dataclass(frozen=True)
class HeadPlan:
    """Piecewise minimum-jerk head yaw: movement k goes from `start_deg[k]` to `end_deg[k]`."""

    t0: np.ndarray
    duration: np.ndarray
    start_deg: np.ndarray
    end_deg: np.ndarray

    def yaw_at(self, times: np.ndarray) -> np.ndarray:
        k = np.clip(np.searchsorted(self.t0, times, side="right") - 1, 0, len(self.t0) - 1)
        s = (times - self.t0[k]) / self.duration[k]
        return self.start_deg[k] + (self.end_deg[k] - self.start_deg[k]) * _min_jerk(s)


def plan_head(gaze: np.ndarray, tr: Traits, step_s: float, rng: np.random.Generator) -> HeadPlan:
    """Head movements that follow the gaze: a new turn when the gaze leaves the eyes' comfortable range."""
    t0, dur, start, end = [0.0], [1.0], [tr.rest_deg], [tr.rest_deg]
    goal = tr.rest_deg
    last_gaze = tr.rest_deg
    for t in range(len(gaze)):
        new_target = abs(gaze[t] - last_gaze) > 2.0
        last_gaze = gaze[t]
        shift = gaze[t] - goal
        if abs(shift) < 2.0:
            continue
        if new_target:
            # the eyes alone often reach a near target; decided once per gaze shift
            if abs(shift) < tr.eye_range_deg and (abs(shift) < 5.0 or rng.random() < tr.eyes_only_p):
                continue
        elif abs(shift) < tr.eye_range_deg:
            continue  # a moving target: the head follows only when the eyes run out of range
        when = t * step_s + rng.uniform(0.0, step_s)
        # a new turn starts from wherever the previous one has got to by now
        here = start[-1] + (end[-1] - start[-1]) * float(_min_jerk(np.array((when - t0[-1]) / dur[-1])))
        goal = here + tr.head_gain * (gaze[t] - here)
        amplitude = abs(goal - here)
        t0.append(when)
        dur.append((0.22 + 0.0045 * amplitude) * rng.uniform(0.85, 1.2))
        start.append(here)
        end.append(goal)
    return HeadPlan(np.array(t0), np.array(dur), np.array(start), np.array(end))


def _drift(times: np.ndarray, rng: np.random.Generator, amplitude_deg: float) -> np.ndarray:
    """Slow postural sway: a few random low-frequency sinusoids."""
    out = np.zeros_like(times)
    for _ in range(3):
        f = rng.uniform(0.02, 0.15)
        out += amplitude_deg / 3 * _sin(2 * np.pi * f * times + rng.uniform(0, 2 * np.pi))  # _sin: CPU-independent
    return out


# --- recording ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Recording:
    time_s: np.ndarray  # as the logger wrote it (Unity Time.time)
    yaw: np.ndarray  # Unity euler angles, degrees in [0, 360)
    pitch: np.ndarray
    roll: np.ndarray
    tracked: np.ndarray


def record(plan: HeadPlan, tr: Traits, duration_s: float, rng: np.random.Generator) -> tuple[Recording, np.ndarray]:
    """Sample the head at the headset's rate; returns the recording and the drift function's seed times."""
    period = 1.0 / tr.refresh_rate_hz
    n = int((duration_s + 0.5) / period)
    times = np.arange(n) * period + rng.normal(0.0, 0.0012, n)
    times = np.maximum.accumulate(np.clip(times, 0.0, None))
    keep = rng.random(n) > 0.005  # dropped frames
    keep[0] = True
    times = times[keep]
    drift_seed = rng.integers(0, 2**32)
    yaw = plan.yaw_at(times) + _drift(times, np.random.default_rng(drift_seed), 1.5)
    yaw += tr.heading_offset_deg + rng.normal(0.0, 0.2, len(times))
    pitch = -4.0 + _drift(times, rng, 3.0) + rng.normal(0.0, 0.2, len(times))
    roll = _drift(times, rng, 1.0) + rng.normal(0.0, 0.2, len(times))
    app_clock = rng.uniform(2.0, 20.0)  # Time.time when the scenario started
    rec = Recording(
        time_s=np.round(times + app_clock, 5),
        yaw=np.round(np.mod(yaw, 360.0), 4),
        pitch=np.round(np.mod(pitch, 360.0), 4),
        roll=np.round(np.mod(roll, 360.0), 4),
        tracked=np.ones(len(times), dtype=np.int8),
    )
    return rec, np.array([drift_seed])


def truth_yaw(plan: HeadPlan, step_times: np.ndarray, drift_seed: int) -> np.ndarray:
    """The head yaw at each step before sensor noise and heading offset (what a perfect sensor sees)."""
    yaw = plan.yaw_at(step_times) + _drift(step_times, np.random.default_rng(drift_seed), 1.5)
    return np.round(yaw, 4)  # the logs' resolution (written to truth.parquet; nothing finer is meaningful)


# --- damage and writing ---------------------------------------------------------------------------------


def choose_damage(participants: list[str], seed: int, scenario_key: int) -> dict[str, str]:
    """A deterministic handful of damaged files (one of each kind) when the study is big enough."""
    if len(participants) < 2 * len(DAMAGE_KINDS):
        return {}
    rng = np.random.default_rng([seed, scenario_key, 999])
    picked = rng.choice(len(participants), size=len(DAMAGE_KINDS), replace=False)
    return {participants[int(i)]: kind for i, kind in zip(picked, DAMAGE_KINDS)}


def damage(rec: Recording, kind: str, rng: np.random.Generator) -> Recording:
    n = len(rec.time_s)
    if kind == "duplicated_timestamps":
        # the logger wrote a stalled clock for a block of frames
        start = int(rng.integers(n // 4, n // 2))
        t = rec.time_s.copy()
        t[start : start + 25] = t[start]
        return Recording(t, rec.yaw, rec.pitch, rec.roll, rec.tracked)
    if kind == "lost_tracking":
        # Oculus Insight lost tracking: the pose freezes and the tracked flag drops for ~2.5 s
        start = int(rng.integers(n // 2, 3 * n // 4))
        stop = start + int(2.5 * n / (rec.time_s[-1] - rec.time_s[0]))
        yaw, pitch, roll, tracked = rec.yaw.copy(), rec.pitch.copy(), rec.roll.copy(), rec.tracked.copy()
        for arr in (yaw, pitch, roll):
            arr[start:stop] = arr[start - 1]
        tracked[start:stop] = 0
        return Recording(rec.time_s, yaw, pitch, roll, tracked)
    return rec


def log_bytes(rec: Recording, *, drop_yaw: bool = False) -> bytes:
    import pyarrow as pa
    import pyarrow.csv as pacsv

    cols = {
        "time_s": rec.time_s,
        "yaw_deg": rec.yaw,
        "pitch_deg": rec.pitch,
        "roll_deg": rec.roll,
        "tracked": rec.tracked,
    }
    if drop_yaw:
        del cols["yaw_deg"]
    sink = pa.BufferOutputStream()
    pacsv.write_csv(pa.table(cols), sink, pacsv.WriteOptions(quoting_style="none", quoting_header="none"))
    return sink.getvalue().to_pybytes()


def truncate_last_line(data: bytes) -> bytes:
    """Cut the last line in the middle, without its newline, as when the app is killed mid-write."""
    body = data.rstrip(b"\n")
    last = body.rfind(b"\n")
    return body[: last + 1 + (len(body) - last - 1) // 2]


# --- the stage -------------------------------------------------------------------------------------------------


def follow_gaze(state: SceneState, gaze: np.ndarray, tr: Traits, rng: np.random.Generator):
    """The head and the logger after the attention: (truth yaw per step, recording)."""
    plan = plan_head(gaze, tr, state.scenario.step_s, rng)
    rec, drift_seed = record(plan, tr, state.scenario.duration_s, rng)
    return truth_yaw(plan, state.time_s, int(drift_seed[0])), rec


def simulate_participant(state: SceneState, sal: Salience, tr: Traits, rng: np.random.Generator):
    target, gaze = attend(state, sal, tr, rng)
    yaw, rec = follow_gaze(state, gaze, tr, rng)
    return target, yaw, rec


def race_stream(seed: int, scenario_key: int, index: int) -> np.random.Generator:
    """The race account's own stream of one participant (its traits and its accumulator noise): the
    participant's main stream, which draws the body and drives the head and the logger, is untouched."""
    return np.random.default_rng([seed, scenario_key, index, 1])


def check_behaviour(behaviour: str) -> str:
    if behaviour not in BEHAVIOURS:
        raise GazemimicError(f"simulate behaviour '{behaviour}': must be one of {', '.join(BEHAVIOURS)}")
    return behaviour


def run_simulate(
    scenario_path: Path,
    out: Path,
    *,
    participants: int,
    seed: int,
    damaged_files: bool = True,
    behaviour: str = "salience",
) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq
    from tqdm import tqdm

    check_behaviour(behaviour)
    sc = load_scenario(scenario_path)
    output_folder(out)
    state = scene_state(sc)
    if behaviour == "race":
        from gazemimic.data import race

        evidence = race.evidence(state)
    else:
        sal = salience(state)
    key = _scenario_key(sc.name)
    for stale in [*out.glob("P*.csv"), *out.glob("P*.json")]:
        stale.unlink()
    ids = [f"P{i + 1:02d}" for i in range(participants)]
    damaged = choose_damage(ids, seed, key) if damaged_files else {}
    truth_cols: dict[str, list] = {"participant": [], "step": [], "time_s": [], "target": [], "yaw_deg": []}
    names = [*state.entity_ids, "rest"]
    log.info(
        "simulating %d participants of %s (%d steps), seed %d, behaviour %s",
        participants,
        sc.name,
        state.n_steps,
        seed,
        behaviour,
    )
    for i in tqdm(range(participants), desc=f"simulate {sc.name}", unit="participant", leave=False):
        rng = np.random.default_rng([seed, key, i])
        tr = draw_traits(rng, i)
        if behaviour == "race":
            own = race_stream(seed, key, i)
            race_traits = race.draw_race_traits(own, tr)
            target, gaze = race.attend(state, evidence, race_traits, own)
            yaw, rec = follow_gaze(state, gaze, tr, rng)
            log.debug("%s race: %s", tr.participant, {k: v for k, v in asdict(race_traits).items() if k != "body"})
        else:
            target, yaw, rec = simulate_participant(state, sal, tr, rng)
        kind = damaged.get(tr.participant)
        if kind:
            rec = damage(rec, kind, rng)
        data = log_bytes(rec, drop_yaw=kind == "missing_yaw_column")
        if kind == "truncated_last_line":
            data = truncate_last_line(data)
        write_bytes(out / f"{tr.participant}.csv", data)
        meta = {
            "participant": tr.participant,
            "age": tr.age,
            "sex": tr.sex,
            "headset": "Quest 2",
            "refresh_rate_hz": tr.refresh_rate_hz,
            "scenario": sc.name,
        }
        write_json(out / f"{tr.participant}.json", meta)
        truth_cols["participant"] += [tr.participant] * state.n_steps
        truth_cols["step"].append(np.arange(state.n_steps, dtype=np.int32))
        truth_cols["time_s"].append(state.time_s)
        truth_cols["target"] += [names[t] for t in target]
        truth_cols["yaw_deg"].append(yaw)
        log.debug("%s: %s", tr.participant, asdict(tr))
    table = pa.table(
        {
            "participant": truth_cols["participant"],
            "step": np.concatenate(truth_cols["step"]),
            "time_s": np.concatenate(truth_cols["time_s"]),
            "target": truth_cols["target"],
            "yaw_deg": np.concatenate(truth_cols["yaw_deg"]),
        }
    )
    with atomic_path(out / "truth.parquet") as tmp:
        pq.write_table(table, tmp)
    study = {
        "scenario": sc.name,
        "participants": participants,
        "seed": seed,
        "log_columns": list(LOG_COLUMNS),
        "damaged": dict(sorted(damaged.items())),
    }
    if behaviour != "salience":  # no key = salience: a default study's study.json stays as it always was
        study["behaviour"] = behaviour
    write_json(out / "study.json", study)
    log.info(
        "wrote %d logs to %s (damaged: %s)",
        participants,
        out,
        ", ".join(f"{k} {v}" for k, v in sorted(damaged.items())) or "none",
    )
    return out
