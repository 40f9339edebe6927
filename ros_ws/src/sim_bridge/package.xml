<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>sim_bridge</name>
  <version>0.1.0</version>
  <description>MuJoCo stand-in for the xr1 mobile bimanual robot (the repository's sim_bridge package): publishes cameras with their camera info, joint states, /clock, robot_description, /tf, /tf_static and odom, applies joint trajectory and base velocity commands. Python dependencies (mujoco, numpy) come from pip: see docs/ROS.md.</description>
  <maintainer email="xr1-maintainers@example.com">xr1 maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>xr1_msgs</exec_depend>
  <exec_depend>xr1_msgs_py</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
