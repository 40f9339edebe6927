<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>xr1_bringup</name>
  <version>0.1.0</version>
  <description>Launch files and parameters of the xr1 stack: sim (MuJoCo bridge + policy node, sim time), policy (real robot), split inference (inference on a GPU machine, execution on the robot).</description>
  <maintainer email="xr1-maintainers@example.com">xr1 maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ros2launch</exec_depend>
  <exec_depend>xr1_policy_node</exec_depend>
  <exec_depend>sim_bridge</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
