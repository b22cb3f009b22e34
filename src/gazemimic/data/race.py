"""A second account of attention for the simulated study: a leaky competing-accumulator race.

`simulate.attend` (`simulate.behaviour: salience`, the default) lets a participant choose an entity by a
softmax over salience whenever something changes, and draws the reaction latency from a personal
range. A model shaped like that choice (the entity pointer is: a softmax over entities scored from their
cues) may look better on such participants than it would on people. This module is the other account
(`simulate.behaviour: race`), built from the sequential-sampling family of models of choice and
saccade latency, so that `reports/robustness.md` can show which conclusions survive a different
account of human attention:

- **Accumulators.** Every entity of the scenario has an accumulator, and so has "rest" (looking ahead
  or around at nothing in particular). Each integrates noisy evidence from its stimuli, leaks, and
  inhibits the others: the leaky competing accumulator (LCA) of Usher & McClelland (2001, Psychological
  Review 108, 550-592),

      dx_i = (rho_i - leak * x_i - inhibition * sum_{j != i} x_j) dt / tau + noise_sd * sqrt(dt / tau) * N(0, 1),
      x_i >= 0,

  integrated at 20 ms sub-steps (tau = 0.1 s). Evidence `rho_i`: person cues (present, talking, waving,
  walking / entering / leaving, pointing, conversation, arms crossed), being pointed at, and object cues
  by modality (a sound channel and a visual channel, each weighted per participant), each onset adding
  an exponentially decaying pulse. Absent persons have no accumulator activity. The rest accumulator has
  a constant drive that drifts up over the session ("boredom"), and the entity being looked at habituates
  (its ongoing evidence decays towards a floor while it is looked at and recovers when it is not: a
  simple stand-in for inhibition of return, Posner & Cohen 1984).
- **Decision.** The first accumulator to cross the threshold (1, the scale of everything else) captures
  gaze: the shift is committed and lands after a non-decision time (stimulus encoding and the motor part
  of the shift); while a shift is pending no other is committed (ballistic). After a dwell the winner's
  accumulator is reset to zero and the race goes on; the winner keeps the gaze until an accumulator
  crosses again (its own: it is looked at for another dwell). A rest win looks ahead or somewhere around
  (a glance direction drawn about the participant's resting direction). When the attended person leaves
  the room the gaze stays where they left until the next crossing.
- **Latency emerges.** Nothing draws a reaction time: an onset's pulse has to drive its accumulator
  over threshold against the inhibition of whatever is being looked at, plus the non-decision time, so
  latencies vary with the participant, with what is already on, and from one onset to the next. Race
  models of this kind are how reaction-time distributions are commonly modelled (Ratcliff & Smith 2004,
  Psychological Review 111, 333-367; Brown & Heathcote 2008, Cognitive Psychology 57, 153-178, the
  linear ballistic accumulator; Carpenter & Williams 1995, Nature 377, 59-62, for saccade latencies as a
  rise to threshold).

What stays as in the salience simulator: the participant's age, sex, headset refresh rate and every head
and logging trait are drawn by `simulate.draw_traits` from the participant's own stream, and the head
kinematics (minimum-jerk, under-shooting turns, eyes-only shifts), the Quest 2 logger, the damaged files
and the determinism (same seed, same bytes) are `simulate.py`'s. The race traits come from a second
stream of the same participant (`default_rng([seed, scenario key, index, 1])`), so the salience path's
random draws are untouched and a participant does not depend on the study's size.

Population traits (`draw_race_traits`; uniform unless said otherwise). The papers above give the form of
the model, not these numbers: the numbers are ours, in the model's own units (threshold 1, tau 0.1 s),
chosen so that the simulated behaviour has the properties people's gaze is known to have at the level of
ranges: shift latencies of a few hundred ms after an onset, right-skewed as reaction times are (saccadic
latencies are commonly around 0.15-0.25 s, and head-and-eye gaze shifts to a new target take longer;
measured on the default studies at seed 11: the first look at an entity after its onset comes a median
0.2-0.3 s later, interquartile range 0.2-0.6 s at the 0.1 s step), looks at an entity lasting from a
fraction of a second to several seconds (single fixations in scene viewing last a few hundred ms on
average, Henderson 2003, Trends in Cognitive Sciences 7, 498-504; an entity is usually looked at with
several), and a consensus ceiling of the study in the range of the salience simulator's (0.60-0.85,
checked by `tests/data/test_simulate_race.py` on studies of the default size; the frames stage prints it):

| trait | range | meaning |
|---|---|---|
| `leak` | 0.3-0.6 | leak of every accumulator (per tau) |
| `inhibition` | 0.6-1.1 | lateral inhibition (per tau); above the leak, so one winner at a time |
| `noise_sd` | 0.25-0.45 | accumulation noise (per sqrt(tau)) |
| `threshold` | 0.9-1.2 | crossing level (relative to evidence ~1 for a talking person) |
| `non_decision_s` | 0.10-0.25 | encoding + motor time from crossing to the gaze landing |
| `dwell_s` | 0.25-0.8 (mean; each dwell x gamma(8)/8) | time on a winner before its accumulator resets |
| `prefers_people` | beta(3, 3) | 0 = objects first, 1 = people first (weights 0.6-1.4 as in the salience simulator) |
| `sound_weight`, `visual_weight` | 0.6-1.4 each | weight of an object's sound and visual channel |
| `onset_gain` | 1.5-3.0 | height of an onset pulse |
| `onset_tau_s` | 0.3-0.7 | decay of an onset pulse |
| `rest_drive` | 0.25-0.45 | drive of the rest accumulator at the start |
| `boredom` | 0-1 | the rest drive grows by up to 0.35 x boredom over the session |
| `habituation_s` | 4-12 | time constant of the looked-at entity's habituation (floor 0.55-0.8) |
| `glance_sd_deg` | 15-35 | spread of a rest look about the resting direction |
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np

from gazemimic.data.portable import exp as _exp  # not np.exp: its last bit depends on the CPU (portable.py)
from gazemimic.data.scenario import ACTION_CODES
from gazemimic.data.scene import SceneState, onsets

REST = -1  # as in gazemimic.data.simulate
TAU_S = 0.1  # accumulator time constant
SUBSTEPS = 5  # integration sub-steps per 0.1 s scene step (20 ms)
BOREDOM_GAIN = 0.35  # the rest drive's growth over the session at boredom 1
DWELL_SHAPE = 8.0  # gamma shape of a dwell (mean dwell_s, coefficient of variation 0.35)


@dataclass(frozen=True)
class RaceTraits:
    """One participant of the race account: the head and logging traits of `simulate.Traits` (`body`)
    and the accumulators' own. `participant` etc. are the body's."""

    body: object  # gazemimic.data.simulate.Traits
    leak: float
    inhibition: float
    noise_sd: float
    threshold: float
    non_decision_s: float
    dwell_s: float
    prefers_people: float
    sound_weight: float
    visual_weight: float
    onset_gain: float
    onset_tau_s: float
    rest_drive: float
    boredom: float
    habituation_s: float
    habituation_floor: float
    glance_sd_deg: float

    def __getattr__(self, name: str):  # the body's traits (rest_deg, head_gain, participant, ...)
        if name == "body":
            raise AttributeError(name)
        return getattr(self.body, name)


def draw_race_traits(rng: np.random.Generator, body) -> RaceTraits:
    """The race traits of one participant from its own (second) stream; `body` is its `simulate.Traits`."""
    return RaceTraits(
        body=body,
        leak=float(rng.uniform(0.3, 0.6)),
        inhibition=float(rng.uniform(0.6, 1.1)),
        noise_sd=float(rng.uniform(0.25, 0.45)),
        threshold=float(rng.uniform(0.9, 1.2)),
        non_decision_s=float(rng.uniform(0.10, 0.25)),
        dwell_s=float(rng.uniform(0.25, 0.8)),
        prefers_people=float(rng.beta(3.0, 3.0)),
        sound_weight=float(rng.uniform(0.6, 1.4)),
        visual_weight=float(rng.uniform(0.6, 1.4)),
        onset_gain=float(rng.uniform(1.5, 3.0)),
        onset_tau_s=float(rng.uniform(0.3, 0.7)),
        rest_drive=float(rng.uniform(0.25, 0.45)),
        boredom=float(rng.uniform(0.0, 1.0)),
        habituation_s=float(rng.uniform(4.0, 12.0)),
        habituation_floor=float(rng.uniform(0.55, 0.8)),
        glance_sd_deg=float(rng.uniform(15.0, 35.0)),
    )


# --- evidence ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Evidence:
    """Participant-independent evidence channels, (E, T) each; a participant weighs them."""

    person: np.ndarray  # person cues (0 for objects)
    pointed: np.ndarray  # being pointed at
    sound: np.ndarray  # an object stimulus with a sound modality is on
    visual: np.ndarray  # an object stimulus with a visual modality is on
    onset: np.ndarray  # bool: something about the entity started at this step
    present: np.ndarray  # bool
    is_person: np.ndarray  # (E,)


def evidence(state: SceneState) -> Evidence:
    sc = state.scenario
    act = state.action
    present = state.present
    person = state.is_person[:, None]
    cues = (
        0.15
        + 0.9 * state.talking
        + 0.75 * (act == ACTION_CODES["waving"])
        + 0.5 * state.moving
        + 0.5 * (act == ACTION_CODES["entering"])
        + 0.35 * (act == ACTION_CODES["pointing"])
        + 0.1 * (act == ACTION_CODES["conversation"])
        + 0.05 * (act == ACTION_CODES["arms_crossed"])
    )
    person_cues = np.where(person, present * cues, 0.0)
    sound = np.zeros(present.shape)
    visual = np.zeros(present.shape)
    for (ent, stim), mask in state.stimuli.items():
        i = state.index(ent)
        modalities = set(sc.entity(ent).stimuli[stim])
        if "sound" in modalities:
            sound[i] = np.maximum(sound[i], mask)
        if "visual" in modalities:
            visual[i] = np.maximum(visual[i], mask)
    return Evidence(
        person_cues,
        state.pointed_at.astype(float),
        sound,
        visual,
        onsets(state) & present,
        present.copy(),
        state.is_person.copy(),
    )


def drive(ev: Evidence, tr: RaceTraits, step_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(ongoing, pulses), (E, T) each: the participant's weighting of the evidence channels and its onset
    pulses (an exponential kernel run forward over the onsets)."""
    people = 0.6 + 0.8 * tr.prefers_people
    objects = 1.4 - 0.8 * tr.prefers_people
    ongoing = np.where(
        ev.is_person[:, None],
        people * ev.person,
        objects * 0.7 * (tr.sound_weight * ev.sound + tr.visual_weight * ev.visual),
    )
    ongoing = (ongoing + 1.1 * ev.pointed) * ev.present
    pulses = np.zeros_like(ongoing)
    decay = float(_exp(-step_s / tr.onset_tau_s))
    acc = np.zeros(ongoing.shape[0])
    weight = np.where(ev.is_person, people, objects)
    for t in range(ongoing.shape[1]):
        acc = acc * decay + tr.onset_gain * weight * ev.onset[:, t]
        pulses[:, t] = acc
    return ongoing, pulses * ev.present


# --- the race -----------------------------------------------------------------------------------------


def lca_step(
    x: np.ndarray, rho: np.ndarray, leak: float, inhibition: float, gain: float, noise: np.ndarray
) -> np.ndarray:
    """One Euler step of the leaky competing accumulators, in place (and returned): `gain` = dt / tau,
    `noise` already scaled by noise_sd * sqrt(dt / tau); activations stay >= 0."""
    x += (rho - leak * x - inhibition * (x.sum() - x)) * gain + noise
    np.maximum(x, 0.0, out=x)
    return x


def attend(state: SceneState, ev: Evidence, tr: RaceTraits, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Per step: the attended entity index (REST for none) and the gaze azimuth in degrees, as
    `simulate.attend` returns them, from the race of the participant's accumulators."""
    n_e, n_t = ev.present.shape
    step = state.scenario.step_s
    dt = step / SUBSTEPS
    gain = dt / TAU_S
    ongoing, pulses = drive(ev, tr, step)
    rest_input = tr.rest_drive + BOREDOM_GAIN * tr.boredom * np.arange(n_t) / n_t
    noise = rng.standard_normal((n_t, SUBSTEPS, n_e + 1)) * (tr.noise_sd * np.sqrt(gain))
    # n_t (from an untyped shape) would pick numpy's scalar overload
    dwell_draws = cast(np.ndarray, rng.gamma(DWELL_SHAPE, tr.dwell_s / DWELL_SHAPE, size=n_t))  # <= 1 dwell a step
    glance_draws = np.clip(tr.rest_deg + tr.glance_sd_deg * rng.standard_normal(n_t), -85.0, 85.0)
    hab_decay = float(_exp(-step / tr.habituation_s))
    floor = tr.habituation_floor

    target = np.full(n_t, REST, dtype=np.int32)
    gaze = np.full(n_t, tr.rest_deg)
    x = np.zeros(n_e + 1)
    rho = np.zeros(n_e + 1)
    habit = np.ones(n_e)
    alive = np.ones(n_e + 1, dtype=bool)
    current = n_e  # the rest accumulator's index
    here_deg = tr.rest_deg  # where a rest look (or a departed person's place) points
    pending, pending_at = -1, 0.0
    dwell_end, reset_done = 0.0, True
    n_dwell = n_glance = 0
    leak, inhibition, threshold = tr.leak, tr.inhibition, tr.threshold
    for t in range(n_t):
        alive[:n_e] = ev.present[:, t]
        rho[:n_e] = ongoing[:, t] * habit + pulses[:, t]
        rho[n_e] = rest_input[t]
        for s in range(SUBSTEPS):
            now = t * step + s * dt
            lca_step(x, rho, leak, inhibition, gain, noise[t, s])
            x[~alive] = 0.0
            if pending >= 0 and now >= pending_at:  # the committed shift lands
                current, pending = pending, -1
                if current == n_e:
                    here_deg = float(glance_draws[n_glance % n_t])
                    n_glance += 1
                dwell_end, reset_done = now + float(dwell_draws[n_dwell % n_t]), False
                n_dwell += 1
            if not reset_done and now >= dwell_end:
                x[current] = 0.0  # the winner's accumulator resets after its dwell
                reset_done = True
            if pending < 0 and reset_done:
                best = int(np.argmax(x))
                if x[best] >= threshold:
                    pending, pending_at = best, now + tr.non_decision_s
        if current < n_e and not alive[current]:  # the person left: the gaze stays where they went
            here_deg = float(state.azimuth_deg[current, t - 1]) if t else tr.rest_deg
            current = n_e
        if current < n_e:
            habit[current] = floor + (habit[current] - floor) * hab_decay
        recover = np.ones(n_e, dtype=bool)
        if current < n_e:
            recover[current] = False
        habit[recover] = 1.0 - (1.0 - habit[recover]) * hab_decay
        if current == n_e:
            target[t], gaze[t] = REST, here_deg
        else:
            target[t], gaze[t] = current, state.azimuth_deg[current, t]
    return target, gaze
