<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>micropos_live</name>
  <version>0.1.0</version>
  <description>The live view: serves the graph's topics to Foxglove over its WebSocket protocol (ros2msg schemas, CDR), with foxglove-sdk.</description>
  <maintainer email="maintainers@micropos.dev">micropos maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>micropos_common</exec_depend>
  <exec_depend>micropos_bag</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>foxglove-sdk</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
