# Repoint include directories that the PyPI ROS 2 wheels hard-code from their build machine.
#
# The wheels' exported *__rosidl_generator_py targets name
# /opt/python/cp311-cp311/include/python3.11 and .../numpy/_core/include, which do not exist
# here. We rewrite those entries on the imported targets (in this project only, never on disk)
# to the headers of the Python that runs the build. A real /opt/ros/jazzy has no such entries,
# so this is a no-op there.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)

get_directory_property(_xr1_imported_targets IMPORTED_TARGETS)
foreach(_target IN LISTS _xr1_imported_targets)
  get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(_dirs AND "${_dirs}" MATCHES "/opt/python/cp311-cp311")
    list(TRANSFORM _dirs REPLACE "^/opt/python/cp311-cp311/include/python3.11$"
      "${Python3_INCLUDE_DIRS}")
    list(TRANSFORM _dirs REPLACE "^/opt/python/cp311-cp311/.*/numpy/_core/include$"
      "${Python3_NumPy_INCLUDE_DIRS}")
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_dirs}")
  endif()
endforeach()
