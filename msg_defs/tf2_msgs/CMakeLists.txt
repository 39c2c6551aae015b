# The standard tf2_msgs/TFMessage of ROS 2 (Jazzy), built here because no tf2_msgs wheel exists
# for this venv. Same package name and definition as upstream, so /tf is understood by RViz,
# Foxglove and every rosbag2 reader (the type hash is the upstream one).
cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
