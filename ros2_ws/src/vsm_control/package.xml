<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>vsm_control</name>
  <version>0.1.0</version>
  <description>VSM ankle rig: the ROS-free model library (kinematics, pneumatic springs, stiffness, quasi-static solvers), the CANopen driver and the stiffness/position controller. Launch files, demo and parameter files are in vsm_bringup.</description>
  <maintainer email="rig-software@example.com">VSM rig software team</maintainer>
  <license>Apache-2.0</license>

  <!-- Every key below is a rosdep key (ros/rosdistro jazzy/distribution.yaml, rosdep/python.yaml).
       rclpy includes rclpy.lifecycle (there is no rclpy_lifecycle package in Jazzy). -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>vsm_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-can</exec_depend>
  <exec_depend>canopen-pip</exec_depend>
  <!-- python-can-remote (pip; the driver's `remote` interface, a websocket CAN bridge) has no
       rosdep key: ./setup installs it (requirements/); on the rig, socketcan needs none of it. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
