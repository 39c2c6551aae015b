cmake_minimum_required(VERSION 3.16)
project(worm_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/WormState.msg"
  "msg/ValveCommand.msg"
  "msg/ActuatorCommand.msg"
  "msg/PumpStatus.msg"
  "msg/GaitStatus.msg"
  "msg/CycleReport.msg"
  "msg/ShadowDeviation.msg"
  "action/Crawl.action"
  DEPENDENCIES std_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
