"""src/gazemimic_ros, the ROS 2 package a colcon workspace builds (package.xml, setup.py, the launch
file, the parameters file, the executable): each agrees with the node it starts. `ros2 launch` itself
needs launch_ros, which only a ROS installation has (PyPI has no wheel of it): the launch file is
checked for what it names, and the node it starts is run for real by tests/runtime/test_ros2.py."""

from __future__ import annotations

import ast
import sys
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]
PKG = ROOT / "src" / "gazemimic_ros"
sys.path.insert(0, str(PKG))

from gazemimic_ros.main import robot_argv  # noqa: E402

from gazemimic.runtime.ros2.spec import (  # noqa: E402
    PerceptionSpec,
    RobotSpec,
    perception_items,
    robot_items,
    with_items,
)


def test_package_xml_names_what_the_node_imports():
    """format 3, ament_python, the project's version, and an exec_depend for every message package the
    node's transport imports (runtime/ros2/node.py), rclpy, lifecycle and launch."""
    tree = ET.parse(PKG / "package.xml").getroot()
    assert tree.get("format") == "3" and tree.findtext("name") == "gazemimic_ros"
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert tree.findtext("version") == version
    assert tree.find("export/build_type").text == "ament_python"
    depends = {e.text for e in tree.findall("exec_depend")}
    source = ast.parse((ROOT / "src/gazemimic/runtime/ros2/node.py").read_text())
    tables = [n.value for n in ast.walk(source) if isinstance(n, ast.Assign) and isinstance(n.value, ast.Tuple)]
    packages = {
        pair.elts[0].value
        for table in tables
        for pair in table.elts
        if isinstance(pair, ast.Tuple) and pair.elts and isinstance(pair.elts[0], ast.Constant)
        and str(pair.elts[0].value).endswith(("_msgs", "_interfaces"))
    }  # fmt: skip
    assert {"hri_msgs", "tf2_msgs", "naoqi_bridge_msgs", "builtin_interfaces"} <= packages
    missing = packages - depends - {"builtin_interfaces"}  # builtin_interfaces comes with rclpy
    assert not missing, f"package.xml lacks exec_depend {sorted(missing)}"
    assert {"rclpy", "lifecycle_msgs", "launch_ros"} <= depends


def test_parameters_file_holds_exactly_the_node_parameters_and_their_defaults():
    """config/gazemimic.yaml: the node's parameters, no more, no fewer (a typo there would be a
    parameter the node never reads), each value the spec's default and accepted by its checks."""
    doc = yaml.safe_load((PKG / "config" / "gazemimic.yaml").read_text())
    params = doc["gazemimic"]["ros__parameters"]
    assert params.pop("autostart") is True
    assert set(params) == {"perception", "robot"}
    assert set(params["perception"]) == set(perception_items(PerceptionSpec()))
    assert set(params["robot"]) == set(robot_items(RobotSpec()))
    text = {k: str(v) for k, v in params["perception"].items()}
    assert with_items(PerceptionSpec(), text) == PerceptionSpec()
    text = {k: str(v) for k, v in params["robot"].items()}
    assert with_items(RobotSpec(), text) == RobotSpec()


def test_launch_file_starts_the_packaged_executable_as_a_lifecycle_node():
    setup = ast.parse((PKG / "setup.py").read_text())
    fstrings = [ast.unparse(n) for n in ast.walk(setup) if isinstance(n, ast.JoinedStr)]
    scripts = [f for f in fstrings if "main:main" in f]
    assert scripts and "gazemimic_node = " in scripts[0]
    launch = (PKG / "launch" / "gazemimic.launch.py").read_text()
    tree = ast.parse(launch)
    calls = {ast.unparse(n.func): n for n in ast.walk(tree) if isinstance(n, ast.Call)}
    node = calls["LifecycleNode"]
    kw = {k.arg: ast.unparse(k.value) for k in node.keywords}
    assert kw["package"] == "'gazemimic_ros'" and kw["executable"] == "'gazemimic_node'" and kw["name"] == "'gazemimic'"
    assert "params_file" in kw["parameters"] and "model" in kw["arguments"]
    assert "def generate_launch_description" in launch
    installed = ast.unparse(setup)
    assert "'launch'" in installed or "/launch" in installed
    assert (PKG / "resource" / "gazemimic_ros").exists(), "the ament index marker"


def test_executable_defaults_to_one_rclpy_node_and_keeps_ros_args_last():
    assert robot_argv(["--model", "m.onnx"]) == [
        "robot",
        "--model",
        "m.onnx",
        "--perception",
        "ros2:transport=rclpy",
        "--robot",
        "ros2:transport=rclpy",
    ]
    argv = ["--model", "m.onnx", "--robot=ros2:transport=rclpy,type=joint_trajectory", "--ros-args", "-p", "a:=1"]
    assert robot_argv(argv) == [
        "robot",
        "--model",
        "m.onnx",
        "--robot=ros2:transport=rclpy,type=joint_trajectory",
        "--perception",
        "ros2:transport=rclpy",
        "--ros-args",
        "-p",
        "a:=1",
    ]


def test_the_project_wheel_leaves_the_ros_package_to_colcon():
    """pyproject's package discovery takes gazemimic only: the ROS package is not installed twice."""
    from setuptools import find_namespace_packages

    conf = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]["find"]
    found = find_namespace_packages(where=str(ROOT / "src"), include=conf["include"])
    assert "gazemimic" in found and "gazemimic.runtime.ros2" in found
    assert not [p for p in found if p.startswith("gazemimic_ros")]
