"""The real rig: the driver on a CAN interface (default socketcan can0), the controller and
robot_state_publisher when installed. The driver enables the drives only on `activate`.

    sudo ip link set can0 up type can bitrate 1000000
    ros2 launch vsm_bringup real_rig.launch.py channel:=can0                  # driver unconfigured
    ros2 lifecycle set /vsm_driver configure     # bus up, devices identified, PDOs written
    ros2 lifecycle set /vsm_driver activate      # NMT operational, CiA 402 enable, SYNC cycle
    ros2 launch vsm_bringup real_rig.launch.py autostart:=true                # both from the launch

When any process exits, the launch stops the others. Commands need a stamp (`header: auto` from the
CLI); the control unit holds the ankle until a LoadCommand frees it (see sim_rig.launch.py).
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, RegisterEventHandler
from launch.conditions import IfCondition
from launch.event_handlers import OnProcessStart
from launch.substitutions import LaunchConfiguration
from lifecycle_msgs.msg import Transition

from vsm_bringup import launch_support as ls


def generate_launch_description():
    driver = ls.driver_node({"interface": LaunchConfiguration("interface"),
                             "channel": LaunchConfiguration("channel")})
    controller = ls.controller_node()
    return LaunchDescription([
        *ls.common_arguments("driver_rig.yaml", autostart_default="false"),
        DeclareLaunchArgument("interface", default_value="socketcan",
                              description="python-can interface of the rig's CAN adapter (socketcan, pcan, kvaser)"),
        DeclareLaunchArgument("channel", default_value="can0", description="CAN channel (e.g. can0)"),
        driver, controller, *ls.robot_state_publisher(),
        RegisterEventHandler(OnProcessStart(target_action=driver,
                                            on_start=[ls.change_state(driver, Transition.TRANSITION_CONFIGURE)]),
                             condition=IfCondition(LaunchConfiguration("autostart"))),
        *ls.lifecycle_autostart(driver),
        *ls.end_launch_when_any_exits([(driver, "vsm_driver"), (controller, "vsm_controller")]),
    ])
