cmake_minimum_required(VERSION 3.16)
project(xr1_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(action_msgs REQUIRED)

# The ROS 2 Jazzy wheels on PyPI export CMake targets with include directories of the machine
# they were built on (/opt/python/cp311-cp311/...). On a real Jazzy install this does nothing;
# against the wheels it points those targets at this machine's Python and NumPy headers.
include(cmake/fix_wheel_include_dirs.cmake OPTIONAL)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ActionChunk.msg"
  "msg/PolicyStatus.msg"
  "action/ExecuteInstruction.action"
  DEPENDENCIES std_msgs sensor_msgs builtin_interfaces action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
