<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>vsm_sim</name>
  <version>0.1.0</version>
  <description>The simulated VSM test rig: dynamic physics and simulated CANopen devices behind the CAN bus, the backend of the integration tests; its own true parameters and imperfections from a truth file.</description>
  <maintainer email="rig-software@example.com">VSM rig software team</maintainer>
  <license>Apache-2.0</license>

  <!-- Every runtime dependency by its rosdep key. -->
  <exec_depend>rclpy</exec_depend>                <!-- rig_ros: the fault-injection node (the rig process with its ROS option) -->
  <exec_depend>vsm_interfaces</exec_depend>       <!-- InjectFault -->
  <exec_depend>vsm_control</exec_depend>          <!-- model, canbus protocol layer, config lookup -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>   <!-- validation plots -->
  <exec_depend>python3-can</exec_depend>
  <exec_depend>canopen-pip</exec_depend>
  <!-- python-can-remote (the websocket bridge the rig process serves, module can_remote) has no rosdep
       key: it comes from PyPI through requirements/requirements.in. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
