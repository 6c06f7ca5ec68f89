cmake_minimum_required(VERSION 3.16)
project(reach_risk_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

set(msg_files
  "msg/ObjectTrack.msg"
  "msg/ObjectTrackArray.msg"
  "msg/RoadGeometry.msg"
  "msg/ManeuverAccel.msg"
  "msg/AccelPrediction.msg"
  "msg/AccelPredictionArray.msg"
  "msg/BrsGate.msg"
  "msg/BrsGateArray.msg"
  "msg/CollisionRisk.msg"
  "msg/CollisionRiskArray.msg"
)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${msg_files}
  DEPENDENCIES std_msgs
)

# The ros-jazzy-* wheels export CMake targets that keep the include paths of the machine they
# were built on (/opt/python/...). Replace those paths with this interpreter's headers so that
# the Python type support compiles (see ROS_WHEELS.md, "Known failure"). In a full ROS install
# no target matches and this block does nothing.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)
get_directory_property(_imported_targets IMPORTED_TARGETS)
foreach(_target IN LISTS _imported_targets)
  get_target_property(_includes ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(_includes AND "${_includes}" MATCHES "/opt/python/")
    list(FILTER _includes EXCLUDE REGEX "^/opt/python/")
    list(APPEND _includes ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS})
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_includes}")
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
