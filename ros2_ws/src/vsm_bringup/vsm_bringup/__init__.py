"""vsm_bringup: composition of the VSM rig suite (above every other package).

system           start/stop the rig's processes as `ros2 run` would; the driver's lifecycle client
rig_with_driver  the simulated rig and the unchanged driver node in one process (virtual CAN bus)
demo/            the simulated-rig gait demo, its MCAP recorder and report
launch/          sim_rig.launch.py, real_rig.launch.py (share/vsm_bringup/launch)
config/          the nodes' ROS parameter files (share/vsm_bringup/config, keyed /**)
urdf/            the rig's URDF for robot_state_publisher
"""
