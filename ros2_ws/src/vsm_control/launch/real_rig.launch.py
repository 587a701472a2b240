"""The real rig: driver on a CAN interface (default socketcan can0), controller and
robot_state_publisher. The driver only enables the drives on `activate`:

    ros2 launch vsm_control real_rig.launch.py channel:=can0
    ros2 lifecycle set /vsm_driver configure     # bus up, devices identified, PDOs set
    ros2 lifecycle set /vsm_driver activate      # NMT operational, CiA 402 enable, SYNC cycle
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
        DeclareLaunchArgument("interface", default_value="socketcan"),
        DeclareLaunchArgument("channel", default_value="can0"),
        DeclareLaunchArgument("driver_params", default_value=str(share / "config" / "ros" / "driver_rig.yaml")),
        DeclareLaunchArgument("controller_params", default_value=str(share / "config" / "ros" / "controller.yaml")),
        LifecycleNode(package="vsm_control", executable="driver", name="vsm_driver", namespace="",
                      parameters=[LaunchConfiguration("driver_params"),
                                  {"interface": LaunchConfiguration("interface"),
                                   "channel": LaunchConfiguration("channel")}],
                      output="screen"),
        Node(package="vsm_control", executable="controller", name="vsm_controller",
             parameters=[LaunchConfiguration("controller_params")], output="screen"),
        Node(package="robot_state_publisher", executable="robot_state_publisher",
             parameters=[{"robot_description": urdf}], output="screen"),
    ])
