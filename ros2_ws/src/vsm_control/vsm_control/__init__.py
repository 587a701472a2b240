"""VSM ankle rig: ROS-free model library (vsm_control.model), CANopen bus (canbus), driver and controller."""
