"""The perception rules on synthetic frames, and on a whole scenario rendered as Kinect frames."""

from __future__ import annotations

import math

import numpy as np
import pytest
from kinect_synth import render, skeleton
from rt_helpers import SCENARIO2, SMALL_ROOM

from gazemimic.config import RuntimeParams
from gazemimic.data.scenario import ACTION_CODES, load_scenario
from gazemimic.data.scene import feature_matrix, scene_state
from gazemimic.runtime.features import FeatureBuilder
from gazemimic.runtime.messages import Audio, Body, KinectFrame
from gazemimic.runtime.people import assign_slots
from gazemimic.runtime.rules import RulesEngine, azimuth_deg, count_reversals, elbow_angle_deg

FPS = 30


@pytest.fixture(scope="module")
def sc():
    return load_scenario(SCENARIO2)


def body(i, az, dist=2.5, **kw):
    return Body(i, True, skeleton(az, dist, **kw), "open", "open")


def frame(t, *bodies, audio=None, objects=()):
    return KinectFrame(t, tuple(bodies), audio, tuple(objects))


def feed(engine, frames):
    for f in frames:
        engine.update(f)
    return engine.step()


def entity(step, sc, ent_id, attr):
    return getattr(step, attr)[[e.id for e in sc.entities].index(ent_id)]


# --- geometry and slots ---


def test_azimuth_is_atan2_x_z_in_degrees_right_positive():
    assert azimuth_deg((1.0, 0.0, 1.0)) == pytest.approx(45.0)
    assert azimuth_deg((-1.0, 0.3, 1.0)) == pytest.approx(-45.0)
    assert azimuth_deg((0.0, 0.0, 2.0)) == 0.0
    assert elbow_angle_deg((0, 0, 0), (0.3, 0, 0), (0.6, 0, 0)) == pytest.approx(180.0)


def test_slots_left_to_right():
    assert assign_slots({}, {"a": 20.0, "b": -30.0, "c": 5.0}, 4, 8.0) == {"b": 0, "c": 1, "a": 2}
    assert assign_slots({}, {i: float(i) for i in range(6)}, 4, 8.0) == {0: 0, 1: 1, 2: 2, 3: 3}


def test_slot_hysteresis_people_crossing():
    slots = assign_slots({}, {"a": -10.0, "b": 0.0}, 4, 8.0)
    assert slots == {"a": 0, "b": 1}
    history = []
    for az_a in [-5, 0, 5, -5, 5, 7.9, 0, 6]:  # a wanders around b: within the hysteresis, no swap
        slots = assign_slots(slots, {"a": az_a, "b": 0.0}, 4, 8.0)
        history.append(slots["a"])
    assert history == [0] * 8
    slots = assign_slots(slots, {"a": 8.5, "b": 0.0}, 4, 8.0)  # clearly past: swap once
    assert slots == {"a": 1, "b": 0}
    for az_a in [5, 0, -5, 3]:  # and no swap back until clearly past the other way
        slots = assign_slots(slots, {"a": az_a, "b": 0.0}, 4, 8.0)
        assert slots == {"a": 1, "b": 0}


def test_slots_survive_a_person_leaving_and_new_ones_fit_in_order():
    slots = assign_slots({}, {"a": -30.0, "b": 0.0, "c": 30.0}, 4, 8.0)
    slots = assign_slots(slots, {"a": -30.0, "c": 30.0}, 4, 8.0)  # b leaves: the others keep their slots
    assert slots == {"a": 0, "c": 2}
    slots = assign_slots(slots, {"a": -30.0, "c": 30.0, "d": 5.0}, 4, 8.0)  # d between them takes the free slot 1
    assert slots == {"a": 0, "d": 1, "c": 2}
    slots = assign_slots(slots, {"a": -30.0, "c": 30.0, "d": 5.0, "e": -60.0}, 4, 8.0)  # e far left: re-sorted
    assert slots == {"e": 0, "a": 1, "d": 2, "c": 3}


def test_with_more_people_than_slots_a_speaker_takes_a_silent_person_s_slot():
    full = {"a": -40.0, "b": -10.0, "c": 10.0, "d": 60.0}
    slots = assign_slots({}, full, 4, 8.0)
    # e stands nearest ahead but is silent: the slotted ones keep their slots
    assert assign_slots(slots, {**full, "e": 2.0}, 4, 8.0) == slots
    # e speaks: it takes the slot of the silent person furthest from ahead (d); within the hysteresis of c
    # (8 deg), no one else moves
    spoke = assign_slots(slots, {**full, "e": 2.0}, 4, 8.0, speaking={"e"})
    assert spoke == {"a": slots["a"], "b": slots["b"], "c": slots["c"], "e": slots["d"]}
    # a slotted speaker is never the one to give way, however far it stands
    assert "d" in assign_slots(slots, {**full, "e": 2.0}, 4, 8.0, speaking={"d", "e"})
    # once e is silent again it keeps the slot: the slotted come before the newcomers, no swapping back
    assert assign_slots(spoke, {**full, "e": 2.0}, 4, 8.0) == spoke


def test_a_fifth_person_who_speaks_is_in_the_model_s_view(sc):
    """Scenario 2 has four person slots: four people stand silent, a fifth walks in and speaks. The speaker
    gets a slot (and its talking column) from the next frame on; the silent one furthest ahead gives way."""
    p = RuntimeParams()
    eng = RulesEngine(sc, p)
    crowd = [body(1, -50.0), body(2, -15.0), body(3, 15.0), body(4, 70.0)]
    step = feed(eng, [frame(i / FPS, *crowd) for i in range(5)])
    assert set(eng.slots()) == {1, 2, 3, 4} and not step.talking.any()
    newcomer = body(5, 30.0)
    step = feed(eng, [frame((5 + i) / FPS, *crowd, newcomer) for i in range(3)])
    assert 5 not in eng.slots(), "a silent newcomer waits: the room's slots are taken"
    beam = Audio(math.radians(30.0), 0.9)
    step = feed(eng, [frame((8 + i) / FPS, *crowd, newcomer, audio=beam) for i in range(2)])
    slots = eng.slots()
    assert 5 in slots and 4 not in slots, slots
    assert entity(step, sc, slots[5], "talking") and entity(step, sc, slots[5], "azimuth_deg") == pytest.approx(
        30.0, abs=0.01
    )
    assert int(step.talking.sum()) == 1


def test_engine_maps_slots_to_person_entities_in_feature_order(sc):
    eng = RulesEngine(sc)
    assert eng.person_slots == ["w1", "w2", "m1", "m2"]
    step = feed(eng, [frame(0.0, body(7, 40.0), body(9, -20.0))])
    assert eng.slots() == {9: "w1", 7: "w2"}
    assert entity(step, sc, "w1", "azimuth_deg") == pytest.approx(-20.0, abs=0.01)
    assert entity(step, sc, "w2", "azimuth_deg") == pytest.approx(40.0, abs=0.01)
    assert not entity(step, sc, "m1", "present") and entity(step, sc, "door", "present")


# --- kinematics ---


def walking(v_m_s, seconds=1.0, az0=-10.0, dist=2.5):
    out = []
    for f in range(int(seconds * FPS)):
        t = f / FPS
        x0, z0 = dist * math.sin(math.radians(az0)), dist * math.cos(math.radians(az0))
        x = x0 + v_m_s * t
        out.append(frame(t, body(1, math.degrees(math.atan2(x, z0)), math.hypot(x, z0))))
    return out


def test_moving_is_hip_speed_over_threshold(sc):
    step = feed(RulesEngine(sc), walking(0.6))
    assert entity(step, sc, "w1", "moving") and entity(step, sc, "w1", "action") == ACTION_CODES["walking"]
    rng = np.random.default_rng(1)
    jitter = [
        frame(f / FPS, Body(1, True, skeleton(-10.0, 2.5, rng=rng, noise_m=0.01), "open", "open")) for f in range(30)
    ]
    step = feed(RulesEngine(sc), jitter)  # Kinect jitter alone is not walking
    assert not entity(step, sc, "w1", "moving") and entity(step, sc, "w1", "action") == ACTION_CODES["idle"]


def test_waving_needs_the_hand_above_the_shoulder_swinging(sc):
    eng = RulesEngine(sc)
    frames = [frame(f / FPS, body(1, 0.0, t=f / FPS, waving=True)) for f in range(40)]
    assert entity(feed(eng, frames[:10]), sc, "w1", "action") == ACTION_CODES["idle"]  # not yet: no oscillation seen
    assert entity(feed(eng, frames[10:]), sc, "w1", "action") == ACTION_CODES["waving"]
    raised = skeleton(0.0, 2.5, t=0.0, waving=True)  # a raised hand that does not swing
    step = feed(RulesEngine(sc), [frame(f / FPS, Body(1, True, raised, "open", "open")) for f in range(40)])
    assert entity(step, sc, "w1", "action") == ACTION_CODES["idle"]


def test_pointing_extended_arm_and_its_target(sc):
    door = next(e for e in sc.entities if e.id == "door")
    door_xz = (
        door.distance_m * math.sin(math.radians(door.azimuth_deg)),
        door.distance_m * math.cos(math.radians(door.azimuth_deg)),
    )
    step = feed(RulesEngine(sc), [frame(0.0, body(1, 10.0, point_to=door_xz))])
    assert entity(step, sc, "w1", "action") == ACTION_CODES["pointing"]
    assert entity(step, sc, "door", "pointed_at")
    assert not entity(step, sc, "screen", "pointed_at")
    step = feed(
        RulesEngine(sc),
        [
            frame(
                0.0,
                body(1, 10.0),
                body(2, -40.0, point_to=(2.5 * math.sin(math.radians(10)), 2.5 * math.cos(math.radians(10)))),
            )
        ],
    )
    assert entity(step, sc, "w2", "pointed_at"), "the person at +10 deg (slot w2) is pointed at by the one at -40 (w1)"
    assert entity(step, sc, "w1", "action") == ACTION_CODES["pointing"]
    step = feed(RulesEngine(sc), [frame(0.0, body(1, 10.0))])  # arms hanging
    assert entity(step, sc, "w1", "action") == ACTION_CODES["idle"] and not step.pointed_at.any()


def test_arms_crossed(sc):
    step = feed(RulesEngine(sc), [frame(0.0, body(1, 0.0, arms_crossed=True))])
    assert entity(step, sc, "w1", "action") == ACTION_CODES["arms_crossed"]


def test_entering_is_a_new_body_at_the_edge_for_a_while(sc):
    p = RuntimeParams()
    eng = RulesEngine(sc, p)
    step = feed(eng, [frame(0.0, body(1, 40.0))])
    assert entity(step, sc, "w1", "action") == ACTION_CODES["entering"]
    step = feed(eng, [frame(p.entering_s + 0.1, body(1, 40.0))])
    assert entity(step, sc, "w1", "action") == ACTION_CODES["idle"]
    step = feed(RulesEngine(sc, p), [frame(0.0, body(1, 5.0))])  # appearing mid-view is not entering
    assert entity(step, sc, "w1", "action") == ACTION_CODES["idle"]


# --- sound ---


def test_speaking_is_a_confident_beam_near_a_body(sc):
    p = RuntimeParams()
    eng = RulesEngine(sc, p)
    step = feed(eng, [frame(0.0, body(1, 10.0), body(2, -30.0), audio=Audio(math.radians(12.0), 0.9))])
    assert entity(step, sc, "w2", "talking") and not entity(step, sc, "w1", "talking")
    step = feed(eng, [frame(p.speaking_hold_s + 0.05, body(1, 10.0), body(2, -30.0))])
    assert not step.talking.any(), "talking ends speaking_hold_s after the last beam"
    step = feed(
        RulesEngine(sc, p), [frame(0.0, body(1, 10.0), audio=Audio(math.radians(10.0), p.speaking_confidence - 0.1))]
    )
    assert not step.talking.any(), "a beam below the confidence threshold is no speech"


def test_a_confident_beam_far_from_bodies_is_the_nearest_sounding_object(sc):
    p = RuntimeParams()
    eng = RulesEngine(sc, p)
    # mobile phone at -20 deg (alert: sound); the person stands at +30
    step = feed(eng, [frame(0.0, body(1, 30.0), audio=Audio(math.radians(-18.0), 0.8))])
    assert step.stimuli[("mobile", "alert")] and not entity(step, sc, "w1", "talking")
    assert sum(step.stimuli.values()) == 1
    step = feed(eng, [frame(p.object_event_hold_s + 0.05, body(1, 30.0))])
    assert not any(step.stimuli.values())
    # the desk phone at +45 deg: its first sound stimulus is `ring`
    step = feed(RulesEngine(sc, p), [frame(0.0, audio=Audio(math.radians(47.0), 0.8))])
    assert step.stimuli[("phone", "ring")]
    # ambiguous: 20 deg from a body (beyond speaking, short of the separation): neither
    step = feed(RulesEngine(sc, p), [frame(0.0, body(1, 20.0), audio=Audio(0.0, 0.9))])
    assert not step.talking.any() and not any(step.stimuli.values())
    # the door's first sound stimulus is `open` (open: [visual, sound]); 72 deg is within reach of a beam at 60
    step = feed(RulesEngine(sc, p), [frame(0.0, audio=Audio(math.radians(60.0), 0.9))])
    assert step.stimuli[("door", "open")] and not step.stimuli[("door", "knock")]


def test_object_events_from_other_sensors(sc):
    eng = RulesEngine(sc)
    step = feed(
        eng, [frame(0.0, objects=[("door", "open"), ("screen", "news"), ("door", "explode"), ("vase", "fall")])]
    )
    assert step.stimuli[("door", "open")] and step.stimuli[("screen", "news")]
    assert sum(step.stimuli.values()) == 2
    assert eng.counts["unknown_object_events"] == 2


def test_a_small_room_fills_its_one_person_slot_and_its_six_columns():
    """#24 §1: a room of 1 person and 2 objects takes one body (the nearest ahead), whatever the sensor sees."""
    small = load_scenario(SMALL_ROOM)
    eng, builder = RulesEngine(small), FeatureBuilder(small)
    step = feed(eng, [frame(0.1 * i, body(1, -40.0), body(2, 15.0), objects=[("kettle", "boil")]) for i in range(5)])
    assert eng.slots() == {2: "host"}
    row = builder.build(step)
    assert row.shape == (6,)
    named = dict(zip(small.feature_names, row))
    assert named["host_present"] == 1.0 and named["host_azimuth"] == pytest.approx(15.0 / 90.0, abs=0.02)
    assert named["kettle_sound"] == 1.0 and named["lamp_light"] == 0.0


def test_frames_out_of_order_are_dropped_and_a_restarted_bridge_resets(sc):
    eng = RulesEngine(sc)
    assert eng.update(frame(10.0, body(1, 0.0)))
    assert not eng.update(frame(9.5, body(1, 20.0)))
    assert eng.step().t == 10.0
    assert eng.update(frame(0.0, body(1, 20.0)))  # far back in time: the bridge restarted
    assert eng.counts["resets"] == 1 and eng.step().t == 0.0


def test_reversals():
    assert count_reversals([0, 1, 0, 1, 0], 0.5) == 3
    assert count_reversals([0, 0.1, 0, 0.1, 0], 0.5) == 0
    assert count_reversals([], 0.5) == 0


# --- a whole scenario as Kinect frames ---


def test_rendered_scenario2_reproduces_its_scene_matrix(sc):
    """Scenario 2 rendered as 30 Hz Kinect frames (skeletons with 1 cm jitter, audio beams, object
    events) and read back by the rules gives the scene matrix: objects and sound exactly, persons up
    to the slot order (left to right instead of by identity) and the rules' short detection lags."""
    state = scene_state(sc)
    truth = feature_matrix(state)
    params = RuntimeParams(object_event_hold_s=0.05, speaking_hold_s=0.05)  # frame-exact on/off for the comparison
    eng, builder = RulesEngine(sc, params), FeatureBuilder(sc)
    frames = render(state, fps=FPS)
    rows = []
    for f, fr in enumerate(frames):
        eng.update(fr)
        if f % 3 == 2:
            rows.append(builder.build(eng.step()))
    live = np.array(rows)
    assert live.shape == truth.shape
    np.testing.assert_array_equal(live[:, 16:], truth[:, 16:])  # the eight non-human channels

    def people(row):
        return sorted((tuple(row[4 * p : 4 * p + 4]) for p in range(4) if row[4 * p] > 0.5), key=lambda x: x[1])

    same_count = az_ok = talk_ok = action_ok = n = 0
    for k in range(len(truth)):
        a, b = people(live[k]), people(truth[k])
        same_count += len(a) == len(b)
        for x, y in zip(a, b):
            n += 1
            az_ok += abs(x[1] - y[1]) * 90 < 2.0
            talk_ok += x[3] == y[3]
            action_ok += abs(x[2] - y[2]) < 1e-6
    assert same_count == len(truth)
    assert az_ok / n >= 0.99 and talk_ok / n >= 0.99
    assert action_ok / n >= 0.85, f"action codes agree on {action_ok / n:.1%} of person-steps"


def test_a_kinect_body_s_head_gives_its_elevation_from_the_head_height(sc):
    """#26 §2 pitch through the Kinect path: the head joint is the person's position (camera y up), so the
    tracker knows how far up the robot must look at that person, from runtime.head_height_m above the
    sensor."""
    eng = RulesEngine(sc)
    feed(eng, [frame(0.0, body(7, 40.0, dist=2.5))])
    (slot,) = eng.slots().values()
    # the synthetic head is 0.4 m above the sensor (kinect_synth.HEAD_Y), 2.5 m away
    assert eng.scene.elevation_deg(slot, 0.0) == pytest.approx(math.degrees(math.atan2(0.4, 2.5)), abs=0.5)
    assert eng.scene.elevation_deg(slot, 0.4) == pytest.approx(0.0, abs=0.5)
