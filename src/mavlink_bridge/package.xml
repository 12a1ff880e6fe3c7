<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mavlink_bridge</name>
  <version>0.1.0</version>
  <description>MAVLink 2 bridge from the agents' commanded accelerations to attitude setpoints (feedback linearisation, eqs. 1-4), and a point-mass fixed-wing MAVLink vehicle (eqs. 1-2) to fly them against.</description>
  <maintainer email="maintainers@formation-swarm.org">Formation swarm maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>formation_msgs</exec_depend>
  <exec_depend>formation_core</exec_depend>
  <exec_depend>formation_ros</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <!-- pymavlink comes from ros2_ws/requirements.txt (PyPI) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
