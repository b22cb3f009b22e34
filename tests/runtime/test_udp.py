"""The Kinect listener end to end: valid frames reach the model; a flood of malformed datagrams
(fuzzed with hypothesis) is counted and dropped, and every step of the loop still runs."""

from __future__ import annotations

import json
import socket
import threading
import time

from fuzz import malformed_packets
from hypothesis import HealthCheck, given, settings
from kinect_synth import frame_message, render
from rt_helpers import SCENARIO2, free_port, read_log, robot_cmd, start_robot, wait_for

from gazemimic.data.scenario import load_scenario
from gazemimic.data.scene import scene_state

CALM_S = 2.5  # valid frames only, then the flood


def fuzzed_packets(n: int = 300) -> list[bytes]:
    """Malformed datagrams of every kind, drawn by hypothesis before the run (so that the flood's pace
    does not depend on how fast examples are generated)."""
    packets: list[bytes] = []

    @settings(max_examples=n, deadline=None, database=None, suppress_health_check=list(HealthCheck))
    @given(malformed_packets)
    def collect(packet):
        packets.append(packet)

    collect()
    return packets


def test_a_malformed_flood_is_counted_and_dropped_and_every_step_still_runs(salience_model, tmp_path):
    packets = fuzzed_packets()
    frames = [json.dumps(frame_message(f)).encode() for f in render(scene_state(load_scenario(SCENARIO2)))]
    port = free_port(socket.SOCK_DGRAM)
    log, status = tmp_path / "run.jsonl", tmp_path / "status.json"
    proc = start_robot(
        robot_cmd(
            salience_model,
            f"udp://127.0.0.1:{port}",
            "sim",
            "--duration",
            "6",
            "--log",
            str(log),
            "--status-file",
            str(status),
        ),
        tmp_path,
    )
    assert wait_for(status.exists, 20), proc.communicate(timeout=5)[0][-3000:]
    addr = ("127.0.0.1", port)
    stop = threading.Event()

    # the bridge's socket sends its frames and, from CALM_S on, the malformed flood: a broken bridge (a
    # stranger's datagrams are dropped unread, tests/runtime/test_udp_senders.py)
    bridge_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def send_valid():  # the bridge: one frame per 1/30 s, the scenario from its start
        start = time.monotonic()
        for i, data in enumerate(frames):
            if stop.is_set():
                return
            bridge_sock.sendto(data, addr)
            time.sleep(max(0.0, start + (i + 1) / 30 - time.monotonic()))

    bridge = threading.Thread(target=send_valid, daemon=True)
    bridge.start()
    time.sleep(CALM_S)

    flood = bridge_sock
    t_flood = time.time()
    sent = 0
    while proc.poll() is None:  # bursts of 300 every 2 ms, until the loop's 6 s are over
        for p in packets:
            try:
                flood.sendto(p, addr)
            except OSError:  # ECONNREFUSED once the listener is gone
                break
            sent += 1
        time.sleep(0.002)
    stop.set()
    bridge.join(timeout=30)
    bridge_sock.close()
    out, _ = proc.communicate(timeout=20)
    assert proc.returncode == 0, out[-3000:]

    records = read_log(log)
    assert [r["step"] for r in records] == list(range(60)), "every step ran"
    assert records[-1]["skipped"] == 0
    flooded = [r for r in records if r["wall"] >= t_flood]
    assert len(flooded) >= 25

    final = json.loads(status.read_text())["perception"]
    assert final["invalid"] >= 1000, final
    assert final["valid"] >= 30, final
    assert final["foreign"] == 0, final  # the flood came from the bridge's own socket: it is the bridge's
    print(
        f"\nflood: {sent} malformed datagrams sent, {final['invalid']} counted invalid and dropped, "
        f"{final['valid']} valid frames used; reasons: "
        f"{dict(sorted(final['reasons'].items(), key=lambda kv: -kv[1])[:6])}"
    )
    assert "invalid Kinect message" in out  # the rate-limited log line
    assert out.count("invalid Kinect message") <= 3

    # before the flood: the bridge's frames became features (w1 and m1 in the first two person slots,
    # left to right: w1 at -30 deg takes slot w1, m1 at +10 deg slot w2)
    calm = [r for r in records if r["wall"] < t_flood and r["features"] is not None]
    assert calm and calm[-1]["state"] == "filling"
    f = calm[-1]["features"]
    assert (f[0], f[4], f[8], f[12]) == (1.0, 1.0, 0.0, 0.0)
    assert abs(f[1] * 90 - -30) < 3 and abs(f[5] * 90 - 10) < 3
