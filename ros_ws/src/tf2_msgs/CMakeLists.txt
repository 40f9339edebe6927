# tf2_msgs (ROS 2 Jazzy's package and type names), messages only, for a venv built from the PyPI
# ROS wheels, which have no tf2_msgs. The .msg files are upstream's, so the type hashes (RIHS01)
# are the real ones and RViz / Foxglove / tf2 peers recognise /tf. Upstream's FrameGraph.srv and
# LookupTransform.action are left out (no one here serves them). Never built by colcon
# (COLCON_IGNORE): on a Jazzy machine the system's full tf2_msgs is used.
cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)

# The same repair of the wheels' exported include directories as xr1_msgs needs.
include(${CMAKE_CURRENT_SOURCE_DIR}/../xr1_msgs/cmake/fix_wheel_include_dirs.cmake OPTIONAL)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TF2Error.msg"
  "msg/TFMessage.msg"
  DEPENDENCIES builtin_interfaces geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
