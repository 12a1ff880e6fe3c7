<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>formation_core</name>
  <version>0.1.0</version>
  <description>ROS-free numeric core: affine formation (stress matrix, Lemmas 1-3), APF local planning, RK4, fixed-wing model, batch simulator.</description>
  <maintainer email="maintainers@formation-swarm.org">Formation swarm maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
