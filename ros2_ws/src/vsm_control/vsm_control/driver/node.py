"""ROS 2 lifecycle node `vsm_driver`: the only thing that moves the rig's hardware.

Lifecycle (ros2 lifecycle set /vsm_driver <transition>):
  configure   open the CAN bus (interface/channel/bitrate parameters), refuse an overloaded bus
              configuration, check every device (heartbeat, identity over SDO), write heartbeat
              times, PDO mappings, modes of operation and software position limits. Nothing enabled.
  activate    NMT operational, SYNC cycle thread started, every CiA 402 drive to OPERATION ENABLED
              with its target at its measured position.
  deactivate  quick stop, then disable voltage; cycle stopped; NMT pre-operational.
  cleanup     close the bus.    shutdown: from any state, the same in order.
Topics (relative names: a namespace moves them), QoS reliable, depth 1 (commands) / 10 (state):
  sub  vsm/actuator_command  vsm_interfaces/ActuatorCommand   targets q_a [m]
  sub  vsm/load_command      vsm_interfaces/LoadCommand       load unit (hold / torque / leg position / leg force)
  pub  vsm/rig_state         vsm_interfaces/RigState          at rig_state_rate
  pub  /joint_states         sensor_msgs/JointState           ankle_pitch, ankle_roll [rad], leg_1..3 = q_a [m]
  pub  /diagnostics          diagnostic_msgs/DiagnosticArray  per device and the bus, at diagnostics_rate
  srv  vsm/recover           std_srvs/Trigger                 clear a fault, re-enable at the measured positions
The cycle (vsm_control.driver.cycle) runs in its own thread; this node only moves data between
ROS and it. The state topics are published from a thread the cycle wakes (every n-th cycle, right
after its RPDOs: vsm_control.driver.publishing), so publishing never competes with the next SYNC. With `simulate:=true` the node starts vsm_sim's simulated devices in this process on
the same (virtual) bus: the driver's code path does not change.
"""
from __future__ import annotations

import logging
import math
import sys

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from vsm_control import topics
from vsm_control.canbus import cia402
from vsm_control.canbus.busload import BusOverloadError
from vsm_control.canbus.config import BusConfigError, load_bus_config
from vsm_control.canbus.devices import DeviceConfigurationError
from vsm_control.canbus.network import RigBus
from vsm_control.driver.cycle import FAULT, CycleSnapshot, DriverCycle, DriverFault
from vsm_control.driver.publishing import CyclePublisher
from vsm_control.driver.safety import CommandRejected, load_safety_limits
from vsm_control.model.params import load_params
from vsm_interfaces.msg import ActuatorCommand, DriveState, LoadCommand, RigState

JOINT_NAMES = ["ankle_pitch", "ankle_roll", "leg_1", "leg_2", "leg_3"]     # urdf/vsm_rig.urdf
NAN3 = [math.nan] * 3
NAN2 = [math.nan] * 2
REJECT_LOG_PERIOD = 1.0            # [s] throttle of the rejected-command log line
WARN_COMPLETE_FRACTION = 0.99      # below this share of complete cycles the bus state is WARNING


def cycles_per_publication(rate: float, cycle_period: float) -> int:
    """Driver cycles between two publications: the fewest that keep the rate at most `rate` [Hz]
    (at least 1: at most once a cycle)."""
    return max(1, math.ceil(1.0 / (rate * cycle_period) - 1e-9))


def _descriptor(description: str, read_only: bool = True, lo: float | None = None, hi: float | None = None,
                integer: bool = False) -> ParameterDescriptor:
    d = ParameterDescriptor(description=description, read_only=read_only)
    if lo is not None and integer:
        d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    elif lo is not None:
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi)]
    return d


class DriverNode(LifecycleNode):
    def __init__(self, **kwargs):
        super().__init__("vsm_driver", **kwargs)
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
        self.declare_parameter("rig_config", "", _descriptor("rig parameter YAML; empty: config/rig.yaml"))
        self.declare_parameter("rig_state_rate", 0.0, _descriptor(
            "RigState and /joint_states rate [Hz]; 0: config/driver.yaml", lo=0.0, hi=500.0))
        self.declare_parameter("diagnostics_rate", 0.0, _descriptor(
            "/diagnostics rate [Hz]; 0: config/driver.yaml", lo=0.0, hi=50.0))
        self.declare_parameter("simulate", False, _descriptor(
            "start vsm_sim's simulated devices in this process on the same bus (a test backend)"))
        self.declare_parameter("sim_model", "quasistatic", _descriptor(
            "simulated rig model: quasistatic (vsm_sim.quasistatic_rig) or dynamic (vsm_sim.physics)"))
        self.declare_parameter("sim_sensor_noise", False, _descriptor(
            "simulated sensors with the noise/quantisation of config/sim.yaml"))
        self.declare_parameter("autostart", False, _descriptor("configure and activate at start-up"))
        self.bus: RigBus | None = None
        self.cycle: DriverCycle | None = None
        self.sim = None
        self.limits = None
        self._entities = []
        self._publisher: CyclePublisher | None = None
        self._rejected = 0
        self._last_reject = ""
        self._last_reject_log = -math.inf
        self._fault_logged = ""
        self._rig_state_msg: RigState | None = None

    # ---- lifecycle ---------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        p = self.get_parameter
        try:
            cfg = load_bus_config(p("bus_config").value or None)
            overrides = {k: v for k, v in (("interface", p("interface").value), ("channel", p("channel").value),
                                           ("bitrate", int(p("bitrate").value)),
                                           ("cycle_period", float(p("cycle_period").value)),
                                           ("feedback_missed_cycles", int(p("feedback_missed_cycles").value)),
                                           ("heartbeat_timeout", float(p("heartbeat_timeout").value))) if v}
            cfg = cfg.with_overrides(**overrides) if overrides else cfg
            params = load_params(p("rig_config").value or None)
            self.limits = load_safety_limits(p("driver_config").value or None, params)
            if p("simulate").value:
                self.sim = self._start_simulator(cfg, params)
            self.bus = RigBus(cfg)              # refuses an overloaded configuration
            self.bus.open()
            self.bus.configure(self.limits.vsm_position_limits, self.limits.load_position_limits)
            self.cycle = DriverCycle(self.bus, self.limits)
            self.cycle.fault_listeners.append(self._on_fault)
        except (BusConfigError, BusOverloadError, DeviceConfigurationError, ValueError, OSError, ImportError) as exc:
            self.get_logger().error(f"configure failed: {exc}")
            self._release()
            return TransitionCallbackReturn.FAILURE
        except Exception as exc:  # python-can / canopen errors of the interface
            self.get_logger().error(f"configure failed: {type(exc).__name__}: {exc}")
            self._release()
            return TransitionCallbackReturn.FAILURE
        self._create_ros_entities()
        self.get_logger().info(f"configured on {cfg.interface}:{cfg.channel}: {self.bus.load.describe()}")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self.bus.start_nodes()
            self.cycle.start()
            try:
                self.cycle.enable()
            except DriverFault as exc:
                if self.cycle.state != FAULT:
                    raise
                # A fault latched before this session (e.g. the drives tripped when the previous
                # driver process died and SYNC stopped). Activate is the operator's explicit enable:
                # clear it the way recover does, only if its cause is gone, re-synchronised.
                self.get_logger().warning(f"fault latched at activation ({exc}); clearing it as recover would")
                self.cycle.recover()
        except (DriverFault, Exception) as exc:
            self.get_logger().error(f"activate failed: {exc}")
            self._stop_cycle()
            return TransitionCallbackReturn.FAILURE
        self._fault_logged = ""
        self.get_logger().info("drives enabled: OPERATION ENABLED, SYNC cycle running")
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_cycle()
        self.get_logger().info("drives quick-stopped and disabled")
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
        if self.cycle is not None and self.cycle.running:
            try:
                self.cycle.disable()
            except DriverFault as exc:
                self.get_logger().error(f"disable: {exc}")
            self.cycle.stop()
            try:
                self.bus.stop_nodes()
            except Exception as exc:  # bus already gone
                self.get_logger().warning(f"NMT pre-operational not sent: {exc}")

    def _release(self) -> None:
        if self.cycle is not None:
            self.cycle.stop()
        self.cycle = None
        if self.bus is not None:
            self.bus.close()
        self.bus = None
        if self.sim is not None:
            self.sim.stop()
        self.sim = None

    def _start_simulator(self, cfg, params):
        import can                                           # test backend only: imported when asked
        from vsm_sim.devices import SimRig

        if self.get_parameter("sim_model").value == "dynamic":
            from vsm_sim.physics import DynamicRig
            model = DynamicRig(params=params)
        else:
            from vsm_sim.quasistatic_rig import QuasiStaticRig
            model = QuasiStaticRig(params)
        sensors = None
        if self.get_parameter("sim_sensor_noise").value:
            from vsm_sim.sensors import RigSensors
            sensors = RigSensors.from_file()
        sim = SimRig(cfg, model, bus=can.Bus(interface=cfg.interface, channel=cfg.channel, bitrate=cfg.bitrate),
                     sensors=sensors)
        self.get_logger().info(f"simulated rig ({type(model).__name__}) on {cfg.interface}:{cfg.channel}")
        return sim.start()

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
            ("sub", self.create_subscription(LoadCommand, topics.LOAD_COMMAND, self._on_load_command, topics.COMMAND_QOS)),
            ("srv", self.create_service(Trigger, topics.RECOVER, self._on_recover)),
        ]
        # Published from a thread woken by the cycle (vsm_control.driver.publishing), not by timers.
        period = self.cycle.period
        state_every, diag_every = cycles_per_publication(rate, period), cycles_per_publication(diag_rate, period)
        self._publisher = CyclePublisher()
        self._publisher.add(self.cycle, "rig_state", state_every, self._publish_state)
        self._publisher.add(self.cycle, "diagnostics", diag_every, self._publish_diagnostics)
        self._publisher.start()
        self.get_logger().info(f"publishing RigState and /joint_states every {state_every} cycles "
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
    def _age(self, stamp) -> float:
        """[s] since the command's header stamp; a zero stamp counts as malformed."""
        if stamp.sec == 0 and stamp.nanosec == 0:
            raise CommandRejected("header.stamp not set")
        age = (self.get_clock().now().nanoseconds - (stamp.sec * 1_000_000_000 + stamp.nanosec)) * 1e-9
        if age < -self.limits.max_command_age:
            raise CommandRejected(f"header.stamp {-age:.3f} s in the future")
        return max(age, 0.0)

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
            self.cycle.command_actuators(list(msg.actuator_lengths), msg.velocity_limit, self._age(msg.header.stamp))
        except CommandRejected as exc:
            self._reject("ActuatorCommand", exc)

    def _on_load_command(self, msg: LoadCommand) -> None:
        if self.cycle is None:
            return
        try:
            target = self.cycle.command_load(int(msg.mode), list(msg.torque), list(msg.leg_targets),
                                             self._age(msg.header.stamp))
            self.get_logger().info(f"load unit: {target.mode} "
                                   f"{[] if target.values is None else [round(v, 6) for v in target.values]}")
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
        if self.cycle is None or not self.context.ok():      # shutting down (Ctrl-C): nothing to publish to
            return
        snap = self.cycle.snapshot()
        now = self.get_clock().now().to_msg()
        self._rig_state_msg = build_rig_state(snap, now, self._rig_state_msg)
        self.rig_state_pub.publish(self._rig_state_msg)
        joints = build_joint_state(snap, now)
        if joints is not None:
            self.joint_pub.publish(joints)

    def _publish_diagnostics(self) -> None:
        if self.cycle is None or not self.context.ok():
            return
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = build_diagnostics(self.cycle.snapshot(), self.bus, self.limits, self._rejected,
                                       self._last_reject)
        self.diag_pub.publish(arr)


class _RosLogHandler(logging.Handler):
    """Python logging of vsm_control (canbus, cycle) to the node's rclpy logger."""

    def __init__(self, node: LifecycleNode):
        super().__init__(logging.INFO)
        self._logger = node.get_logger()

    def emit(self, record: logging.LogRecord) -> None:
        if record.name == "vsm_control.driver.cycle" and record.levelno >= logging.ERROR \
                and record.getMessage().startswith("driver FAULT"):
            return                          # the node logs faults itself (_on_fault)
        text = f"[{record.name}] {record.getMessage()}"
        if record.exc_info and record.exc_info[1] is not None:
            text += f": {type(record.exc_info[1]).__name__}: {record.exc_info[1]}"
        if record.levelno >= logging.ERROR:
            self._logger.error(text)
        elif record.levelno >= logging.WARNING:
            self._logger.warning(text)
        else:
            self._logger.info(text)


# ---- messages from a cycle snapshot (also used by bench/bench_driver.py) -------------------------
def bus_state(snap: CycleSnapshot) -> int:
    if snap.state == FAULT:
        return RigState.BUS_FAULT
    if snap.complete_fraction < WARN_COMPLETE_FRACTION or snap.warnings:
        return RigState.BUS_WARNING
    return RigState.BUS_OK


def build_joint_state(snap: CycleSnapshot, stamp) -> JointState | None:
    """ankle_pitch, ankle_roll [rad] and leg_1..3 = q_a [m] (urdf/vsm_rig.urdf); effort = leg force [N]."""
    m = snap.measurement
    if m is None:
        return None
    js = JointState()
    js.header.stamp = stamp
    js.name = JOINT_NAMES
    js.position = [float(m.pose[0]), float(m.pose[1])] + [float(v) for v in m.actuator_positions]
    js.velocity = [math.nan, math.nan] + [float(v) for v in snap.actuator_velocities]
    js.effort = [math.nan, math.nan] + [float(v) for v in m.leg_forces]
    return js


def build_rig_state(snap: CycleSnapshot, stamp, msg: RigState | None = None) -> RigState:
    """RigState of a snapshot; pass the previous message to refill it (rclpy serialises on
    publish, so one instance can be reused: message construction is a large part of the cost)."""
    msg = RigState() if msg is None else msg
    msg.header.stamp = stamp
    msg.header.frame_id = "base_link"
    m, est = snap.measurement, snap.spring
    if m is not None:
        msg.actuator_positions = [float(v) for v in m.actuator_positions]
        msg.actuator_velocities = [float(v) for v in snap.actuator_velocities]
        msg.leg_forces = [float(v) for v in m.leg_forces]
        msg.pitch, msg.roll = float(m.pose[0]), float(m.pose[1])
        msg.load_unit_positions = [float(v) for v in m.load_positions] if len(m.load_positions) == 2 else NAN2
        msg.load_unit_forces = [float(v) for v in m.load_forces] if len(m.load_forces) == 2 else NAN2
    else:
        msg.actuator_positions = msg.actuator_velocities = msg.leg_forces = NAN3
        msg.pitch = msg.roll = math.nan
        msg.load_unit_positions = msg.load_unit_forces = NAN2
    msg.spring_deflections = [float(v) for v in est.deflections] if est is not None else NAN3
    msg.chamber_pressures_max = [float(v) for v in est.pressures_max] if est is not None else NAN3
    if len(msg.drives) != len(snap.drives):
        msg.drives = [DriveState() for _ in snap.drives]
    for ds, d in zip(msg.drives, snap.drives):
        ds.name, ds.node_id = d.name, d.node_id
        ds.state = cia402.STATE_CODES.get(d.state, 0)
        ds.statusword, ds.last_emcy_code = d.statusword, d.last_emcy_code
        ds.position, ds.velocity, ds.target = float(d.position), float(d.velocity), float(d.target)
    msg.bus_state = bus_state(snap)
    msg.fault_reason = snap.fault_reason
    msg.enabled = snap.enabled
    msg.holding = snap.holding
    msg.cycle_counter = snap.cycle_counter
    msg.cycle_complete_fraction = float(snap.complete_fraction)
    return msg


def build_diagnostics(snap: CycleSnapshot, bus: RigBus, limits, rejected: int = 0,
                      last_rejected: str = "") -> list[DiagnosticStatus]:
    """One status for the bus/driver, one per drive (state, EMCY, heartbeat), one for the sensors
    (freshness, heartbeat). ERROR in FAULT (message = the reason), WARN on missed feedback."""
    cfg = bus.cfg
    out = []
    faulted = snap.state == FAULT

    def status(name, hw, level, message, values):
        s = DiagnosticStatus(name=f"vsm_driver: {name}", hardware_id=hw, level=level, message=message)
        s.values = [KeyValue(key=k, value=str(v)) for k, v in values]
        out.append(s)

    load = bus.load
    bus_level = DiagnosticStatus.ERROR if faulted else (
        DiagnosticStatus.WARN if bus_state(snap) == RigState.BUS_WARNING else DiagnosticStatus.OK)
    status("bus", f"{cfg.interface}:{cfg.channel}", bus_level,
           f"FAULT: {snap.fault_reason}" if faulted else snap.state,
           [("driver_state", snap.state), ("fault_reason", snap.fault_reason), ("bitrate", cfg.bitrate),
            ("cycle_period_s", cfg.cycle_period), ("bus_load_fraction", f"{snap.bus_load:.3f}"),
            ("worst_cycle_fraction", f"{load.worst_cycle_fraction:.3f}" if load else "unchecked"),
            ("cycle_complete_fraction", f"{snap.complete_fraction:.4f}"), ("cycles", snap.cycles),
            ("incomplete_cycles", snap.incomplete_cycles), ("overruns", snap.overruns),
            ("error_frames_recent", snap.error_frames_recent), ("error_frames_total", snap.error_frames_total),
            ("send_errors", snap.send_errors), ("holding", snap.holding),
            ("commands_rejected", rejected), ("last_rejected", last_rejected),
            ("warnings", "; ".join(snap.warnings))])
    for d in snap.drives:
        hb_ok = d.heartbeat_age <= cfg.heartbeat_timeout
        emcy = snap.emcy.get(d.name, "")
        if d.state in (cia402.FAULT, cia402.FAULT_REACTION_ACTIVE) or not hb_ok:
            level, message = DiagnosticStatus.ERROR, d.state if hb_ok else "heartbeat lost"
        elif faulted:
            level, message = DiagnosticStatus.ERROR, f"{d.state} (driver FAULT: {snap.fault_reason})"
        elif snap.enabled and d.state != cia402.OPERATION_ENABLED:
            level, message = DiagnosticStatus.WARN, d.state
        else:
            level, message = DiagnosticStatus.OK, d.state
        status(d.name, f"CANopen node {d.node_id}", level, message,
               [("state", d.state), ("statusword", f"0x{d.statusword:04X}"), ("mode_of_operation", d.mode),
                ("last_emcy", emcy or "none"), ("heartbeat_age_s", f"{d.heartbeat_age:.3f}"),
                ("position_m", f"{d.position:.6f}"), ("velocity_m_s", f"{d.velocity:.5f}"),
                ("target", f"{d.target:.6f}")])
    module = bus.module
    age = snap.heartbeat_ages.get(module.name, math.inf)
    stale = snap.sensor_age > limits.stale_sensor_age
    if age > cfg.heartbeat_timeout:
        level, message = DiagnosticStatus.ERROR, "heartbeat lost"
    elif faulted:
        level, message = DiagnosticStatus.ERROR, f"driver FAULT: {snap.fault_reason}"
    elif stale:
        level, message = DiagnosticStatus.WARN, f"sensor data {snap.sensor_age * 1e3:.1f} ms old"
    else:
        level, message = DiagnosticStatus.OK, "sensors fresh"
    values = [("sensor_age_s", f"{snap.sensor_age:.4f}"), ("heartbeat_age_s", f"{age:.3f}"),
              ("last_emcy", snap.emcy.get(module.name, "none"))]
    m = snap.measurement
    if m is not None:
        values += [(f"leg_force_{i + 1}_N", f"{f:.1f}") for i, f in enumerate(m.leg_forces)]
        values += [("pitch_rad", f"{m.pose[0]:.5f}"), ("roll_rad", f"{m.pose[1]:.5f}")]
    status(module.name, f"CANopen node {module.node_id}", level, message, values)
    return out


def main(args=None) -> int:
    rclpy.init(args=args)
    node = DriverNode()
    library_log = logging.getLogger("vsm_control")
    library_log.setLevel(logging.INFO)
    library_log.addHandler(_RosLogHandler(node))
    library_log.propagate = False
    try:
        if node.get_parameter("autostart").value:
            node.trigger_configure()
            node.trigger_activate()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.safe_stop()                 # drives quick-stopped and disabled whatever happened
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
