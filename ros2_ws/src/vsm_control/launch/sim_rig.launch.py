"""The simulated rig on a stock ROS 2 Jazzy install: driver (simulated devices on its in-process
virtual CAN bus), controller and robot_state_publisher (URDF from /joint_states, for RViz).

    ros2 launch vsm_control sim_rig.launch.py
    ros2 lifecycle set /vsm_driver configure && ros2 lifecycle set /vsm_driver activate

With the wheel setup (no launch_ros on PyPI) the gait demo (`./vsm demo`) starts the same processes.
"""
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode, Node


def generate_launch_description():
    share = Path(get_package_share_directory("vsm_control"))
    urdf = (share / "urdf" / "vsm_rig.urdf").read_text()
    return LaunchDescription([
        DeclareLaunchArgument("driver_params", default_value=str(share / "config" / "ros" / "driver_sim.yaml")),
        DeclareLaunchArgument("controller_params", default_value=str(share / "config" / "ros" / "controller.yaml")),
        LifecycleNode(package="vsm_control", executable="driver", name="vsm_driver", namespace="",
                      parameters=[LaunchConfiguration("driver_params")], output="screen"),
        Node(package="vsm_control", executable="controller", name="vsm_controller",
             parameters=[LaunchConfiguration("controller_params")], output="screen"),
        Node(package="robot_state_publisher", executable="robot_state_publisher",
             parameters=[{"robot_description": urdf}], output="screen"),
    ])
