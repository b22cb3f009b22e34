"""The ROS 2 variant of the runtime image for real: `gazemimic package --extras runtime,ros2` (the
`packaged_ros2` fixture, on the base the default image was built on), run with no network: Cyclone
DDS imports, `gazemimic robot --perception ros2: --robot sim` runs, and a Cyclone peer inside the same
container (tests/runtime/ros2_peer.py over loopback) gets the head commands. The default image has no
Cyclone DDS at all, and says what to install when asked for ros2:."""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
from pathlib import Path

import pytest

from gazemimic.packaging.builders import oci_archive_info

pytestmark = pytest.mark.image  # on the worker of the packaged images (tests/conftest.py ONE_WORKER)

REPO_ROOT = Path(__file__).resolve().parents[2]
RUNTIME_TESTS = REPO_ROOT / "tests" / "runtime"
MODEL_IN_IMAGE = "/opt/gazemimic/model/model.onnx"
MAX_IMAGE_MB = 400
# as in tests/runtime/test_ros2.py: two people 2 m ahead in the camera frame, anna 30 deg left, ben 30 deg right
BODIES = {"anna": [1.73, 1.0, -0.3], "ben": [1.73, -1.0, -0.3]}
RIGHT_BIN = 25.5  # the test model's class centre (viewer's frame, + = right) for ben


def _run(argv, timeout=120) -> subprocess.CompletedProcess:
    return subprocess.run(argv, capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)


def _out_dir(tmp_path: Path) -> Path:
    out = tmp_path / "out"
    out.mkdir()
    os.chmod(out, 0o777)  # the image's user (10001) writes there
    return out


def test_variant_tag_label_archive_beside_the_default(packaged, packaged_ros2):
    info, default = packaged_ros2, packaged
    assert info["tag"] == default["tag"] + "-ros2" and info["tag"].endswith(f":{info['version']}-scenario2-ros2")
    assert info["extras"] == "runtime,ros2" and default["extras"] == "runtime"
    assert info["labels"]["io.gazemimic.extras"] == "runtime,ros2"
    assert default["labels"]["io.gazemimic.extras"] == "runtime"
    on_disk = json.loads((info["_out"] / "image.json").read_text())
    assert on_disk["extras"] == "runtime,ros2" and on_disk["tag"] == info["tag"]
    archive = info["_out"] / "scenario2-ros2.oci.tar"
    assert info["archive"] == str(archive) and not (info["_out"] / "scenario2.oci.tar").exists()
    layout = oci_archive_info(archive)
    assert layout["oci"] and layout["manifest_digest"] == info["digest"]
    assert layout["labels"]["io.gazemimic.extras"] == "runtime,ros2"
    assert info["model_sha256"] == default["model_sha256"] and info["base_image"] == default["base_image"]
    assert info["size_mb"] < MAX_IMAGE_MB, f"image is {info['size_mb']} MB"
    # the default image is still there, untouched by the variant's build (and its prune)
    runner = info["_runner"]
    still = runner.parse_inspect(_run(runner.inspect_cmd(default["tag"])).stdout)
    assert still["id"] == default["image_id"] and still["labels"]["io.gazemimic.extras"] == "runtime"
    print(
        f"\nimage {info['tag']}: {info['size_mb']} MB (default {default['size_mb']} MB), "
        f"build {info['build_seconds']:.0f} s, package {info['_seconds']:.0f} s (default: build "
        f"{default['build_seconds']:.0f} s, package {default['_seconds']:.0f} s; {info['builder']}, "
        f"base {info['base_image']})"
    )


def test_cyclonedds_in_the_variant_only(packaged, packaged_ros2):
    runner = packaged_ros2["_runner"]
    proc = _run(
        runner.run_cmd(
            packaged_ros2["tag"],
            ["-c", "import cyclonedds, cyclonedds.domain; print('ok')"],
            network="none",
            entrypoint="python",
        )
    )
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stdout + proc.stderr[-2000:]
    code = (
        "import importlib.util as u, json; print(json.dumps({m: bool(u.find_spec(m)) for m in "
        "('cyclonedds', 'onnxruntime', 'qi', 'torch', 'mlflow', 'pip')}))"
    )
    seen = {}
    for name, info in (("default", packaged), ("ros2", packaged_ros2)):
        proc = _run(runner.run_cmd(info["tag"], ["-c", code], network="none", entrypoint="python"))
        assert proc.returncode == 0, proc.stderr[-2000:]
        seen[name] = json.loads(proc.stdout.strip().splitlines()[-1])
    assert seen["default"] == {
        "cyclonedds": False,
        "onnxruntime": True,
        "qi": True,
        "torch": False,
        "mlflow": False,
        "pip": False,
    }
    assert seen["ros2"] == {**seen["default"], "cyclonedds": True}


def test_the_default_image_names_the_variant_for_ros2(packaged):
    proc = _run(
        packaged["_runner"].run_cmd(
            packaged["tag"], ["--perception", "ros2:", "--robot", "sim", "--duration", "2"], network="none"
        ),
        timeout=60,
    )
    text = proc.stdout + proc.stderr
    assert proc.returncode == 2, text[-3000:]
    assert "--perception ros2: needs Cyclone DDS" in text and "gazemimic[ros2]" in text


def test_ros2_perception_on_the_sim_robot_without_network(packaged_ros2, tmp_path):
    out = _out_dir(tmp_path)
    argv = packaged_ros2["_runner"].run_cmd(
        packaged_ros2["tag"],
        [
            "--model",
            MODEL_IN_IMAGE,
            "--perception",
            "ros2:",
            "--robot",
            "sim",
            "--duration",
            "2",
            "--log",
            "/out/run.jsonl",
            "--status-file",
            "/out/status.json",
        ],
        network="none",
        volumes=[f"{out}:/out"],
    )
    proc = _run(argv, timeout=120)
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0, text[-3000:]
    assert "joined ROS 2 domain 0 (Cyclone DDS)" in text
    assert f"robot loop: ros2: -> sim at 10 Hz (x1), model {MODEL_IN_IMAGE}" in text
    assert "robot loop done: 20 steps" in text and "stopped by duration" in text
    records = [json.loads(line) for line in (out / "run.jsonl").read_text().splitlines() if line.strip()]
    assert [r["step"] for r in records] == list(range(20))
    status = json.loads((out / "status.json").read_text())
    assert status["stopped"] and status["robot"] == "sim"
    perception = status["perception"]  # Ros2Source.stats(): nobody published, so nobody tracked
    assert perception["tracked"] == 0 and perception["persons"] == 0 and perception["voice_bodies"] == {}


def test_a_cyclone_peer_in_the_container_gets_the_head_commands(packaged_ros2, tmp_path):
    """tests/runtime/ros2_run.py inside the variant: the Cyclone peer publishes two bodies and ben's voice
    over loopback (--network none), `gazemimic robot --perception ros2: --robot ros2:` turns toward ben,
    and the peer receives the HeadYaw commands on /joint_angles, the last one ahead."""
    out = _out_dir(tmp_path)
    scripts = tmp_path / "t"
    scripts.mkdir()
    for name in ("ros2_run.py", "ros2_peer.py"):
        shutil.copy2(RUNTIME_TESTS / name, scripts / name)
    # ben speaks all along; the robot starts a second or two after the peer and stops before it does
    script = {
        "duration_s": 11,
        "rate_hz": 10,
        "robot": "joint_angles",
        "topic": "/joint_angles",
        "bodies": BODIES,
        "speaking": [[1.0, 11.0, "ben"]],
    }
    (out / "cfg.json").write_text(
        json.dumps(
            {
                "out_dir": "/out",
                "model": MODEL_IN_IMAGE,
                "backend": "cyclone",
                "peer_python": "python",
                "script": script,
                "perception": "ros2:",
                "robot": "ros2:",
                "robot_duration_s": 8,
                "domain": 17,
            }
        )
    )
    argv = packaged_ros2["_runner"].run_cmd(
        packaged_ros2["tag"],
        ["/t/ros2_run.py", "/out/cfg.json"],
        network="none",
        entrypoint="python",
        volumes=[f"{out}:/out", f"{scripts}:/t:ro"],
    )
    proc = _run(argv, timeout=150)
    robot_out = (out / "robot.out").read_text() if (out / "robot.out").exists() else ""
    peer_err = (out / "peer.err").read_text() if (out / "peer.err").exists() else ""
    diagnosis = f"{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}\nrobot:\n{robot_out[-3000:]}\npeer:\n{peer_err[-2000:]}"
    assert proc.returncode == 0, diagnosis
    assert json.loads((out / "rcs.json").read_text()) == {"robot": 0, "peer": 0}, diagnosis
    peer = json.loads((out / "peer.json").read_text())
    log = [json.loads(line) for line in (out / "run.jsonl").read_text().splitlines() if line.strip()]
    status = json.loads((out / "status.json").read_text())
    assert status["perception"]["tracked"] == 2, status
    sent = [m[3][0] for m in peer["received"] if m[1] == "JointAnglesWithSpeed" and m[2] == ["HeadYaw"]]
    assert len(sent) >= 0.8 * len(log), f"{len(sent)} head commands for {len(log)} steps\n{diagnosis}"
    assert sent[-1] == 0.0, "the head goes back ahead on exit"
    assert statistics.median(r["yaw_deg"] for r in log if 5.0 <= r["t"] < 7.5) == pytest.approx(RIGHT_BIN, abs=1.0)
    assert min(sent) < -0.3, "the robot got the turn toward ben (HeadYaw + = left)"
    print(f"\nin-container Cyclone peer: {len(sent)} HeadYaw for {len(log)} steps, min {min(sent):.3f} rad")
