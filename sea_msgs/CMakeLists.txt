cmake_minimum_required(VERSION 3.10)
project(sea_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ControllerState.msg"
  "msg/ImpedanceReference.msg"
  "msg/JointTorque.msg"
  "msg/MotorCurrentCommand.msg"
  "msg/PlantGroundTruth.msg"
  "srv/GetRate.srv"
  "srv/IsPaused.srv"
  "srv/PlayNext.srv"
  "srv/Seek.srv"
  "srv/SetRate.srv"
  DEPENDENCIES builtin_interfaces std_msgs
)

ament_export_dependencies(rosidl_default_runtime)

ament_package()
