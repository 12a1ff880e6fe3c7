<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>formation_bringup</name>
  <version>0.1.0</version>
  <description>The `formation` command: batch simulation, experiments, launcher, introspection and recorder of the formation stack. No node imports it.</description>
  <maintainer email="maintainers@formation-swarm.org">Formation swarm maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>formation_core</exec_depend>
  <exec_depend>formation_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
