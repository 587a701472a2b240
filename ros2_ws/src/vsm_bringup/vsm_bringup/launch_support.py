"""Building blocks of the launch files (launch/*.launch.py): the driver's lifecycle driven by the
launch itself, robot_state_publisher when installed, and one rule for every process: when one ends,
the launch ends and stops the others (no orphans, no half-running rig).

The lifecycle part follows the ROS 2 lifecycle launch demos (launch_ros.events.lifecycle.ChangeState
emitted at the right moment, OnStateTransition for the next step): with `autostart`, configure is
requested once `configure_after` has happened (the driver started, or the simulated rig printed its
ready line), activate once configure has succeeded. A failed configure or activate ends the launch
with one line saying which transition failed.
"""
from __future__ import annotations

from pathlib import Path

from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, RegisterEventHandler, Shutdown
from launch.conditions import IfCondition
from launch.event_handlers import OnProcessExit
from launch.events import matches_action
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode, Node
from launch_ros.event_handlers import OnStateTransition
from launch_ros.events.lifecycle import ChangeState
from lifecycle_msgs.msg import Transition

from vsm_control.topics import CONTROLLER_NODE, DRIVER_NODE

PACKAGE = "vsm_bringup"
RSP_PACKAGE = "robot_state_publisher"


def share() -> Path:
    return Path(get_package_share_directory(PACKAGE))


def installed(package: str) -> bool:
    try:
        get_package_share_directory(package)
        return True
    except PackageNotFoundError:
        return False


def common_arguments(driver_params: str, autostart_default: str) -> list:
    """Launch arguments every rig launch file has (each described: `ros2 launch ... --show-args`)."""
    cfg = share() / "config"
    return [
        DeclareLaunchArgument("namespace", default_value="",
                              description="ROS namespace of the driver, controller and robot_state_publisher "
                                          "(e.g. rig1: topics /rig1/vsm/..., node /rig1/vsm_driver); "
                                          "/diagnostics stays global"),
        DeclareLaunchArgument("autostart", default_value=autostart_default, choices=["true", "false"],
                              description="configure and activate the driver from the launch (lifecycle events); "
                                          "false: do it yourself with `ros2 lifecycle set /vsm_driver configure` "
                                          "and `... activate`"),
        DeclareLaunchArgument("driver_params", default_value=str(cfg / driver_params),
                              description="ROS parameter file of the driver (keyed /**)"),
        DeclareLaunchArgument("controller_params", default_value=str(cfg / "controller.yaml"),
                              description="ROS parameter file of the controller (keyed /**)"),
        DeclareLaunchArgument("rig_params", default_value="",
                              description="rig parameters of the driver and the controller (config/rig.yaml "
                                          "format, e.g. a calibrated file from `./vsm calibrate`); empty: rig.yaml "
                                          "from $VSM_CONFIG_DIR or the installed config"),
        DeclareLaunchArgument("use_robot_state_publisher", default_value="true" if installed(RSP_PACKAGE) else "false",
                              choices=["true", "false"],
                              description="start robot_state_publisher with the rig's URDF (TF for RViz); the "
                                          "default is true only when the package is installed"),
    ]


def driver_node(extra_parameters: dict) -> LifecycleNode:
    return LifecycleNode(package="vsm_control", executable="driver", name=DRIVER_NODE,
                         namespace=LaunchConfiguration("namespace"),
                         parameters=[LaunchConfiguration("driver_params"), extra_parameters,
                                     {"rig_params": LaunchConfiguration("rig_params")}],
                         output="screen", emulate_tty=True)


def controller_node() -> Node:
    return Node(package="vsm_control", executable="controller", name=CONTROLLER_NODE,
                namespace=LaunchConfiguration("namespace"),
                parameters=[LaunchConfiguration("controller_params"),
                            {"rig_params": LaunchConfiguration("rig_params")}],
                output="screen", emulate_tty=True)


def robot_state_publisher() -> list:
    """robot_state_publisher with the URDF, only when `use_robot_state_publisher` is true; asked
    for while the package is missing, the launch says so and ends (it never half-starts)."""
    urdf = (share() / "urdf" / "vsm_rig.urdf").read_text()
    wanted = IfCondition(LaunchConfiguration("use_robot_state_publisher"))
    if not installed(RSP_PACKAGE):
        return [LogInfo(condition=wanted, msg="use_robot_state_publisher:=true but the robot_state_publisher "
                                               "package is not installed (apt: ros-jazzy-robot-state-publisher)"),
                Shutdown(condition=wanted, reason="robot_state_publisher not installed")]
    return [Node(package=RSP_PACKAGE, executable="robot_state_publisher", condition=wanted,
                 namespace=LaunchConfiguration("namespace"), parameters=[{"robot_description": urdf}],
                 output="screen")]


def change_state(driver: LifecycleNode, transition: int) -> EmitEvent:
    return EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(driver), transition_id=transition))


def lifecycle_autostart(driver: LifecycleNode) -> list:
    """Activate after a successful configure; a failed configure/activate ends the launch. The
    configure request itself is emitted by the caller when the bus can be opened."""
    on = IfCondition(LaunchConfiguration("autostart"))
    return [
        RegisterEventHandler(OnStateTransition(
            target_lifecycle_node=driver, start_state="configuring", goal_state="inactive",
            entities=[LogInfo(msg="vsm_driver configured; activating"),
                      change_state(driver, Transition.TRANSITION_ACTIVATE)]), condition=on),
        RegisterEventHandler(OnStateTransition(
            target_lifecycle_node=driver, start_state="configuring", goal_state="unconfigured",
            entities=[LogInfo(msg="vsm_driver configure failed (its reason is logged above): ending the launch"),
                      Shutdown(reason="driver configure failed")]), condition=on),
        RegisterEventHandler(OnStateTransition(
            target_lifecycle_node=driver, start_state="activating", goal_state="inactive",
            entities=[LogInfo(msg="vsm_driver activate failed (its reason is logged above): ending the launch"),
                      Shutdown(reason="driver activate failed")]), condition=on),
        RegisterEventHandler(OnStateTransition(
            target_lifecycle_node=driver, start_state="activating", goal_state="active",
            entities=[LogInfo(msg="vsm_driver active: drives enabled")]), condition=on),
    ]


def end_launch_when_any_exits(actions: list[tuple]) -> list:
    """One handler per (process action, name): its exit (crash, failed start, Ctrl-C) ends the
    launch, which stops every other process (SIGINT, then SIGTERM/SIGKILL after launch's timeouts).
    Once the launch is shutting down, a further exit only adds nothing (a second Shutdown event
    would make launch log an exception)."""
    def on_exit(name):
        def act(event, context):
            if context.is_shutdown:
                return None
            return [LogInfo(msg=f"{name} exited (code {event.returncode}): stopping every process of this launch"),
                    Shutdown(reason=f"{name} exited")]
        return act
    return [RegisterEventHandler(OnProcessExit(target_action=action, on_exit=on_exit(name)))
            for action, name in actions]
