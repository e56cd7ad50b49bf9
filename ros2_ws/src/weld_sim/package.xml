<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>weld_sim</name>
  <version>0.1.0</version>
  <description>The simulated cell: rendered camera scenes and bag generation, the live simulated camera, the software Dynamixel servo bus, the simulated welder and their fault control.</description>
  <maintainer email="maintainers@weld-stack.org">Weld Stack Maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>weld_geometry</exec_depend>
  <exec_depend>weld_msgs</exec_depend>
  <exec_depend>weld_perception</exec_depend>
  <exec_depend>weld_driver</exec_depend>
  <exec_depend>weld_bags</exec_depend>
  <exec_depend>weld_node</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
