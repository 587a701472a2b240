<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>vsm_bringup</name>
  <version>0.1.0</version>
  <description>VSM rig suite bring-up: launch files (simulated and real rig), the simulated-rig gait demo with its MCAP recorder and report, the nodes' ROS parameter files, the URDF, and the in-process composition of the simulated rig with the driver.</description>
  <maintainer email="rig-software@example.com">VSM rig software team</maintainer>
  <license>Apache-2.0</license>

  <!-- Every key below is a rosdep key (ros/rosdistro jazzy/distribution.yaml, rosdep/python.yaml). -->
  <exec_depend>vsm_control</exec_depend>
  <exec_depend>vsm_sim</exec_depend>
  <exec_depend>vsm_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-can</exec_depend>
  <!-- The demo's recorder writes with `mcap`, which has no rosdep key of its own;
       mcap-ros2-support (pip) depends on it and is also what reads the bags back. -->
  <exec_depend>mcap-ros2-support</exec_depend>
  <!-- robot_state_publisher is optional: the launch files start it when it is installed
       (use_robot_state_publisher), so it is not a hard dependency. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
