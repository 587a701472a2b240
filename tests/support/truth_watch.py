"""The simulated rig's own truth in a test (vsm_sim/true_state, vsm_interfaces/SimTruth): the largest
true leg force, chamber pressure, actuator speed, the actuator and pose extremes, and every
non-finite value published on RigState / ControllerState. Attach to a RigSystem (it is its node);
`direct_commands` adds the publishers a test uses to command the driver without the controller.
Units SI: m, m/s, N, Pa absolute, rad.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from vsm_control import topics
from vsm_control.authority_client import claim
from vsm_interfaces.msg import ActuatorCommand, ControllerState, LoadCommand, RigState, SimTruth
from vsm_interfaces.srv import CommandAuthority
from vsm_sim.true_state import TRUE_STATE_TOPIC

CLAIM_TIMEOUT = 20.0     # [s] for the driver's answer to a command-authority claim
CLAIM_RETRY = 0.5        # [s] RigState shows a new holder one message after the grant


@dataclass
class TruthExtremes:
    force: np.ndarray = field(default_factory=lambda: np.zeros(3))        # max |F_i| [N]
    pressure: np.ndarray = field(default_factory=lambda: np.zeros(3))     # max chamber pressure [Pa]
    speed: np.ndarray = field(default_factory=lambda: np.zeros(3))        # max |dq_a/dt| [m/s]
    q_min: np.ndarray = field(default_factory=lambda: np.full(3, math.inf))
    q_max: np.ndarray = field(default_factory=lambda: np.full(3, -math.inf))
    pose_min: np.ndarray = field(default_factory=lambda: np.full(2, math.inf))
    pose_max: np.ndarray = field(default_factory=lambda: np.full(2, -math.inf))
    load_force: np.ndarray = field(default_factory=lambda: np.zeros(2))   # max |f_lu| [N]
    messages: int = 0
    non_finite: int = 0

    def add(self, m: SimTruth) -> None:
        vals = [m.peak_abs_leg_forces, m.peak_chamber_pressures, m.peak_abs_actuator_speeds,
                m.actuator_positions_min, m.actuator_positions_max, m.pose_min, m.pose_max,
                m.peak_abs_load_unit_forces]
        if not all(np.all(np.isfinite(v)) for v in vals):
            self.non_finite += 1
        self.force = np.fmax(self.force, m.peak_abs_leg_forces)
        self.pressure = np.fmax(self.pressure, m.peak_chamber_pressures)
        self.speed = np.fmax(self.speed, m.peak_abs_actuator_speeds)
        self.q_min = np.fmin(self.q_min, m.actuator_positions_min)
        self.q_max = np.fmax(self.q_max, m.actuator_positions_max)
        self.pose_min, self.pose_max = np.fmin(self.pose_min, m.pose_min), np.fmax(self.pose_max, m.pose_max)
        self.load_force = np.fmax(self.load_force, m.peak_abs_load_unit_forces)
        self.messages += 1

    def summary(self) -> str:
        return (f"true maxima over {self.messages} messages: |F| {np.round(self.force, 1).tolist()} N, "
                f"p {np.round(self.pressure / 1e5, 3).tolist()} bar, "
                f"|v| {np.round(self.speed * 1e3, 2).tolist()} mm/s, "
                f"q_a [{np.round(self.q_min, 5).tolist()}, {np.round(self.q_max, 5).tolist()}] m, "
                f"pose [{np.round(self.pose_min, 4).tolist()}, {np.round(self.pose_max, 4).tolist()}] rad, "
                f"load |f| {np.round(self.load_force, 1).tolist()} N")

    def violations(self, limits) -> list[str]:
        """What crossed the rig's limits (`limits`: vsm_control.driver.safety.SafetyLimits)."""
        out = []
        if self.non_finite:
            out.append(f"{self.non_finite} true-state messages with a non-finite value")
        if np.max(self.force) > limits.max_leg_force:
            out.append(f"true leg force {np.max(self.force):.1f} N > {limits.max_leg_force:g} N")
        if np.max(self.pressure) > limits.max_chamber_pressure:
            out.append(f"true chamber pressure {np.max(self.pressure) / 1e5:.3f} bar > "
                       f"{limits.max_chamber_pressure / 1e5:g} bar")
        if np.max(self.load_force) > limits.load_max_force:
            out.append(f"true load-unit force {np.max(self.load_force):.1f} N > {limits.load_max_force:g} N")
        if np.any(self.q_min < limits.actuator_min - 1e-6) or np.any(self.q_max > limits.actuator_max + 1e-6):
            out.append(f"actuator outside its stroke: [{self.q_min.tolist()}, {self.q_max.tolist()}]")
        if np.max(self.speed) > limits.vsm_velocity_limit * 1.05:
            out.append(f"actuator speed {np.max(self.speed):.4f} m/s > {limits.vsm_velocity_limit:g} m/s")
        for k, (name, (lo, hi)) in enumerate((("pitch", limits.pitch_range), ("roll", limits.roll_range))):
            if self.pose_min[k] < lo or self.pose_max[k] > hi:
                out.append(f"{name} [{self.pose_min[k]:.4f}, {self.pose_max[k]:.4f}] rad outside [{lo:.4f}, {hi:.4f}]")
        return out


class TruthWatch:
    """Subscriptions of a RigSystem node: SimTruth extremes, NaN on RigState / ControllerState,
    the driver's fault reasons as they were published."""

    def __init__(self, node):
        self.node = node
        self.extremes = TruthExtremes()
        self.last: SimTruth | None = None
        self.nan_rig_states = 0
        self.nan_controller_states = 0
        self._setpoint_in_force = False
        self.fault_reasons: list[str] = []
        self.clamps: set[str] = set()
        node.create_subscription(SimTruth, TRUE_STATE_TOPIC, self._on_truth, 100)
        node.create_subscription(RigState, topics.RIG_STATE, self._on_rig_state, topics.MONITOR_QOS)
        node.create_subscription(ControllerState, topics.CONTROLLER_STATE, self._on_controller_state,
                                 topics.MONITOR_QOS)

    def reset(self) -> None:
        self.extremes = TruthExtremes()
        self.fault_reasons.clear()
        self.clamps.clear()

    def _on_truth(self, msg: SimTruth) -> None:
        self.last = msg
        self.extremes.add(msg)

    def _on_rig_state(self, msg: RigState) -> None:
        # NaN is allowed only where no value exists yet (no feedback): never in an enabled rig's state
        numbers = list(msg.actuator_positions) + list(msg.leg_forces) + [msg.pitch, msg.roll] + \
            list(msg.load_unit_positions) + list(msg.load_unit_forces) + list(msg.actuator_velocities)
        if msg.enabled and not all(math.isfinite(v) for v in numbers):
            self.nan_rig_states += 1
        if msg.fault_reason and (not self.fault_reasons or self.fault_reasons[-1] != msg.fault_reason):
            self.fault_reasons.append(msg.fault_reason)
        self.clamps.update(msg.soft_limit_clamped)

    def _on_controller_state(self, msg: ControllerState) -> None:
        # The setpoint in force has a NaN pose until the first valid one (ControllerState.msg);
        # a NaN after a finite one is a NaN the controller accepted.
        sp = msg.setpoint
        finite = all(math.isfinite(v) for v in (sp.pitch, sp.roll))
        self._setpoint_in_force = self._setpoint_in_force or finite
        if self._setpoint_in_force and not finite:
            self.nan_controller_states += 1


class DirectCommands:
    """ActuatorCommand / LoadCommand publishers of a test node (the test stands in for a controller):
    it claims each resource's command authority before its first command to it, and again whenever
    RigState shows another holder or none (e.g. after the driver's deactivate), and names itself
    (header.frame_id) in every command."""

    def __init__(self, node):
        self.node = node
        self.client_id = node.get_fully_qualified_name()
        self.actuator_pub = node.create_publisher(ActuatorCommand, topics.ACTUATOR_COMMAND, topics.COMMAND_QOS)
        self.load_pub = node.create_publisher(LoadCommand, topics.LOAD_COMMAND, topics.COMMAND_QOS)
        self._claimed_at = {}
        self.claim_timeout = CLAIM_TIMEOUT

    def _hold(self, resource: int, holder: str) -> None:
        """Claim `resource` unless RigState (`holder`: its field for it) shows this node holding it;
        at most once per CLAIM_RETRY while the RigState still shows the old holder."""
        now = time.monotonic()
        if holder == self.client_id or now - self._claimed_at.get(resource, -math.inf) < CLAIM_RETRY:
            return
        self._claimed_at[resource] = now          # a refused or unanswered claim is retried after CLAIM_RETRY too
        claim(self.node, self.client_id, resource, self.node.spin, self.claim_timeout)

    def _holder(self, field: str) -> str:
        rs = getattr(self.node, "rig_state", None)
        return getattr(rs, field) if rs is not None else ""

    def actuators(self, lengths, velocity_limit: float = 0.0, stamp=None, claim_first: bool = True) -> None:
        """`claim_first` False: send without claiming (a test of the authority itself)."""
        if claim_first:
            self._hold(CommandAuthority.Request.RESOURCE_ACTUATORS, self._holder("command_authority"))
        cmd = ActuatorCommand()
        cmd.header.stamp = stamp if stamp is not None else self.node.get_clock().now().to_msg()
        cmd.header.frame_id = self.client_id
        cmd.actuator_lengths = [float(v) for v in lengths]
        cmd.velocity_limit = float(velocity_limit)
        self.actuator_pub.publish(cmd)

    def load(self, mode: int, torque=(0.0, 0.0), leg_targets=(0.0, 0.0), stamp=None, claim_first: bool = True) -> None:
        if claim_first:
            self._hold(CommandAuthority.Request.RESOURCE_LOAD_UNIT, self._holder("load_unit_authority"))
        cmd = LoadCommand()
        cmd.header.stamp = stamp if stamp is not None else self.node.get_clock().now().to_msg()
        cmd.header.frame_id = self.client_id
        cmd.mode = int(mode)
        cmd.torque = [float(v) for v in torque]
        cmd.leg_targets = [float(v) for v in leg_targets]
        self.load_pub.publish(cmd)


def absolute_encoder_bus_config(log_dir) -> str:
    """config/can_bus.yaml with homing.position_sensing absolute, written into `log_dir`: the drives'
    positions are taken as referenced (the ideal truth has no encoder offsets), no homing at activate.
    Homing has its own tests (tests/test_commissioning_integration.py); its SDOs time out now and then
    on the loaded test machine, which would fail these tests for a reason that is not theirs."""
    import yaml
    from vsm_control.config import config_path, load_yaml
    raw = load_yaml(config_path("can_bus.yaml"))
    raw["homing"]["position_sensing"] = "absolute"
    path = log_dir / "can_bus_absolute.yaml"
    path.write_text(yaml.safe_dump(raw))
    eds = log_dir / "eds"                    # the EDS files are named relative to the bus file
    if not eds.exists():
        eds.symlink_to(config_path("can_bus.yaml").parent / "eds", target_is_directory=True)
    return str(path)


def start_system(system, controller: bool = True, attempts: int = 8, absolute: bool = True) -> None:
    """RigSystem.start with the driver's bring-up retried (a configure SDO can time out on the loaded
    machine, which fails that transition cleanly); `absolute`: no homing (absolute_encoder_bus_config)."""
    from support.rig_system import STARTUP_TIMEOUT
    from vsm_bringup.system import remote_rig_driver_process
    if absolute:
        system.driver = remote_rig_driver_process(
            system.log_dir, system.port, rig_params=system.rig_params,
            extra=["-p", f"bus_config:={absolute_encoder_bus_config(system.log_dir)}"])
    system.start_rig()
    system.driver.start()
    system.lifecycle.wait_ready(STARTUP_TIMEOUT)
    for attempt in range(attempts):
        try:
            system.lifecycle.bring_up(STARTUP_TIMEOUT)
            break
        except (RuntimeError, TimeoutError) as exc:
            print(f"driver bring-up attempt {attempt + 1} failed: {exc}")
            if attempt == attempts - 1:
                raise
            time.sleep(1.0)          # back off: let the starved rig process catch up
    system.wait(lambda: system.rig_state is not None and system.rig_state.enabled, STARTUP_TIMEOUT, "the rig enabled")
    if controller:
        system.start_controller()
