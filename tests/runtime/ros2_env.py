"""The rclpy side of the ROS 2 tests: a venv of its own (never the project's), built once and cached
under ~/.cache/gazemimic/ros2-venv-<hash> (GAZEMIMIC_CACHE overrides ~/.cache/gazemimic), the hash
over ros2_requirements.txt and the ros2_msgs/ packages, so that a change to either builds a new one.

It holds ROS 2 Kilted's rclpy from PyPI's ros-* wheels (Fast DDS) with std_msgs, geometry_msgs and
sensor_msgs, and the interface packages PyPI has no wheel for (hri_msgs, tf2_msgs, naoqi_bridge_msgs,
tests/runtime/ros2_msgs/), built with cmake and the C/C++ compiler against the rosidl wheels.

    python tests/runtime/ros2_env.py        # build (or find) it; prints its python
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

from gazemimic.artifacts import FolderLock
from gazemimic.packaging.builders import cache_dir

HERE = Path(__file__).resolve().parent
REQUIREMENTS = HERE / "ros2_requirements.txt"
MSGS = HERE / "ros2_msgs"
PACKAGES = ("hri_msgs", "tf2_msgs", "naoqi_bridge_msgs")  # in dependency order
SMOKE = (
    "import rclpy, std_msgs.msg, sensor_msgs.msg, trajectory_msgs.msg, hri_msgs.msg, tf2_msgs.msg; "
    "import naoqi_bridge_msgs.msg, diagnostic_msgs.msg, visualization_msgs.msg; "
    "rclpy.init(); n = rclpy.create_node('gazemimic_env_check'); n.destroy_node(); rclpy.shutdown(); print('ok')"
)
# where the manylinux wheels were built: their CMake exports name these include dirs
WHEEL_PY_INCLUDE = "/opt/python/cp311-cp311/include/python3.11"
WHEEL_NUMPY_INCLUDE = "/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"


class EnvError(RuntimeError):
    """The venv cannot be built here; the text says why (a skip reason)."""


def key() -> str:
    h = hashlib.sha256(REQUIREMENTS.read_bytes())
    for p in sorted(MSGS.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(MSGS)).encode() + b"\0" + p.read_bytes())
    h.update(sys.version.split()[0].encode())
    return h.hexdigest()[:16]


def _run(cmd: list[str], log: Path, env: dict | None = None, cwd: Path | None = None, timeout: float = 1200) -> None:
    with log.open("a") as f:
        f.write(f"\n$ {' '.join(cmd)}\n")
        f.flush()
        try:
            r = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, env=env, cwd=cwd, timeout=timeout)
        except subprocess.TimeoutExpired:
            raise EnvError(
                f"{cmd[0]} {cmd[1] if len(cmd) > 1 else ''} timed out after {timeout:.0f} s (log: {log})"
            ) from None
    if r.returncode != 0:
        tail = log.read_text(errors="replace")[-1500:]
        raise EnvError(f"`{' '.join(cmd[:4])} ...` failed (log: {log}):\n{tail}")


def _fix_cmake_exports(venv: Path) -> None:
    py_inc = sysconfig.get_paths()["include"]
    np_inc = subprocess.run(
        [str(venv / "bin" / "python"), "-c", "import numpy; print(numpy.get_include())"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    for f in (venv / "share").rglob("*.cmake"):
        text = f.read_text(errors="replace")
        if "/opt/python/cp311-cp311" in text:
            f.write_text(text.replace(WHEEL_NUMPY_INCLUDE, np_inc).replace(WHEEL_PY_INCLUDE, py_inc))


def build(venv: Path) -> None:
    for tool in ("cmake", "cc", "c++"):
        if not shutil.which(tool):
            raise EnvError(f"building the ROS interface packages needs {tool} (Debian: apt-get install cmake g++)")
    if not Path(sysconfig.get_paths()["include"], "Python.h").exists():
        raise EnvError("building the ROS interface packages needs Python's headers (Debian: python3.11-dev)")
    log = venv.parent / (venv.name + ".log")
    log.write_text("")
    _run([sys.executable, "-m", "venv", str(venv)], log)
    pip = [str(venv / "bin" / "python"), "-m", "pip", "--disable-pip-version-check"]
    _run([*pip, "install", "--quiet", "-r", str(REQUIREMENTS)], log)
    _fix_cmake_exports(venv)
    env = dict(os.environ, PATH=f"{venv / 'bin'}:{os.environ.get('PATH', '')}")
    for pkg in PACKAGES:
        b = venv / "build" / pkg
        shutil.rmtree(b, ignore_errors=True)
        _run(
            [
                "cmake",
                "-S",
                str(MSGS / pkg),
                "-B",
                str(b),
                f"-DCMAKE_INSTALL_PREFIX={venv}",
                f"-DCMAKE_PREFIX_PATH={venv}",
                f"-DPython3_EXECUTABLE={venv / 'bin' / 'python'}",
                "-DBUILD_TESTING=OFF",
                "-DCMAKE_BUILD_TYPE=Release",
            ],
            log,
            env,
        )
        _run(["cmake", "--build", str(b), "-j", str(min(4, os.cpu_count() or 1))], log, env)
        _run(["cmake", "--install", str(b)], log, env)
    shutil.rmtree(venv / "build", ignore_errors=True)
    _run([str(venv / "bin" / "python"), "-c", SMOKE], log, env, timeout=120)


def ensure() -> Path:
    """The venv's python, built if needed (one builder at a time, across processes)."""
    root = cache_dir()
    root.mkdir(parents=True, exist_ok=True)
    venv = root / f"ros2-venv-{key()}"
    stamp = venv / ".gazemimic-ok"
    with FolderLock(root, "ROS 2 venv build", name="ros2-venv.lock", waiting=lambda pid: None):
        if not stamp.exists():
            shutil.rmtree(venv, ignore_errors=True)
            try:
                build(venv)
            except Exception:
                shutil.rmtree(venv, ignore_errors=True)
                raise
            stamp.write_text(key() + "\n")
    return venv / "bin" / "python"


if __name__ == "__main__":
    try:
        print(ensure())
    except EnvError as exc:
        print(exc, file=sys.stderr)
        sys.exit(1)
