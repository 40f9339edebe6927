<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>xr1_policy_node</name>
  <version>0.1.0</version>
  <description>ROS 2 node serving the Xiaomi-Robotics-1 policy (the repository's xr1_policy_node package): cameras, joint states and instructions in; action chunks, joint trajectory and base velocity commands, status and diagnostics out. Python dependencies (torch, transformers, pinocchio, ruckig, ...) come from pip: see docs/ROS.md.</description>
  <maintainer email="xr1-maintainers@example.com">xr1 maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>xr1_msgs</exec_depend>
  <exec_depend>xr1_msgs_py</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
