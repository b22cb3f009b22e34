"""A backlog of Kinect datagrams (a flood, then silence; #12 case 3): each step empties the socket and
acts on the newest frame, so the perception's age and the silence hold count from the last packet.

No wall-clock assertions: the loop time `t` is passed in, and the wall-time budget of a step is lifted
(the cap on datagrams read per step still holds) so that a loaded machine cannot cut a drain short."""

from __future__ import annotations

import json
import socket
import time

import pytest
from kinect_synth import frame_message, skeleton
from rt_helpers import SCENARIO2, read_log

from gazemimic.config import RuntimeParams
from gazemimic.data.scenario import load_scenario
from gazemimic.runtime import perception
from gazemimic.runtime.app import build_loop, run_loop
from gazemimic.runtime.messages import Body, KinectFrame
from gazemimic.runtime.perception import UdpSource

FLOOD = 2000
CAP = 16  # runtime.udp_max_per_step here: far below the backlog whatever the kernel's buffer holds
SETTLE_S = 0.2  # loopback delivery can trail sendto on a loaded machine


@pytest.fixture(autouse=True)
def no_wall_budget(monkeypatch):
    monkeypatch.setattr(perception, "DRAIN_BUDGET_S", 60.0)


def message(t: float, az: float | None = None) -> bytes:
    """A v1 datagram: nobody in view, or one person at azimuth `az`. Empty frames are small, so that the
    socket buffer holds a long backlog of them."""
    bodies = () if az is None else (Body(7, True, skeleton(az, 2.0), "open", "open"),)
    return json.dumps(frame_message(KinectFrame(t, bodies))).encode()


def flood(addr, t0: float, sock: socket.socket | None = None) -> float:
    """FLOOD datagrams spanning 1 s of the bridge's clock from t0, the last with a person at +20 deg, from
    `sock` (the bridge's own: a backlog) or a socket of their own; returns the last one's t."""
    own = sock is None
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM) if sock is None else sock
    try:
        for i in range(FLOOD):
            s.sendto(message(t0 + i / FLOOD, 20.0 if i == FLOOD - 1 else None), addr)
    finally:
        if own:
            s.close()
    time.sleep(SETTLE_S)
    return t0 + (FLOOD - 1) / FLOOD


def queued(sock: socket.socket) -> bool:
    try:
        sock.recv(1, socket.MSG_PEEK)
    except BlockingIOError:
        return False
    return True


def person(features) -> tuple[bool, float]:
    """(present, azimuth deg) of the first person slot (scenario 2's w1)."""
    return features[0] == 1.0, float(features[1]) * 90


def test_a_flood_is_drained_in_one_step_and_the_newest_frame_acted_on():
    src = UdpSource("127.0.0.1", 0, load_scenario(SCENARIO2), RuntimeParams(udp_max_per_step=CAP))
    try:
        last_t = flood(src.address, 100.0)
        src.poll(0.0)
        assert src.last_update == 0.0
        assert not queued(src.sock), "the whole backlog is read in the step it is found"
        assert src.rules.t == pytest.approx(last_t), "the rules have seen the newest frame"
        present, az = person(src.features())
        assert present and az == pytest.approx(20.0, abs=1.0)
        st = src.stats()
        assert st["valid"] == CAP and st["invalid"] == 0, st
        assert st["stale"] > FLOOD / 10, st  # the rest of the backlog: read, not parsed, counted apart
        counts = (st["valid"], st["stale"])
        for k in range(1, 16):  # silence: nothing new, so perception ages from the step of the last packet
            src.poll(k * 0.1)
            assert src.last_update == 0.0
            assert (src.stats()["valid"], src.stats()["stale"]) == counts
    finally:
        src.close()


def test_a_bridge_at_30_hz_has_every_frame_applied():
    """3 frames a step, as from a Kinect at 30 Hz: all reach the rules, in order; nothing is stale."""
    src = UdpSource("127.0.0.1", 0, load_scenario(SCENARIO2), RuntimeParams(udp_max_per_step=CAP))
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for k in range(10):
                for j in range(3):
                    s.sendto(message(k * 0.1 + j / 30, -30.0), src.address)
                time.sleep(SETTLE_S / 4)
                src.poll(k * 0.1)
                assert src.last_update == k * 0.1 and src.rules.t == pytest.approx(k * 0.1 + 2 / 30)
        st = src.stats()
        assert (st["valid"], st["invalid"], st["stale"], st["rules_frames"]) == (30, 0, 0, 30), st
        present, az = person(src.features())
        assert present and az == pytest.approx(-30.0, abs=1.0)
    finally:
        src.close()


class Bridge:
    """The UDP listener fed by a bridge: one frame a step (a person at -30 deg) until FLOOD_AT, then a
    flood at FLOOD_AT, then silence."""

    FLOOD_AT = 30  # step

    def __init__(self, src: UdpSource):
        self.src = src
        self.sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.name, self.finished = src.name, False

    def poll(self, t: float) -> None:
        k = round(t / 0.1)
        if k < self.FLOOD_AT:
            self.sender.sendto(message(t, -30.0), self.src.address)
            time.sleep(SETTLE_S / 4)
        elif k == self.FLOOD_AT:
            flood(self.src.address, t, self.sender)  # the bridge's backlog, from the bridge
        self.src.poll(t)

    @property
    def last_update(self):
        return self.src.last_update

    def features(self):
        return self.src.features()

    def stats(self) -> dict:
        return self.src.stats()

    def close(self) -> None:
        self.sender.close()
        self.src.close()


def test_after_a_flood_the_head_holds_a_silence_timeout_after_the_last_packet(salience_model, tmp_path):
    p = RuntimeParams(udp_max_per_step=CAP)
    loop = build_loop(
        salience_model,
        "udp://127.0.0.1:0",
        "sim",
        p,
        duration_s=5.0,
        log_path=tmp_path / "run.jsonl",
        status_path=tmp_path / "status.json",
    )
    loop.perception = Bridge(loop.perception)
    run_loop(loop, paced=False)
    recs = read_log(tmp_path / "run.jsonl")
    assert [r["step"] for r in recs] == list(range(50))
    k0 = Bridge.FLOOD_AT
    # one frame a step: fresh at every step, the window fills, the model decides
    assert all(r["perception_age_s"] == 0.0 for r in recs[: k0 + 1])
    assert recs[k0 - 1]["state"] == "model" and recs[k0]["state"] == "model"
    # the flood's step acts on its newest frame (a person at +20 deg), not on the first of the backlog
    present, az = person(recs[k0]["features"])
    assert present and az == pytest.approx(20.0, abs=1.0)
    # then silence: the age is the time since the last packet's step, and the head holds once it passes
    # the silence timeout (within one step), not after the backlog has been worked through
    for r in recs[k0 + 1 :]:
        assert r["perception_age_s"] == pytest.approx(r["t"] - recs[k0]["t"], abs=1e-3), r
    hold = [r for r in recs if r["state"] == "hold"]
    assert hold, [r["state"] for r in recs]
    due = recs[k0]["t"] + p.silence_timeout_s
    assert due - 1e-6 <= hold[0]["t"] <= due + 0.1 + 1e-6
    assert all(r["state"] == "model" for r in recs[k0:] if r["t"] < hold[0]["t"])
    st = json.loads((tmp_path / "status.json").read_text())["perception"]
    assert st["invalid"] == 0 and st["stale"] > FLOOD / 10, st
