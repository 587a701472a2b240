# ROS parameters of the driver on the real rig. Interface and channel are usually given on the
# command line (ros2 launch vsm_bringup real_rig.launch.py channel:=can0).
# Keyed /** so the file applies to the node under any name or namespace (-r __ns:=/rig1).
/**:
  ros__parameters:
    interface: socketcan
    channel: can0
    bitrate: 1000000          # [bit/s] (socketcan: set with `ip link`; the driver checks the bus load against it)
