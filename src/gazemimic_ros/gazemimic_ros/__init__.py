"""The gazemimic runtime's ROS 2 package: `ros2 run gazemimic_ros gazemimic_node` and its launch file."""
