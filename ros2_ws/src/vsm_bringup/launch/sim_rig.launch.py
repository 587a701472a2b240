"""The simulated rig, as the integration tests run it: three processes over DDS and CAN frames.

    ros2 launch vsm_bringup sim_rig.launch.py                  # configures and activates the driver
    ros2 launch vsm_bringup sim_rig.launch.py autostart:=false # then: ros2 lifecycle set /vsm_driver configure|activate
    ros2 launch vsm_bringup sim_rig.launch.py --show-args      # every argument, described

Processes: `vsm_sim rig` (the dynamic rig model behind simulated CANopen devices, hosting a
python-can-remote websocket bridge on 127.0.0.1:`port`, and its fault-injection service
vsm_sim/inject_fault), the driver (vsm_control driver, interface remote on that bridge at an 8 ms
cycle: the bridge does not carry the 500 Hz cycle completely), the controller, and
robot_state_publisher when installed. When any of them exits, the launch stops the others.

The control unit holds the ankle at start (LoadCommand MODE_OFF: its legs keep their positions), so
a StiffnessSetpoint moves the actuators but not the ankle. To let the ankle follow, free it (or
apply a torque) first:
    ros2 topic pub --once /vsm/load_command vsm_interfaces/msg/LoadCommand "{header: auto, mode: 1, torque: [0.0, 0.0]}"
    ros2 topic pub --once /vsm/stiffness_setpoint vsm_interfaces/msg/StiffnessSetpoint \\
        "{header: auto, pitch: 0.1, roll: 0.0, pitch_stiffness: .nan, roll_stiffness: .nan}"
Commands need a stamp (`header: auto` from the CLI): a zero stamp is rejected.
"""
import socket

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, LogInfo, OpaqueFunction, RegisterEventHandler, SetLaunchConfiguration
from launch.actions import ExecuteProcess
from launch.conditions import IfCondition
from launch.event_handlers import OnProcessIO
from launch.substitutions import LaunchConfiguration
from launch_ros.substitutions import ExecutableInPackage
from lifecycle_msgs.msg import Transition

from vsm_bringup import launch_support as ls
from vsm_bringup.system import BRIDGE_CYCLE_PERIOD

READY_LINE = b"vsm_sim rig ready"


def _pick_port(context):
    """port 0: a free TCP port on loopback, chosen now."""
    if LaunchConfiguration("port").perform(context) not in ("", "0"):
        return []
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    return [SetLaunchConfiguration("port", str(port)), LogInfo(msg=f"simulated rig bridge on 127.0.0.1:{port}")]


def generate_launch_description():
    port = LaunchConfiguration("port")
    # The rig is the hardware: a Ctrl-C of the launch must not cut its power before the driver has
    # disabled the drives, so it ignores SIGINT and stops on the SIGTERM launch sends after
    # sigterm_timeout.
    rig = ExecuteProcess(
        name="vsm_sim_rig",
        cmd=[ExecutableInPackage("rig", "vsm_sim"), "--serve", ["127.0.0.1:", port], "--model", "dynamic",
             "--sensor-noise", "--ros", "--ignore-sigint", "--truth", LaunchConfiguration("truth")],
        output="screen", emulate_tty=True, sigterm_timeout="3")
    driver = ls.driver_node({"interface": "remote", "channel": ["ws://127.0.0.1:", port, "/"],
                             "cycle_period": BRIDGE_CYCLE_PERIOD})
    controller = ls.controller_node()

    def configure_when_ready(event):
        if READY_LINE in event.text:
            return [ls.change_state(driver, Transition.TRANSITION_CONFIGURE)]
        return None

    return LaunchDescription([
        *ls.common_arguments("driver_sim.yaml", autostart_default="true"),
        DeclareLaunchArgument("port", default_value="0",
                              description="TCP port of the simulated rig's CAN bridge on 127.0.0.1 (0: a free one)"),
        DeclareLaunchArgument("truth", default_value="",
                              description="the simulated rig's own true parameters and imperfections (a vsm_sim truth "
                                          "file, e.g. share/vsm_sim/config/truth_moderate.yaml); empty: the ideal rig"),
        OpaqueFunction(function=_pick_port),
        rig, driver, controller, *ls.robot_state_publisher(),
        RegisterEventHandler(OnProcessIO(target_action=rig, on_stdout=configure_when_ready),
                             condition=IfCondition(LaunchConfiguration("autostart"))),
        *ls.lifecycle_autostart(driver),
        *ls.end_launch_when_any_exits([(rig, "vsm_sim rig"), (driver, "vsm_driver"), (controller, "vsm_controller")]),
    ])
