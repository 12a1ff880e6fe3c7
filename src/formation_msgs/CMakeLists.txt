cmake_minimum_required(VERSION 3.8)
project(formation_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/AgentState.msg"
  "msg/AgentStateArray.msg"
  "msg/AffineTransform.msg"
  "msg/AffineKeyframe.msg"
  "msg/VirtualLeaderState.msg"
  "msg/Obstacle.msg"
  "msg/ObstacleArray.msg"
  "msg/AttitudeSetpoint.msg"
  "msg/FormationMetrics.msg"
  "msg/NominalFormation.msg"
  "msg/ManeuverPlan.msg"
  "msg/Auth.msg"
  "msg/Alarm.msg"
  "msg/AccelCommand.msg"
  "srv/AddObstacle.srv"
  "srv/RemoveObstacle.srv"
  "srv/ListObstacles.srv"
  "srv/SetManeuver.srv"
  DEPENDENCIES std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
