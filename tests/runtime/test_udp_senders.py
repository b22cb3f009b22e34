"""The Kinect listener takes one sender (#27 case 4): the first bridge whose frame is valid, or those of
`runtime.udp_allow_from`. A stranger's body or a second clock never reaches the rules; its datagrams are
counted per sender in the status and warned about once; a bridge that restarts (a new port) is taken
again once the old sender has been silent for `silence_timeout_s` of loop time.

Loopback datagrams are queued by the time sendto returns, and the loop time is passed in: nothing here
sleeps or reads the machine's clock."""

from __future__ import annotations

import json
import logging
import socket

import numpy as np
import pytest
from pydantic import ValidationError
from rt_helpers import SCENARIO2
from test_udp_flood import message, person

from gazemimic.config import RuntimeParams
from gazemimic.data.scenario import ACTION_CODES, load_scenario
from gazemimic.runtime.perception import UdpSource


def sender(host: str = "127.0.0.1") -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((host, 0))
    return s


@pytest.fixture
def listener():
    made = []

    def make(**params) -> UdpSource:
        src = UdpSource("127.0.0.1", 0, load_scenario(SCENARIO2), RuntimeParams(**params))
        made.append(src)
        return src

    yield make
    for src in made:
        src.close()


def name(sock: socket.socket) -> str:
    host, port = sock.getsockname()
    return f"{host}:{port}"


def test_a_strangers_body_never_takes_a_slot_and_is_counted_per_sender(listener, caplog):
    """The bridge shows one person at +20 deg; a stranger on another address, and one on the bridge's host
    but another port, show one at -51 deg after it. The features are the bridge's at every step."""
    src = listener()
    bridge, stranger, neighbour = sender(), sender("127.0.0.2"), sender()
    try:
        with caplog.at_level(logging.INFO, logger="gazemimic.perception"):
            for k in range(20):
                t = k * 0.1
                bridge.sendto(message(100.0 + t, 20.0), src.address)
                stranger.sendto(message(100.0 + t + 0.01, -51.0), src.address)
                neighbour.sendto(message(100.0 + t + 0.02, -51.0), src.address)
                src.poll(t)
                present, az = person(src.features())
                assert present and az == pytest.approx(20.0, abs=1.0), (k, az)
        st = src.stats()
        assert st["sender"] == name(bridge) and st["valid"] == 20
        # the first step's strangers came in the same step as the bridge's first frame: dropped after it
        assert st["foreign"] == 40 and st["foreign_senders"] == {name(stranger): 20, name(neighbour): 20}, st
        warned = [r.getMessage() for r in caplog.records if "dropping Kinect datagrams" in r.getMessage()]
        assert len(warned) == 2 and any(name(stranger) in w for w in warned), warned
        assert src.rules.counts["resets"] == 0
    finally:
        for s in (bridge, stranger, neighbour):
            s.close()


def test_a_second_clock_does_not_reset_the_rules(listener):
    """Empty frames with t = 0 every 0.5 s from a second sender: no reset, and a person who has stood at the
    edge of the view (40 deg) for 6 s is no longer `entering` (that lasts runtime.entering_s, 3 s)."""
    src = listener()
    bridge, clock = sender(), sender()
    try:
        for k in range(60):
            t = k * 0.1
            bridge.sendto(message(100.0 + t, 40.0), src.address)
            if k % 5 == 0:
                clock.sendto(message(0.0), src.address)
            src.poll(t)
            src.features()
        assert src.rules.counts["resets"] == 0 and src.rules.counts["out_of_order"] == 0
        assert src.stats()["foreign_senders"] == {name(clock): 12}
        step = src.rules.step()
        assert step is not None and step.present.sum() >= 1
        there = step.present.astype(bool) & (np.abs(step.azimuth_deg - 40.0) < 2.0)
        assert there.sum() == 1 and step.action[there][0] != ACTION_CODES["entering"], step
    finally:
        bridge.close()
        clock.close()


def test_a_bridge_that_restarts_on_another_port_is_taken_after_the_silence_timeout(listener, caplog):
    p = RuntimeParams()
    src = listener()
    first, restarted = sender(), sender()
    try:
        for k in range(10):
            first.sendto(message(100.0 + k * 0.1, 20.0), src.address)
            src.poll(k * 0.1)
        assert src.stats()["sender"] == name(first)
        # the bridge is restarted: its new port sends from loop time 1.0; the old sender's last frame was at 0.9
        taken_at = None
        with caplog.at_level(logging.WARNING, logger="gazemimic.perception"):
            for k in range(10, 40):
                t = k * 0.1
                restarted.sendto(message(200.0 + t, -30.0), src.address)
                src.poll(t)
                if taken_at is None and src.stats()["sender"] == name(restarted):
                    taken_at = t
        assert taken_at is not None, src.stats()
        assert 0.9 + p.silence_timeout_s < taken_at <= 0.9 + p.silence_timeout_s + 0.1 + 1e-9
        present, az = person(src.features())
        assert present and az == pytest.approx(-30.0, abs=1.0)
        assert any("silent for" in r.getMessage() and name(first) in r.getMessage() for r in caplog.records)
        assert src.stats()["foreign_senders"] == {name(restarted): round((taken_at - 1.0) / 0.1)}
    finally:
        first.close()
        restarted.close()


def test_allow_from_names_the_bridges_whose_frames_are_read(listener):
    src = listener(udp_allow_from=["127.0.0.2"])
    other, allowed = sender(), sender("127.0.0.2")
    try:
        for k in range(5):
            other.sendto(message(100.0 + k * 0.1, -51.0), src.address)  # first, but not allowed
            allowed.sendto(message(100.0 + k * 0.1, 20.0), src.address)
            src.poll(k * 0.1)
            present, az = person(src.features())
            assert present and az == pytest.approx(20.0, abs=1.0)
        st = src.stats()
        assert st["sender"] == name(allowed) and st["foreign_senders"] == {name(other): 5}
    finally:
        other.close()
        allowed.close()


@pytest.mark.parametrize("bad", ["robot-pc", "127.0.0.256", "", "10.0.0.1:5005"])
def test_allow_from_takes_ip_addresses_only(bad):
    with pytest.raises(ValidationError, match="not an IP address"):
        RuntimeParams(udp_allow_from=[bad])
    assert RuntimeParams(udp_allow_from=["192.168.1.20", "::1"]).udp_allow_from == ["192.168.1.20", "::1"]


# --- one absurd frame (#27 case 3) ------------------------------------------------------------------------


def test_one_absurd_frame_never_reaches_the_features(listener):
    """5 s of a steady body at +20 deg, then one frame with every joint at 1e308, one stamped t = 1e308 and
    one an hour ahead of the sender's clock: each is counted invalid, and the person stays at +20 deg,
    not walking, with no reset of the rules."""
    src = listener()
    bridge = sender()
    absurd = json.loads(message(105.0, 20.0))
    for joint in absurd["bodies"][0]["joints"]:
        absurd["bodies"][0]["joints"][joint] = [1e308, 1e308, 1e308]
    try:
        for k in range(50):
            bridge.sendto(message(100.0 + k * 0.1, 20.0), src.address)
            src.poll(k * 0.1)
        before = src.features().copy()
        for k, data in enumerate(
            [json.dumps(absurd).encode(), message(1e308, 20.0), message(100.0 + 3600.0, -51.0)], start=50
        ):
            bridge.sendto(data, src.address)
            src.poll(k * 0.1)
            assert list(src.features()) == list(before), k
        for k in range(53, 60):
            bridge.sendto(message(100.0 + k * 0.1, 20.0), src.address)
            src.poll(k * 0.1)
        present, az = person(src.features())
        assert present and az == pytest.approx(20.0, abs=1.0)
        step = src.rules.step()
        assert step is not None and not step.moving.any()
        st = src.stats()
        assert st["invalid"] == 3 and st["reasons"] == {"bodies[0].joints.head": 1, "t": 2}, st
        assert src.rules.counts["resets"] == 0
    finally:
        bridge.close()


def test_a_clock_that_really_stepped_ahead_is_taken_after_the_silence_timeout(listener, caplog):
    p = RuntimeParams()
    src = listener()
    bridge = sender()
    try:
        for k in range(10):
            bridge.sendto(message(100.0 + k * 0.1, 20.0), src.address)
            src.poll(k * 0.1)
        with caplog.at_level(logging.WARNING, logger="gazemimic.perception"):
            for k in range(10, 40):  # NTP stepped the bridge's clock 60 s ahead at loop time 1.0
                bridge.sendto(message(160.0 + k * 0.1, -30.0), src.address)
                src.poll(k * 0.1)
        refused = src.stats()["reasons"].get("t", 0)
        assert refused == round(p.silence_timeout_s / 0.1), src.stats()
        present, az = person(src.features())
        assert present and az == pytest.approx(-30.0, abs=1.0)
        assert any("silent for" in r.getMessage() for r in caplog.records)
    finally:
        bridge.close()
