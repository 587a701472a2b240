"""The suite's ROS contract in one place: topic and service names and their QoS profiles.

Every node, test, benchmark and tool takes its names and profiles from here. Names are relative
(a namespace, e.g. ``-r __ns:=/rig1``, moves them), except /diagnostics, which stays absolute as
diagnostic_updater keeps it, so one aggregator sees every device.

QoS (README "Topics and QoS"):
  COMMAND_QOS  reliable, keep last 1: a command supersedes the one before it (ActuatorCommand,
               LoadCommand, StiffnessSetpoint); a subscriber never works through a backlog.
  STATE_QOS    reliable, keep last 10, volatile: telemetry publishers (RigState, joint_states,
               ControllerState, diagnostics). A best-effort subscriber (rclpy's
               qos_profile_sensor_data, as RViz and PlotJuggler use) matches it too.
  MONITOR_QOS  reliable, keep last 100: subscribers that must not lose a sample in a burst
               (tests, benchmarks, the demo's recorder).
"""
from __future__ import annotations

from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

# ---- topics ----------------------------------------------------------------------------------------
ACTUATOR_COMMAND = "vsm/actuator_command"      # vsm_interfaces/ActuatorCommand   controller -> driver
LOAD_COMMAND = "vsm/load_command"              # vsm_interfaces/LoadCommand       user/demo -> driver
STIFFNESS_SETPOINT = "vsm/stiffness_setpoint"  # vsm_interfaces/StiffnessSetpoint user/demo -> controller
RIG_STATE = "vsm/rig_state"                    # vsm_interfaces/RigState          driver -> all
CONTROLLER_STATE = "vsm/controller_state"      # vsm_interfaces/ControllerState   controller -> all
JOINT_STATES = "joint_states"                  # sensor_msgs/JointState           driver -> robot_state_publisher
DIAGNOSTICS = "/diagnostics"                   # diagnostic_msgs/DiagnosticArray  driver -> aggregator
STIFFNESS_ESTIMATE = "vsm/stiffness_estimate"  # vsm_interfaces/StiffnessEstimate live K identified on the rig

# ---- services --------------------------------------------------------------------------------------
RECOVER = "vsm/recover"                        # std_srvs/Trigger                 driver
HOME = "vsm/home"                              # std_srvs/Trigger                 driver: home the incremental drives
TARE = "vsm/tare"                              # vsm_interfaces/Tare              driver: sensor offsets in the
                                               #                                  tare state
TARE_STATE = "vsm/tare_state"                  # std_srvs/SetBool                 driver: enter (true) / leave tare
SOLVE_INVERSE = "vsm/solve_inverse"            # vsm_interfaces/SolveInverse      controller
COMMAND_AUTHORITY = "vsm/command_authority"    # vsm_interfaces/CommandAuthority  driver: claim / release the
                                               #                                  actuators, load unit

# ---- node names ------------------------------------------------------------------------------------
DRIVER_NODE = "vsm_driver"
CONTROLLER_NODE = "vsm_controller"

# ---- QoS -------------------------------------------------------------------------------------------
COMMAND_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
STATE_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
MONITOR_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
