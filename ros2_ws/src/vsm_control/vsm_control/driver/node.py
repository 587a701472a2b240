"""ROS 2 lifecycle node `vsm_driver`: the only thing that moves the rig's hardware.

Lifecycle (ros2 lifecycle set /vsm_driver <transition>), each stage of vsm_control.driver.bringup:
  configure   open the CAN bus (interface/channel/bitrate parameters), refuse an overloaded bus
              configuration, check every device (heartbeat, identity over SDO), write heartbeat
              times, PDO mappings, modes of operation and software position limits. Nothing enabled.
  activate    NMT operational, SYNC cycle thread started, the incremental drives not yet homed
              homed (driver.homing), every CiA 402 drive to OPERATION ENABLED with its target at its
              measured position.
  deactivate  quick stop, then disable voltage; cycle stopped; NMT pre-operational.
  cleanup     close the bus.    shutdown: from any state, the same in order.
A transition not available in the current state is answered success=False (driver.lifecycle_guard).
SIGINT / SIGTERM: the same shutdown, logged (drives' states included), then exit 0.
Topics (relative names: a namespace moves them, /diagnostics stays absolute; vsm_control.topics):
  sub  vsm/actuator_command  vsm_interfaces/ActuatorCommand   targets q_a [m]
  sub  vsm/load_command      vsm_interfaces/LoadCommand       load unit (hold / torque / leg position / leg force)
  pub  vsm/rig_state         vsm_interfaces/RigState          at rig_state_rate
  pub  joint_states          sensor_msgs/JointState           ankle_pitch, ankle_roll [rad], leg_1..3 = q_a [m]
  pub  /diagnostics          diagnostic_msgs/DiagnosticArray  per device and the bus, at diagnostics_rate
  srv  vsm/recover           std_srvs/Trigger                 clear a fault, re-enable at the measured positions
  srv  vsm/home, vsm/tare_state, vsm/tare                     commissioning (driver.commissioning_ros)
  srv  vsm/command_authority vsm_interfaces/CommandAuthority claim / release the actuators, the load unit
RigState carries the measurement corrected by the rig file's calibration (driver.corrections).
Commands are obeyed only from the holder of the command authority (header.frame_id = its client id,
driver.authority) and with a valid header stamp (vsm_control.stamps; `ros2 topic pub`: `stamp: now`).
The cycle (vsm_control.driver.cycle) runs in its own thread; this node only moves data between
ROS and it. The state topics are published from a thread the cycle wakes (every n-th cycle, right
after its RPDOs: vsm_control.driver.publishing), so publishing never competes with the next SYNC.
Without hardware, run vsm_sim's simulated rig on the same bus (an in-process `virtual` channel, or
`vsm_sim rig --serve` and interface:=remote): the driver's code path does not change.
"""
from __future__ import annotations

import logging
import math
import signal
import sys
import time

import can
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, KeyValue
from lifecycle_msgs.msg import Transition
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.executors import SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from vsm_control import topics
from vsm_control.canbus.config import BusConfig, load_bus_config
from vsm_control.canbus.errors import CanBusError
from vsm_control.canbus.network import RigBus
from vsm_control.driver import lifecycle_guard
from vsm_control.driver.authority import ACTUATORS, LOAD_UNIT, AuthorityRejected, CommandAuthority
from vsm_control.driver.authority_ros import AuthorityService
from vsm_control.driver.bringup import DriverSession
from vsm_control.driver.commissioning_ros import CommissioningServices
from vsm_control.driver.cycle import DriverCycle
from vsm_control.driver.diagnostics import build_diagnostics
from vsm_control.driver.homing import HomingFault
from vsm_control.driver.messages import build_joint_state, build_rig_state
from vsm_control.driver.publishing import CyclePublisher, cycles_per_publication
from vsm_control.driver.safety import CommandRejected, load_safety_limits
from vsm_control.driver.states import DriverFault, DriverState
from vsm_control.model.params import load_params
from vsm_control.security import exit_unless_secure
from vsm_control.stamps import StampRejected, stamp_age
from vsm_interfaces.msg import ActuatorCommand, LoadCommand, RigState

REJECT_LOG_PERIOD = 1.0            # [s] throttle of the rejected-command log line
SPIN_POLL = 0.1                    # [s] main loop: how soon a signal is acted on
#: What configure / activate can fail with: the CAN layer, the interface (python-can), the OS, the
#: configuration files (ConfigError and ParameterError are ValueErrors), the enable sequence.
CONFIGURE_ERRORS = (CanBusError, can.CanError, OSError, ValueError)
ACTIVATE_ERRORS = (DriverFault, CanBusError, can.CanError, OSError)


def _descriptor(description: str, read_only: bool = True, lo: float | None = None, hi: float | None = None,
                integer: bool = False) -> ParameterDescriptor:
    d = ParameterDescriptor(description=description, read_only=read_only)
    if lo is not None and integer:
        d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    elif lo is not None:
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi)]
    return d


def describe(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


class DriverNode(LifecycleNode):
    def __init__(self, **kwargs):
        super().__init__(topics.DRIVER_NODE, **kwargs)
        lifecycle_guard.guard_change_state(self)
        self.declare_parameter("interface", "", _descriptor(
            "python-can interface (virtual, socketcan, pcan, kvaser, remote); empty: config/can_bus.yaml"))
        self.declare_parameter("channel", "", _descriptor(
            "CAN channel (e.g. can0, vcan0, ws://127.0.0.1:54701/); empty: config/can_bus.yaml"))
        self.declare_parameter("bitrate", 0, _descriptor(
            "bit rate [bit/s]; 0: config/can_bus.yaml", lo=0, hi=1_000_000, integer=True))
        self.declare_parameter("cycle_period", 0.0, _descriptor(
            "SYNC cycle period [s]; 0: config/can_bus.yaml (the bus-load check applies to either)", lo=0.0, hi=0.1))
        self.declare_parameter("feedback_missed_cycles", 0, _descriptor(
            "consecutive SYNCs without a device's cyclic TPDO before the driver faults; 0: config/can_bus.yaml",
            lo=0, hi=10_000, integer=True))
        self.declare_parameter("heartbeat_timeout", 0.0, _descriptor(
            "heartbeat consumer time [s] before a silent node faults the driver; 0: config/can_bus.yaml",
            lo=0.0, hi=10.0))
        self.declare_parameter("bus_config", "", _descriptor("bus YAML; empty: the installed config/can_bus.yaml"))
        self.declare_parameter("driver_config", "", _descriptor("driver limits YAML; empty: config/driver.yaml"))
        self.declare_parameter("rig_params", "", _descriptor(
            "rig parameter YAML in the config/rig.yaml format (e.g. a calibrated one from `./vsm calibrate`); "
            "empty: rig.yaml from $VSM_CONFIG_DIR or the installed config"))
        self.declare_parameter("rig_state_rate", 0.0, _descriptor(
            "RigState and joint_states rate [Hz]; 0: config/driver.yaml", lo=0.0, hi=500.0))
        self.declare_parameter("diagnostics_rate", 0.0, _descriptor(
            "/diagnostics rate [Hz]; 0: config/driver.yaml", lo=0.0, hi=50.0))
        self.declare_parameter("autostart", False, _descriptor(
            "configure and activate at start-up; exit with status 1 if either fails"))
        self.session: DriverSession | None = None
        self.limits = None
        self.last_failure = ""             # the last failed transition's reason (autostart reports it)
        self._entities = []
        self._publisher: CyclePublisher | None = None
        self._rejected = 0
        self._last_reject = ""
        self._last_reject_log = -math.inf
        self._fault_logged = ""
        self._rig_state_msg: RigState | None = None
        self.authority: CommandAuthority | None = None     # driver.authority: who may command

    @property
    def cycle(self) -> DriverCycle | None:
        return None if self.session is None else self.session.cycle

    @property
    def bus(self) -> RigBus | None:
        return None if self.session is None else self.session.bus

    # ---- lifecycle ---------------------------------------------------------------------------
    def _bus_config(self) -> BusConfig:
        p = self.get_parameter
        cfg = load_bus_config(p("bus_config").value or None)
        overrides = {k: v for k, v in (("interface", p("interface").value), ("channel", p("channel").value),
                                       ("bitrate", int(p("bitrate").value)),
                                       ("cycle_period", float(p("cycle_period").value)),
                                       ("feedback_missed_cycles", int(p("feedback_missed_cycles").value)),
                                       ("heartbeat_timeout", float(p("heartbeat_timeout").value))) if v}
        return cfg.with_overrides(**overrides) if overrides else cfg

    def _fail(self, what: str, exc: BaseException) -> TransitionCallbackReturn:
        self.last_failure = f"{what}: {describe(exc)}"
        self.get_logger().error(self.last_failure)
        return TransitionCallbackReturn.FAILURE

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        p = self.get_parameter
        where = f"{p('interface').value or '(config)'}:{p('channel').value or '(config)'}"
        try:
            cfg = self._bus_config()
            where = f"{cfg.interface}:{cfg.channel}"
            params = load_params(p("rig_params").value or None)
            self.limits = load_safety_limits(p("driver_config").value or None, params)
            self.session = DriverSession.open(cfg, self.limits)    # refuses an overloaded configuration
            self.authority = CommandAuthority(self.limits.watchdog_timeout, self.limits.claim_grace)
        except CONFIGURE_ERRORS as exc:
            self._release()
            return self._fail(f"configure failed on {where}", exc)
        self.last_failure = ""
        self.session.cycle.fault_listeners.append(self._on_fault)
        self._create_ros_entities()
        self.get_logger().info(f"configured on {where}: {self.bus.load.describe()}")
        lim, cal = self.limits, self.limits.params.calibration
        self.get_logger().info(
            f"rig file {self.limits.params.source}: calibration {'ideal' if cal.is_ideal else 'applied'}; sensor "
            f"cross-check band {lim.plausibility_tolerance:g} N + {lim.plausibility_relative_tolerance:g} |F| + "
            f"seal friction {list(cal.seal_friction)} N")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        cfg = self.session.cfg
        try:
            try:
                self.session.activate()
            except DriverFault as exc:
                if self.cycle.state != DriverState.FAULT or isinstance(exc, HomingFault):
                    raise           # (a failed homing is this activation's own fault: nothing to clear)
                # A fault latched before this session (e.g. the drives tripped when the previous
                # driver process died and SYNC stopped). Activate is the operator's explicit enable:
                # clear it the way recover does, only if its cause is gone, re-synchronised.
                self.get_logger().warning(f"fault latched at activation ({exc}); clearing it as recover would")
                self.cycle.recover()
        except ACTIVATE_ERRORS as exc:
            self._stop_cycle()
            return self._fail(f"activate failed on {cfg.interface}:{cfg.channel}", exc)
        self.last_failure = ""
        self._fault_logged = ""
        self.get_logger().info("drives enabled: OPERATION ENABLED, SYNC cycle running")
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_cycle()
        self.authority.clear()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._destroy_ros_entities()
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.safe_stop()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.get_logger().error("lifecycle error: stopping the drives and closing the bus")
        self.safe_stop()
        return TransitionCallbackReturn.SUCCESS

    def safe_stop(self) -> None:
        """From any state: drives quick-stopped and disabled, cycle stopped, bus closed."""
        self._stop_cycle()
        self._destroy_ros_entities()
        self._release()

    def _stop_cycle(self) -> None:
        if self.session is None or not self.session.cycle.running:
            return
        ok, states = self.session.deactivate()
        if ok:
            self.get_logger().info(f"drives quick-stopped and disabled: {states}")
        else:
            self.get_logger().error(f"drives not confirmed disabled: {states}")

    def _release(self) -> None:
        if self.session is not None:
            self.session.close()
        self.session = None

    # ---- ROS entities ---------------------------------------------------------------------------
    def _create_ros_entities(self) -> None:
        rate = self.get_parameter("rig_state_rate").value or self.limits.rig_state_rate
        diag_rate = self.get_parameter("diagnostics_rate").value or self.limits.diagnostics_rate
        self.rig_state_pub = self.create_lifecycle_publisher(RigState, topics.RIG_STATE, topics.STATE_QOS)
        self.joint_pub = self.create_lifecycle_publisher(JointState, topics.JOINT_STATES, topics.STATE_QOS)
        self.diag_pub = self.create_lifecycle_publisher(DiagnosticArray, topics.DIAGNOSTICS, topics.STATE_QOS)
        self._entities = [
            ("pub", self.rig_state_pub), ("pub", self.joint_pub), ("pub", self.diag_pub),
            ("sub", self.create_subscription(ActuatorCommand, topics.ACTUATOR_COMMAND, self._on_actuator_command,
                                             topics.COMMAND_QOS)),
            ("sub", self.create_subscription(LoadCommand, topics.LOAD_COMMAND, self._on_load_command,
                                             topics.COMMAND_QOS)),
            ("srv", self.create_service(Trigger, topics.RECOVER, self._on_recover)),
            *CommissioningServices(self).entities(),
            *AuthorityService(self, self.authority).entities(),
        ]
        # Published from a thread woken by the cycle (vsm_control.driver.publishing), not by timers.
        period = self.cycle.period
        state_every, diag_every = cycles_per_publication(rate, period), cycles_per_publication(diag_rate, period)
        self._publisher = CyclePublisher()
        self._publisher.add(self.cycle, "rig_state", state_every, self._publish_state)
        self._publisher.add(self.cycle, "diagnostics", diag_every, self._publish_diagnostics)
        self._publisher.start()
        self.get_logger().info(f"publishing RigState and joint_states every {state_every} cycles "
                               f"({1.0 / (state_every * period):g} Hz), /diagnostics every {diag_every} cycles "
                               f"({1.0 / (diag_every * period):g} Hz)")

    def _destroy_ros_entities(self) -> None:
        if self._publisher is not None:
            self._publisher.stop()
        self._publisher = None
        for kind, entity in self._entities:
            if kind == "pub":
                self.destroy_lifecycle_publisher(entity)
            elif kind == "sub":
                self.destroy_subscription(entity)
            else:
                self.destroy_service(entity)
        self._entities = []

    # ---- commands -------------------------------------------------------------------------------
    def _age(self, header, resource: str) -> float:
        """[s] since the command's header stamp (vsm_control.stamps' rule: zero, stale and future
        stamps refused), then the check that its source (header.frame_id) holds `resource`."""
        try:
            age = stamp_age(header.stamp.sec, header.stamp.nanosec, self.get_clock().now().nanoseconds,
                            self.limits.max_command_age)
            self.authority.check(resource, header.frame_id, time.monotonic())
            return age
        except (AuthorityRejected, StampRejected) as exc:
            raise CommandRejected(str(exc)) from None

    def _reject(self, what: str, exc: Exception) -> None:
        self._rejected += 1
        self._last_reject = f"{what} rejected: {exc}"
        now = self.get_clock().now().nanoseconds * 1e-9
        if now - self._last_reject_log >= REJECT_LOG_PERIOD:
            self._last_reject_log = now
            self.get_logger().warning(self._last_reject + f" ({self._rejected} rejected so far)")

    def _on_actuator_command(self, msg: ActuatorCommand) -> None:
        if self.cycle is None:
            return
        try:
            self.cycle.command_actuators(list(msg.actuator_lengths), msg.velocity_limit,
                                         self._age(msg.header, ACTUATORS))
        except CommandRejected as exc:
            self._reject("ActuatorCommand", exc)

    def _on_load_command(self, msg: LoadCommand) -> None:
        if self.cycle is None:
            return
        try:
            target = self.cycle.command_load(int(msg.mode), list(msg.torque), list(msg.leg_targets),
                                             self._age(msg.header, LOAD_UNIT))
            values = [] if target.values is None else [round(float(v), 6) for v in target.values]
            self.get_logger().info(f"load unit: {target.mode} {values}")
        except CommandRejected as exc:
            self._reject("LoadCommand", exc)

    def _on_recover(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if self.cycle is None or not self.cycle.running:
            response.success, response.message = False, "driver not active"
            return response
        try:
            response.message = self.cycle.recover()
            response.success = True
            self._fault_logged = ""
            self.get_logger().info(response.message)
        except DriverFault as exc:
            response.success, response.message = False, str(exc)
            self.get_logger().error(f"recover refused: {exc}")
        return response

    def _on_fault(self, reason: str) -> None:
        # Called in the cycle thread: only log (the cycle's own log line goes to /rosout as well).
        if reason != self._fault_logged:
            self._fault_logged = reason
            self.get_logger().error(f"FAULT, every drive quick-stopped: {reason}")

    # ---- publishing -----------------------------------------------------------------------------
    def _publish_state(self) -> None:
        if self.cycle is None or not self.context.ok():      # shutting down: nothing to publish to
            return
        snap = self.cycle.snapshot()
        now = self.get_clock().now().to_msg()
        self._rig_state_msg = build_rig_state(snap, now, self._rig_state_msg)
        self._authority_fields(self._rig_state_msg)
        self.rig_state_pub.publish(self._rig_state_msg)
        joints = build_joint_state(snap, now)
        if joints is not None:
            self.joint_pub.publish(joints)

    def _publish_diagnostics(self) -> None:
        if self.cycle is None or not self.context.ok():
            return
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = build_diagnostics(self.cycle.snapshot(), self.bus.cfg, self.bus.load, self.limits,
                                       self._rejected, self._last_reject)
        held = self._authority_fields(RigState())
        arr.status[0].values += [KeyValue(key="command_authority_actuators", value=held.command_authority),
                                 KeyValue(key="command_authority_load_unit", value=held.load_unit_authority),
                                 KeyValue(key="commands_rejected_authority",
                                          value=str(held.commands_rejected_authority))]
        self.diag_pub.publish(arr)

    def _authority_fields(self, msg: RigState) -> RigState:
        """RigState's authority holders and rejection counts (driver.authority)."""
        now = time.monotonic()
        msg.command_authority = self.authority.holder(ACTUATORS, now)
        msg.load_unit_authority = self.authority.holder(LOAD_UNIT, now)
        msg.commands_rejected = self._rejected
        msg.commands_rejected_authority = self.authority.rejected
        return msg


class _RosLogHandler(logging.Handler):
    """Python logging of vsm_control (canbus, cycle, bring-up) to the node's rclpy logger."""

    def __init__(self, node: LifecycleNode):
        super().__init__(logging.INFO)
        self._logger = node.get_logger()

    def emit(self, record: logging.LogRecord) -> None:
        if record.name == "vsm_control.driver.cycle" and record.levelno >= logging.ERROR \
                and record.getMessage().startswith("driver FAULT"):
            return                          # the node logs faults itself (_on_fault)
        text = f"[{record.name}] {record.getMessage()}"
        if record.exc_info and record.exc_info[1] is not None:
            text += f": {describe(record.exc_info[1])}"
        if record.levelno >= logging.ERROR:
            self._logger.error(text)
        elif record.levelno >= logging.WARNING:
            self._logger.warning(text)
        else:
            self._logger.info(text)


class _SignalStop:
    """SIGINT / SIGTERM handlers that only note the signal: the main loop then shuts the node down
    while its context is still valid (rclpy's own handlers invalidate it first, so every log line
    of the shutdown failed to reach /rosout)."""

    def __init__(self):
        self.received: int | None = None
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._note)

    def _note(self, signum, frame) -> None:
        self.received = signum


def _autostart(node: DriverNode) -> int:
    """Configure, then activate; on a failure one error line and exit status 1 (no traceback)."""
    for transition_id, name in ((Transition.TRANSITION_CONFIGURE, "configure"),
                                (Transition.TRANSITION_ACTIVATE, "activate")):
        ok, reason = lifecycle_guard.trigger(node, transition_id)
        if not ok:
            # The failed transition has logged its cause (interface, channel, error) just before.
            why = "" if node.last_failure else f" ({reason})"
            node.get_logger().error(f"autostart: {name} failed{why}; exiting with status 1")
            return 1
    return 0


def main(args=None) -> int:
    exit_unless_secure(args if args is not None else sys.argv)     # never run unsecured when asked to be secure
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = _SignalStop()
    node = DriverNode()
    library_log = logging.getLogger("vsm_control")
    handler = _RosLogHandler(node)
    library_log.setLevel(logging.INFO)
    library_log.addHandler(handler)
    library_log.propagate = False
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    status = 0
    try:
        if node.get_parameter("autostart").value:
            status = _autostart(node)
        while status == 0 and stop.received is None and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_POLL)
        if stop.received is not None:
            node.get_logger().info(f"{signal.Signals(stop.received).name} received: shutting down")
    finally:
        # Drives quick-stopped and disabled whatever happened, logged while the context is valid.
        if node._state_machine.current_state[1] != "finalized":
            ok, reason = lifecycle_guard.trigger(node, label="shutdown")
            if not ok:
                node.get_logger().warning(f"shutdown transition: {reason}")
        node.safe_stop()
        library_log.removeHandler(handler)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == "__main__":
    sys.exit(main())
