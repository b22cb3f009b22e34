"""`ros2 launch gazemimic_ros gazemimic.launch.py model:=/path/model.onnx`: the gazemimic lifecycle node
(perception from ROS4HRI, head commands out), with its parameters file, beside a ROS4HRI pipeline.

Arguments: model (required: model.onnx, its model.json beside it), params_file (default: this package's
config/gazemimic.yaml), namespace, log (a JSON-lines step log, default none), and person_manager:=true to
start ROS4HRI's hri_person_manager beside it (the voice-to-body pairing the node reads from
/humans/persons), for a stack that does not run it already. The node configures and activates itself
(autostart); `ros2 lifecycle set /gazemimic deactivate` stops the head commands.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode, Node


def generate_launch_description():
    share = get_package_share_directory("gazemimic_ros")
    model = LaunchConfiguration("model")
    log = LaunchConfiguration("log")
    return LaunchDescription(
        [
            DeclareLaunchArgument("model", description="model.onnx, its model.json card beside it"),
            DeclareLaunchArgument(
                "params_file",
                default_value=os.path.join(share, "config", "gazemimic.yaml"),
                description="the node's parameters (perception.*, robot.*)",
            ),
            DeclareLaunchArgument("namespace", default_value=""),
            DeclareLaunchArgument("log", default_value="", description="a JSON-lines step log ('' for none)"),
            DeclareLaunchArgument("person_manager", default_value="false", description="start hri_person_manager"),
            LifecycleNode(
                package="gazemimic_ros",
                executable="gazemimic_node",
                name="gazemimic",
                namespace=LaunchConfiguration("namespace"),
                arguments=["--model", model, "--log", log],
                parameters=[LaunchConfiguration("params_file")],
                output="screen",
            ),
            Node(
                package="hri_person_manager",
                executable="hri_person_manager",
                namespace=LaunchConfiguration("namespace"),
                output="screen",
                condition=IfCondition(LaunchConfiguration("person_manager")),
            ),
        ]
    )
