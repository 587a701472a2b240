<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>vsm_sim</name>
  <version>0.1.0</version>
  <description>The simulated VSM test rig: dynamic physics and simulated CANopen devices behind the CAN bus, the backend of the integration tests.</description>
  <maintainer email="rig-software@example.com">VSM rig software team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>vsm_control</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-can</exec_depend>
  <exec_depend>python3-canopen</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
