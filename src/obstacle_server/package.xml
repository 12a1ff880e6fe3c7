<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>obstacle_server</name>
  <version>0.1.0</version>
  <description>Obstacle server: static and sudden obstacles (latched), add/remove/list services, RViz/Foxglove markers.</description>
  <maintainer email="maintainers@formation-swarm.org">Formation swarm maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>formation_msgs</exec_depend>
  <exec_depend>formation_core</exec_depend>
  <exec_depend>formation_ros</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
