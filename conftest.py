"""Workspace-wide pytest setup: DDS stays on this machine and each run gets its own domain."""
import os

# Loopback only, unless the caller deliberately set another range (rig network).
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
# A domain of its own per pytest run, so parallel runs on one machine never see each other's nodes.
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
