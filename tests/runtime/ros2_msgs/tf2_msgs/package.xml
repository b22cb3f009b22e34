<?xml version="1.0"?>
<package format="3">
  <name>tf2_msgs</name><version>0.0.0</version>
  <description>tf2_msgs messages for the gazemimic ROS 2 tests (interface definitions only)</description>
  <maintainer email="gazemimic@example.org">gazemimic</maintainer><license>MIT</license>
  <buildtool_depend>ament_cmake</buildtool_depend><buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>geometry_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend><member_of_group>rosidl_interface_packages</member_of_group>
  <export><build_type>ament_cmake</build_type></export>
</package>
