<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<!-- gazemimic's runtime as a ROS 2 package, for a colcon workspace: clone the repository into ws/src and
     run colcon build (the README shows the commands). The node itself is the gazemimic Python package
     (pip install it with its runtime extra into the environment colcon builds in: it is not a rosdep
     key); this package adds the executable, the launch file and the parameters file. -->
<package format="3">
  <name>gazemimic_ros</name>
  <version>0.1.0</version>
  <description>Human-like robot gaze (Vahedi et al.): a lifecycle node that turns ROS4HRI perception into head commands</description>
  <maintainer email="maintainers@gazemimic.invalid">gazemimic maintainers</maintainer>
  <license>MIT</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>hri_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <!-- only for robot.type joint_angles (naoqi_driver); a ros2_control robot does without it -->
  <exec_depend>naoqi_bridge_msgs</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
