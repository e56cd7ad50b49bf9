<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>weld_bags</name>
  <version>0.1.0</version>
  <description>rosbag2-layout MCAP bags: reader, writer, message type lookup, player and recorder.</description>
  <maintainer email="maintainers@weld-stack.org">Weld Stack Maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>weld_msgs</exec_depend>
  <exec_depend>weld_node</exec_depend>
  <exec_depend>weld_perception</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- mcap (PyPI, pinned in requirements.txt): no rosdep key -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
