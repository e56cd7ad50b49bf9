<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>weld_supervisor</name>
  <version>0.1.0</version>
  <description>The machinery of the weld_stack.py entry script: the process graph, starting and watching node processes, pre-flight checks, the monitor node and its records, the run supervisor with its exit codes, and the weld report.</description>
  <maintainer email="maintainers@weld-stack.org">Weld Stack Maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>weld_msgs</exec_depend>
  <exec_depend>weld_node</exec_depend>
  <exec_depend>weld_geometry</exec_depend>
  <exec_depend>weld_kinematics</exec_depend>
  <exec_depend>weld_anfis</exec_depend>
  <exec_depend>weld_perception</exec_depend>
  <exec_depend>weld_driver</exec_depend>
  <exec_depend>weld_bags</exec_depend>
  <exec_depend>weld_sim</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
