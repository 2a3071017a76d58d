<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>micropos_bringup</name>
  <version>0.1.0</version>
  <description>The micropos graph: description, parameter files, launch file, runner, the jobs and the micropos CLI.</description>
  <maintainer email="maintainers@micropos.dev">micropos maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>micropos_msgs</exec_depend>
  <exec_depend>micropos_common</exec_depend>
  <exec_depend>micropos_live</exec_depend>
  <exec_depend>micropos_plant</exec_depend>
  <exec_depend>micropos_control</exec_depend>
  <exec_depend>micropos_pickup</exec_depend>
  <exec_depend>micropos_bag</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
