"""The runtime stays free of the training stack: every gazemimic.runtime module and the
`gazemimic robot` path (sim and nao://) run in a fresh interpreter without torch, Lightning, MLflow
or pandas ever being imported, nor Cyclone DDS or rclpy, which only a ros2: spec imports (the ros2
extra or a ROS installation; tests/runtime/test_ros2.py checks that path for the training stack)."""

from __future__ import annotations

import json
import subprocess
import sys

from rt_helpers import SCENARIO2

HEAVY = ("torch", "lightning", "pytorch_lightning", "mlflow", "pandas", "sklearn", "matplotlib")
ROS2_ONLY = ("cyclonedds", "rclpy")

CODE = r"""
import importlib, json, pkgutil, sys
import gazemimic.runtime as rt
mods = sorted(m.name for m in pkgutil.iter_modules(rt.__path__, "gazemimic.runtime."))
for m in mods:
    importlib.import_module(m)
from gazemimic.cli import main
rcs = [main(["robot", "--model", sys.argv[1], "--perception", "replay:" + sys.argv[2], "--robot", robot,
             "--duration", "0.5", "--speed", "20"]) for robot in ("sim", "nao://127.0.0.1:1")]
print(json.dumps({"mods": mods, "rcs": rcs, "loaded": [m for m in sys.modules if m.split(".")[0] in HEAVY],
                  "dds": [m for m in sys.modules if m.split(".")[0] in ROS2_ONLY]}))
"""


def test_runtime_and_robot_command_never_import_the_training_stack(salience_model, tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            f"HEAVY = {HEAVY!r}\nROS2_ONLY = {ROS2_ONLY!r}\n" + CODE,
            str(salience_model),
            str(SCENARIO2),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert {
        "gazemimic.runtime.loop",
        "gazemimic.runtime.rules",
        "gazemimic.runtime.robots",
        "gazemimic.runtime.perception",
    } <= set(result["mods"])
    assert result["rcs"] == [0, 1]  # sim runs; a NAO that is never reached is a failure (issue #27, 5)
    assert result["loaded"] == [], f"the runtime imported {result['loaded']}"
    assert "gazemimic.runtime.ros2" in result["mods"]
    assert result["dds"] == [], f"the plain runtime imported {result['dds'][:5]} (only ros2: may)"
