cmake_minimum_required(VERSION 3.8)
project(cbharl_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(std_msgs REQUIRED)

# Globbed so a new .msg/.srv needs no edit here; CONFIGURE_DEPENDS re-runs the glob
# at build time, so adding a file is picked up by an incremental `colcon build`.
file(GLOB _interface_files CONFIGURE_DEPENDS
  RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}"
  "${CMAKE_CURRENT_SOURCE_DIR}/msg/*.msg"
  "${CMAKE_CURRENT_SOURCE_DIR}/srv/*.srv")
list(SORT _interface_files)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${_interface_files}
  DEPENDENCIES builtin_interfaces geometry_msgs std_msgs)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
