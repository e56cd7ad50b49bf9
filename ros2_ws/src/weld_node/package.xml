<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>weld_node</name>
  <version>0.1.0</version>
  <description>What every weld stack node shares: the parameter table (type, default, unit, range, description, read-only) that declares its parameters, prints its --help and checks a parameter YAML; and run_node(), every node's main().</description>
  <maintainer email="maintainers@weld-stack.org">Weld Stack Maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
