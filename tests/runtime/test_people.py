"""The sensor-neutral half of perception (`people.SceneTracker`) on PerceptionFrames built by hand, as a
source that is neither a Kinect nor ROS 2 would (a ZED camera, a microphone array): what the tracker
judges from ids, positions and reported cues alone, and the objects a source sees."""

from __future__ import annotations

import math

import pytest
from rt_helpers import SCENARIO2

from gazemimic.config import RuntimeParams
from gazemimic.data.scenario import ACTION_CODES, load_scenario
from gazemimic.runtime.people import SceneTracker
from gazemimic.runtime.perception_frame import PerceptionFrame, Person, SeenObject


@pytest.fixture(scope="module")
def sc():
    return load_scenario(SCENARIO2)


def at(az_deg: float, dist_m: float = 2.0, z: float = 0.0) -> tuple[float, float, float]:
    """REP-103 (x ahead, y left) at `az_deg`, + = right."""
    a = math.radians(az_deg)
    return (dist_m * math.cos(a), -dist_m * math.sin(a), z)


def col(step, sc, entity: str, attr: str):
    return getattr(step, attr)[[e.id for e in sc.entities].index(entity)]


def test_people_fill_the_slots_left_to_right_with_their_own_ids(sc):
    tr = SceneTracker(sc)
    tr.update(PerceptionFrame(0.0, (Person("zed-7", at(40.0)), Person("zed-2", at(-20.0, 3.0)))))
    assert tr.slots() == {"zed-2": "w1", "zed-7": "w2"} and tr.body_of("w2") == "zed-7"
    step = tr.step()
    assert col(step, sc, "w1", "azimuth_deg") == pytest.approx(-20.0)
    assert col(step, sc, "w1", "distance_m") == pytest.approx(3.0)
    assert not col(step, sc, "m1", "present")


def test_reported_cues_and_what_the_tracker_judges_itself(sc):
    """Speaking holds speaking_hold_s past the last frame that says so; a reported pointing names its
    target (a person by their id, an object by the room's); walking comes from the floor when the source
    says nothing, and from the source when it does; unknown gestures are no gesture."""
    p = RuntimeParams()
    tr = SceneTracker(sc, p)
    for k in range(10):  # 1 s at 10 Hz: anna talks and points at the door, ben walks 1 m/s sideways
        t = k / 10
        anna = Person("anna", at(-20.0), speaking=True, pointing=True, pointing_at="door")
        ben = Person("ben", (2.0, -0.5 - t, 0.0))
        tr.update(PerceptionFrame(t, (anna, ben)))
    step = tr.step()
    a, b = tr.slots()["anna"], tr.slots()["ben"]
    assert col(step, sc, a, "talking") and not col(step, sc, b, "talking")
    assert col(step, sc, a, "action") == ACTION_CODES["pointing"] and col(step, sc, "door", "pointed_at")
    assert col(step, sc, b, "moving") and col(step, sc, b, "action") == ACTION_CODES["walking"]
    tr.update(
        PerceptionFrame(
            1.0 + p.speaking_hold_s + 0.05, (Person("anna", at(-20.0)), Person("ben", (2.0, -1.4, 0.0), moving=False))
        )
    )
    step = tr.step()
    assert not col(step, sc, a, "talking") and not col(step, sc, b, "moving"), "the hold ran out; the source says still"
    assert col(step, sc, a, "action") == ACTION_CODES["idle"] and not col(step, sc, "door", "pointed_at")


def test_a_sound_is_put_on_the_person_near_it_or_on_the_sounding_object(sc):
    p = RuntimeParams()
    tr = SceneTracker(sc, p)
    tr.update(PerceptionFrame(0.0, (Person("anna", at(-20.0)),), sounds=(-18.0,)))
    assert col(tr.step(), sc, tr.slots()["anna"], "talking")
    tr.update(PerceptionFrame(0.1, (Person("anna", at(-20.0)),), sounds=(70.0,)))  # far from anna: the door
    assert tr.step().stimuli[("door", "open")]


def test_objects_a_source_sees_replace_the_room_file_s_and_the_unseen_are_absent(sc):
    tr = SceneTracker(sc)
    tr.update(PerceptionFrame(0.0, (Person("anna", at(0.0)),)))
    step = tr.step()
    assert tr.object_directions() is None, "a source that reports no objects: the room file's places"
    assert col(step, sc, "door", "present") and col(step, sc, "door", "azimuth_deg") == 72.0
    seen = (SeenObject("door", at(30.0, 3.0, 1.0)), SeenObject("lamp", at(0.0)))  # lamp: not in this room
    tr.update(PerceptionFrame(0.1, (Person("anna", at(0.0)),), objects=seen))
    step = tr.step()
    assert tr.object_directions() == {"door": pytest.approx(30.0)}
    assert col(step, sc, "door", "azimuth_deg") == pytest.approx(30.0) and col(
        step, sc, "door", "distance_m"
    ) == pytest.approx(3.0)
    assert not col(step, sc, "shelf", "present") and not col(step, sc, "phone", "present")
    assert tr.counts["unknown_objects"] == 1


def test_elevation_of_a_slotted_person_and_of_a_seen_object_from_the_head(sc):
    """How far up the robot must tilt to look at an entity (#26 §2 pitch): a person's position (the head
    where the source has one) or a seen object's, from a head `eye_height_m` above the frame's origin;
    unknown (None) for an empty slot and for an object at the room file's place, which has no height."""
    tr = SceneTracker(sc)
    tr.update(PerceptionFrame(0.0, (Person("anna", at(-20.0, 2.0, 1.5)),)))
    slot = next(e for e in tr.person_slots if tr.body_of(e) == "anna")
    assert tr.elevation_deg(slot, 0.5) == pytest.approx(math.degrees(math.atan2(1.0, 2.0)))
    assert tr.elevation_deg(slot, 2.0) == pytest.approx(-math.degrees(math.atan2(0.5, 2.0))), "below the head"
    empty = next(e for e in tr.person_slots if tr.body_of(e) is None)
    assert tr.elevation_deg(empty, 0.5) is None
    assert tr.elevation_deg("door", 0.5) is None, "the room file's door: no height"
    door = SeenObject("door", at(30.0, 3.0, 0.5))
    tr.update(PerceptionFrame(0.1, (Person("anna", at(-20.0, 2.0, 1.5)),), objects=(door,)))
    assert tr.elevation_deg("door", 0.5) == pytest.approx(0.0)
    assert tr.elevation_deg("door", 3.5) == pytest.approx(-45.0)
