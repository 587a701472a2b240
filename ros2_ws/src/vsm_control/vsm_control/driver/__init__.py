"""The rig driver: safety limits, the SYNC-driven cycle (plain Python) and the ROS 2 lifecycle node."""
