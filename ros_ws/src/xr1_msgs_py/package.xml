<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>xr1_msgs_py</name>
  <version>0.1.0</version>
  <description>numpy conversions, QoS profiles, topic names and typed parameters for the xr1 messages, and a ros2-style CLI (topic, node, param, interface, service, action, bag play; the repository's xr1_msgs_py package). Python dependencies (numpy, pyyaml) come from pip: see docs/ROS.md.</description>
  <maintainer email="xr1-maintainers@example.com">xr1 maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>xr1_msgs</exec_depend>
  <!-- the ros2-style CLI: parameters, /clock for bag play, interface definitions, actions -->
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rosidl_adapter</exec_depend>
  <exec_depend>action_msgs</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
