"""The runtime's perception vocabulary: who and what the robot perceives at one instant, sensor-neutral.

Every live source adapts to it (the Kinect UDP path through `rules.KinectAdapter`, ROS 2 in
`ros2.source`), and `people.SceneTracker` turns it into the room's entity state for the features, so
no sensor's private format (Kinect joints, audio beams, TF trees) travels past its adapter.

Positions are in the robot's base frame (REP-103: metres, x ahead, y left, z up). A cue a sensor cannot
observe is None (unknown), never guessed: a body tracked without a skeleton neither waves nor points.
"""

from __future__ import annotations

import math
from dataclasses import KW_ONLY, dataclass

Point = tuple[float, float, float]


def azimuth_deg(p) -> float:
    """The azimuth of a base-frame point: degrees, 0 = ahead, + = right (the scene matrix's convention)."""
    return math.degrees(math.atan2(-p[1], p[0]))


@dataclass(frozen=True)
class Person:
    id: str | int  # the source's own (a Kinect body index, a ROS4HRI body id)
    # where the person is seen (their head where the sensor has one), base frame
    position: Point
    # their place on the floor (x, y), for distance and walking; None: under `position`
    ground: tuple[float, float] | None = None
    speaking: bool | None = None
    waving: bool | None = None
    pointing: bool | None = None
    # what they point at: a room entity's id or another person's id (None: nothing the sensor could name)
    pointing_at: str | int | None = None
    arms_crossed: bool | None = None
    # None: the tracker judges walking from `ground` over time
    moving: bool | None = None

    @property
    def azimuth_deg(self) -> float:
        return azimuth_deg(self.position)

    @property
    def floor(self) -> tuple[float, float]:
        return self.ground if self.ground is not None else (self.position[0], self.position[1])


@dataclass(frozen=True)
class SeenObject:
    id: str  # the room's object it is
    position: Point

    @property
    def azimuth_deg(self) -> float:
        return azimuth_deg(self.position)


@dataclass(frozen=True)
class PerceptionFrame:
    t: float
    people: tuple[Person, ...] = ()
    _: KW_ONLY
    # the room's objects the source sees now, where they are; None: a source that does not see objects
    # (the room file's places hold). An object of the room that is not here is absent, and never attended.
    objects: tuple[SeenObject, ...] | None = None
    # (object id, stimulus) reported on at this instant (a door sensor, a smart plug, a ROS topic)
    events: tuple[tuple[str, str], ...] = ()
    # azimuths (deg, + = right) of confident sounds no source has put on a person: the tracker gives each
    # to the person it comes from, or to the room's nearest sounding object when nobody is near it
    sounds: tuple[float, ...] = ()


def camera_to_base(p) -> Point:
    """Kinect camera space (x right, y up, z ahead) -> REP-103 (x ahead, y left, z up)."""
    return (p[2], -p[0], p[1])


def base_to_camera(p) -> Point:
    """REP-103 (x ahead, y left, z up) -> Kinect camera space (x right, y up, z ahead)."""
    return (-p[1], p[2], p[0])
