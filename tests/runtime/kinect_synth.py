"""Synthetic Kinect frames: render a scenario's scene state as the bridge would send it (schema v1).

A person becomes a skeleton facing the robot at its azimuth and distance (camera space, robot's frame:
x + = right, y up, z forward); waving raises a bent arm and swings the hand sideways at 2 Hz; pointing
stretches the arm toward the target entity; arms crossed puts each hand at the other elbow; a talking
person gets the audio beam; object stimuli come as `objects` events. Joints get 1 cm of Gaussian noise
(seeded), like a Kinect's own jitter. Used by the rules tests and the UDP end-to-end test;
`frame_message` writes a frame back as its v1 message (the inverse of `messages.parse_message`).
"""

from __future__ import annotations

import math

import numpy as np

from gazemimic.data.scenario import ACTION_CODES
from gazemimic.data.scene import SceneState
from gazemimic.runtime.messages import SCHEMA_VERSION, Audio, Body, KinectFrame

HIP_Y, SHOULDER_Y, HEAD_Y = -0.35, 0.15, 0.4
SHOULDER_HALF = 0.18


def frame_message(frame: KinectFrame) -> dict:
    """The v1 JSON object of a frame: `parse_message` of its JSON gives the frame back."""
    bodies = []
    for b in frame.bodies:
        item: dict = {"id": b.id, "tracked": b.tracked}
        if b.tracked:
            item["joints"] = {k: list(v) for k, v in b.joints.items()}
            item["hand_left_state"] = b.hand_left_state
            item["hand_right_state"] = b.hand_right_state
        bodies.append(item)
    out: dict = {
        "v": SCHEMA_VERSION,
        "t": frame.t,
        "bodies": bodies,
        "audio": None
        if frame.audio is None
        else {"beam_angle_rad": frame.audio.beam_angle_rad, "confidence": frame.audio.confidence},
    }
    if frame.objects:
        out["objects"] = [{"object": o, "event": e} for o, e in frame.objects]
    return out


def _xz(az_deg: float, dist: float) -> tuple[float, float]:
    a = math.radians(az_deg)
    return dist * math.sin(a), dist * math.cos(a)


def skeleton(
    az_deg: float,
    dist: float,
    *,
    t: float = 0.0,
    waving: bool = False,
    point_to=None,
    arms_crossed: bool = False,
    rng: np.random.Generator | None = None,
    noise_m: float = 0.01,
) -> dict:
    """Joint positions of a person facing the robot."""
    cx, cz = _xz(az_deg, dist)
    a = math.radians(az_deg)
    u = (math.cos(a), -math.sin(a))  # the robot's right, across the line of sight

    # facing the robot, the person's left is on the robot's right
    def at(lat: float, y: float, fwd: float = 0.0):
        # fwd: toward the robot
        return [cx + lat * u[0] - fwd * math.sin(a), y, cz + lat * u[1] - fwd * math.cos(a)]

    j = {
        "head": at(0.0, HEAD_Y),
        "spine_base": at(0.0, HIP_Y),
        "shoulder_left": at(SHOULDER_HALF, SHOULDER_Y),
        "shoulder_right": at(-SHOULDER_HALF, SHOULDER_Y),
        "elbow_left": at(SHOULDER_HALF + 0.04, SHOULDER_Y - 0.27),
        "elbow_right": at(-SHOULDER_HALF - 0.04, SHOULDER_Y - 0.27),
        "hand_left": at(SHOULDER_HALF + 0.05, SHOULDER_Y - 0.5, 0.05),
        "hand_right": at(-SHOULDER_HALF - 0.05, SHOULDER_Y - 0.5, 0.05),
    }
    if arms_crossed:
        j["elbow_left"] = at(SHOULDER_HALF, SHOULDER_Y - 0.25, 0.1)
        j["elbow_right"] = at(-SHOULDER_HALF, SHOULDER_Y - 0.25, 0.1)
        j["hand_left"] = at(-SHOULDER_HALF + 0.05, SHOULDER_Y - 0.22, 0.12)
        j["hand_right"] = at(SHOULDER_HALF - 0.05, SHOULDER_Y - 0.22, 0.12)
    if waving:  # right arm: elbow out at shoulder height, forearm up, hand swinging sideways
        swing = 0.15 * math.sin(2 * math.pi * 2.0 * t)
        j["elbow_right"] = at(-SHOULDER_HALF - 0.25, SHOULDER_Y + 0.02)
        j["hand_right"] = at(-SHOULDER_HALF - 0.25 + swing, SHOULDER_Y + 0.3, 0.05)
    if point_to is not None:  # left arm straight toward the target, horizontal
        sh = j["shoulder_left"]
        d = (point_to[0] - sh[0], point_to[1] - sh[2])
        n = math.hypot(*d) or 1.0
        d = (d[0] / n, d[1] / n)
        j["elbow_left"] = [sh[0] + 0.3 * d[0], SHOULDER_Y - 0.02, sh[2] + 0.3 * d[1]]
        j["hand_left"] = [sh[0] + 0.6 * d[0], SHOULDER_Y - 0.04, sh[2] + 0.6 * d[1]]
    if rng is not None and noise_m > 0:
        j = {k: [c + float(rng.normal(0, noise_m)) for c in v] for k, v in j.items()}
    return {k: tuple(v) for k, v in j.items()}


def render(state: SceneState, fps: float = 30.0, seed: int = 7, noise_m: float = 0.01) -> list[KinectFrame]:
    """Kinect frames at `fps` over the whole scenario; body ids are stable per person."""
    sc = state.scenario
    rng = np.random.default_rng(seed)
    persons = [i for i, e in enumerate(sc.entities) if e.kind == "person"]
    objects = [i for i, e in enumerate(sc.entities) if e.kind == "object"]
    xz_of = {}
    frames = []
    n = int(round(sc.duration_s * fps))
    # the point targets of each step: from the scenario's point events
    for f in range(n):
        t = f / fps
        k = min(int(math.floor(t / sc.step_s + 1e-9)), state.n_steps - 1)
        for i in range(len(sc.entities)):
            xz_of[i] = _xz(state.azimuth_deg[i, k], state.distance_m[i, k])
        bodies = []
        talkers = []
        for i in persons:
            if not state.present[i, k]:
                continue
            code = int(state.action[i, k])
            target = None
            if code == ACTION_CODES["pointing"]:
                ev = next(
                    (
                        e
                        for e in sc.events
                        if e.entity == sc.entities[i].id and e.stimulus == "point" and e.t - 1e-9 <= t < e.end
                    ),
                    None,
                )
                if ev is not None:
                    assert ev.target is not None  # a point event has one (checked when the scenario is loaded)
                    target = xz_of[state.index(ev.target)]
            joints = skeleton(
                state.azimuth_deg[i, k],
                state.distance_m[i, k],
                t=t,
                waving=code == ACTION_CODES["waving"],
                point_to=target,
                arms_crossed=code == ACTION_CODES["arms_crossed"],
                rng=rng,
                noise_m=noise_m,
            )
            bodies.append(Body(1000 + i, True, joints, "open", "open"))
            if state.talking[i, k]:
                talkers.append(i)
        audio = None
        if talkers:
            audio = Audio(math.radians(state.azimuth_deg[talkers[0], k]), 0.9)
        events = tuple(
            (sc.entities[i].id, stim)
            for (ent, stim), mask in state.stimuli.items()
            for i in objects
            if sc.entities[i].id == ent and mask[k]
        )
        frames.append(KinectFrame(round(t, 6), tuple(bodies), audio, events))
    return frames


def send(port: int, host: str = "127.0.0.1", fps: float = 30.0, scenario=None) -> None:
    """Send the rendered scenario (default: scenario 2) to udp://host:port in real time."""
    import json
    import socket
    import time
    from pathlib import Path

    from gazemimic.data.scenario import load_scenario
    from gazemimic.data.scene import scene_state

    path = scenario or Path(__file__).resolve().parents[2] / "data" / "scenarios" / "scenario2.yaml"
    packets = [json.dumps(frame_message(f)).encode() for f in render(scene_state(load_scenario(path)), fps=fps)]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        start = time.monotonic()
        for i, data in enumerate(packets):
            try:
                s.sendto(data, (host, port))
            except OSError:
                pass
            time.sleep(max(0.0, start + (i + 1) / fps - time.monotonic()))


if __name__ == "__main__":  # python tests/runtime/kinect_synth.py PORT [SCENARIO.yaml]: a stand-in Kinect bridge
    import sys

    send(int(sys.argv[1]), scenario=sys.argv[2] if len(sys.argv) > 2 else None)
