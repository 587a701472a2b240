cmake_minimum_required(VERSION 3.8)
project(vsm_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/StiffnessSetpoint.msg"
  "msg/ActuatorCommand.msg"
  "msg/LoadCommand.msg"
  "msg/DriveState.msg"
  "msg/RigState.msg"
  "msg/ControllerState.msg"
  "msg/StiffnessEstimate.msg"
  "msg/SimTruth.msg"
  "srv/SolveInverse.srv"
  "srv/InjectFault.srv"
  "srv/Tare.srv"
  "srv/SetFixture.srv"
  "srv/CommandAuthority.srv"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
