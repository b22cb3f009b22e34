"""ROS 2 / ROS4HRI over DDS: `--perception ros2:` (`source.Ros2Source`) and `--robot ros2:`
(`robot.Ros2Robot`), speaking ROS 2's wire protocol with Cyclone DDS (`pip install "gazemimic[ros2]"`);
no ROS installation is needed. docs/ros2.md has the topics, types, QoS and what a lab configures.

This package's `__init__`, `spec`, `tf` and `persons` import nothing of cyclonedds: the plain runtime may import
them; `types`, `dds`, `source` and `robot` need the extra and are imported only for a `ros2:` spec.
"""
