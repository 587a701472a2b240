"""ROS 2 node `vsm_controller`: stiffness/position setpoints in, actuator commands out.

Topics (relative names, so a namespace or remapping moves them):
  sub  vsm/stiffness_setpoint  vsm_interfaces/StiffnessSetpoint
  sub  vsm/rig_state           vsm_interfaces/RigState            (from the driver)
  pub  vsm/actuator_command    vsm_interfaces/ActuatorCommand     (to the driver)
  pub  vsm/controller_state    vsm_interfaces/ControllerState
  pub  vsm/stiffness_estimate  vsm_interfaces/StiffnessEstimate   (live K identified on the rig)
  srv  vsm/solve_inverse       vsm_interfaces/SolveInverse        (solves, commands nothing)
  cli  vsm/command_authority   vsm_interfaces/CommandAuthority    (claims the actuators at start and when
       RigState shows it does not hold them; commands only while it does; releases on shutdown)
Commands go out only from the control-step timer, at command_rate whatever the setpoint rate: a
setpoint is stamp-checked on arrival and kept (the latest supersedes), validated and acted on at
the next step, so a setpoint flood costs one validation per step. SolveInverse runs in its own
callback group on a second executor thread, so a flood of requests never starves the control step.
Setpoints come only on the topic (stamped: vsm_control.stamps' rule). Parameters configure how the
controller works (objective, rates, margins; `ros2 param describe` gives units and ranges), never
where the ankle goes. All the mechanics are in vsm_control.controller.logic and vsm_control.model.
"""
from __future__ import annotations

import math
import signal
import sys
import time

import numpy as np
import rclpy
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from vsm_control import topics
from vsm_control.controller.branch import BranchConfig, BranchState
from vsm_control.controller import force_params
from vsm_control.controller.estimate_publisher import StiffnessEstimatePublisher
from vsm_control.authority_client import AuthorityClient
from vsm_control.controller.logic import (
    CONFIG_OBJECTIVES, MODE_COMPLIANT, OBJECTIVES, OBJECTIVE_CODES, STATUS_OK,
    ControllerConfig, RigMeasurement, Setpoint, StiffnessController,
)
from vsm_control.model.params import load_params
from vsm_control.security import exit_unless_secure
from vsm_control.stamps import StampRejected, stamp_age
from vsm_interfaces.msg import ActuatorCommand, ControllerState, RigState, StiffnessSetpoint
from vsm_interfaces.srv import CommandAuthority, SolveInverse

# SolveInverse may be called by many clients at once: keep every request (KEEP_ALL, reliable) so a
# flood is answered in turn instead of being dropped by a full history queue and left hanging.
SERVICE_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
STATUS_INVALID_SETPOINT = ControllerState.STATUS_INVALID_SETPOINT


# ROS parameters of BranchConfig, in its field order
BRANCH_PARAMS = ("branch_preload_rate", "branch_switch_rel_advantage", "branch_switch_abs_advantage")


def _float_param(description: str, lo: float, hi: float, read_only: bool = False) -> ParameterDescriptor:
    return ParameterDescriptor(description=description, read_only=read_only,
                               floating_point_range=[FloatingPointRange(from_value=lo, to_value=hi)])


class ControllerNode(Node):
    def __init__(self, **kwargs):
        super().__init__(topics.CONTROLLER_NODE, **kwargs)
        self.declare_parameter("rig_params", "", ParameterDescriptor(
            description="rig parameter YAML in the config/rig.yaml format (e.g. a calibrated one from "
                        "`./vsm calibrate`); empty: rig.yaml from $VSM_CONFIG_DIR or the installed config",
            read_only=True))
        self.declare_parameter("objective", "auto", ParameterDescriptor(
            description=f"default preload objective, one of {list(CONFIG_OBJECTIVES)}; auto: the setpoint's "
                        "stiffness targets decide (both: weighted_fit, one: that axis, none: no_target_objective)"))
        self.declare_parameter("no_target_objective", "min_energy", ParameterDescriptor(
            description="objective of 'auto' for setpoints without stiffness targets: min_energy | min_force",
            read_only=True))
        self.declare_parameter("command_rate", 100.0, _float_param("control step rate [Hz]", 1.0, 500.0, True))
        self.declare_parameter("max_pose_rate", 0.5, _float_param("setpoint ramp [rad/s]", 0.001, 10.0))
        self.declare_parameter("max_actuator_speed", 0.02, _float_param("command ramp per leg [m/s]", 1e-4, 0.5))
        self.declare_parameter("rig_state_timeout", 0.5,
                               _float_param("RigState older than this is stale [s]", 0.01, 10.0))
        self.declare_parameter("limit_margin", 0.9, _float_param(
            "plan within this fraction of the 500 N / 10 bar limits (the driver enforces the full ones) [-]",
            0.1, 1.0, True))
        self.declare_parameter("load_filter_gain", 0.2,
                               _float_param("hold-pose load estimate filter per step [-]", 0.001, 1.0))
        self.declare_parameter("stiffness_weights", [0.0, 0.0], ParameterDescriptor(
            description="weighted_fit weights [w_pitch, w_roll] [(rad/Nm)^2]; [0, 0]: 1/target^2 (relative errors)",
            read_only=True))
        self.declare_parameter("setpoint_max_age", 0.5, _float_param(
            "a StiffnessSetpoint stamped longer ago than this, or this far in the future, is rejected [s]",
            0.01, 10.0))
        force_params.declare(self)

        self.declare_parameter("branch_preload_rate", 800.0, _float_param(
            "preload branch switch: ramp of the commanded internal preload [N/s] (each step an equilibrium)", 1.0, 1e5))
        self.declare_parameter("branch_switch_rel_advantage", 0.3, _float_param(
            "switch to the other preload branch only when the global minimum beats the present branch's "
            "objective by this fraction of it [-]", 0.0, 10.0))
        self.declare_parameter("branch_switch_abs_advantage", 1e-4, _float_param(
            "floor of that advantage [objective units; weighted fit with 1/t^2 weights: squared relative errors]",
            0.0, 1e6))

        config_path = self.get_parameter("rig_params").value or None
        self.params = load_params(config_path)
        weights = tuple(float(w) for w in self.get_parameter("stiffness_weights").value)
        self.logic = StiffnessController(self.params, ControllerConfig(
            objective=self.get_parameter("objective").value,
            no_target_objective=self.get_parameter("no_target_objective").value,
            max_pose_rate=self.get_parameter("max_pose_rate").value,
            max_actuator_speed=self.get_parameter("max_actuator_speed").value,
            rig_state_timeout=self.get_parameter("rig_state_timeout").value,
            load_filter_gain=self.get_parameter("load_filter_gain").value,
            limit_margin=self.get_parameter("limit_margin").value,
            stiffness_weights=weights if any(weights) else None, branch=self._branch_config(),
            force_loop=force_params.loop_config(self)))
        self.estimate = StiffnessEstimatePublisher(self, self.params, force_params.estimator_config(self),
                                                   self.get_parameter("stiffness_estimate_rate").value)
        self.declare_parameter("authority_retry_period", 0.5, _float_param(
            "a refused or unanswered command-authority claim is retried after this long [s]", 0.01, 10.0))
        self.declare_parameter("release_timeout", 1.0, _float_param(
            "on shutdown, wait this long for the driver to confirm the release of the command authority [s]",
            0.0, 10.0, True))
        self._rejections = 0
        self._last_rejection = ""
        self._pending: StiffnessSetpoint | None = None     # the latest stamp-checked setpoint, not yet validated
        self._rig_msg: RigState | None = None
        self.authority = AuthorityClient(self, self.get_fully_qualified_name(),
                                         CommandAuthority.Request.RESOURCE_ACTUATORS)
        self._claimed_at = -math.inf
        self._granted = False      # a claim granted since the last RigState

        self.command_pub = self.create_publisher(ActuatorCommand, topics.ACTUATOR_COMMAND, topics.COMMAND_QOS)
        self.state_pub = self.create_publisher(ControllerState, topics.CONTROLLER_STATE, topics.STATE_QOS)
        self.create_subscription(StiffnessSetpoint, topics.STIFFNESS_SETPOINT, self._on_setpoint, topics.COMMAND_QOS)
        self.create_subscription(RigState, topics.RIG_STATE, self._on_rig_state, topics.STATE_QOS)
        self.create_service(SolveInverse, topics.SOLVE_INVERSE, self._on_solve, qos_profile=SERVICE_QOS)
        self.add_on_set_parameters_callback(self._on_parameters)
        period = 1.0 / self.get_parameter("command_rate").value
        self.create_timer(period, self._on_timer)
        self.get_logger().info(
            f"controller ready: objective {self.logic.config.objective}, {1 / period:.0f} Hz, "
            f"rig config {self.params.source}")

    # -- inputs --------------------------------------------------------------------------------
    def _on_setpoint(self, msg: StiffnessSetpoint) -> None:
        try:
            stamp_age(msg.header.stamp.sec, msg.header.stamp.nanosec, self.get_clock().now().nanoseconds,
                      self.get_parameter("setpoint_max_age").value)
        except StampRejected as exc:
            self._reject(STATUS_INVALID_SETPOINT, str(exc))
            return
        self._pending = msg       # validated at the next control step (one validation per step)

    def _take_setpoint(self) -> None:
        msg, self._pending = self._pending, None
        if msg is None:
            return
        objective = OBJECTIVES.get(int(msg.objective), "") if msg.objective else ""
        if msg.objective and not objective:
            self._reject(STATUS_INVALID_SETPOINT, f"unknown objective code {msg.objective} "
                                                  f"(StiffnessSetpoint.OBJECTIVE_*: 0-{max(OBJECTIVES)})")
            return
        sp = Setpoint(msg.pitch, msg.roll, msg.pitch_stiffness, msg.roll_stiffness,
                      (float(msg.feedforward_torque[0]), float(msg.feedforward_torque[1])), int(msg.mode), objective)
        status, reason = self.logic.set_setpoint(sp)
        if status != STATUS_OK:
            self._reject(status, reason)

    def _reject(self, status: int, reason: str) -> None:
        """Report a rejected setpoint once, at once: its status and reason, with the setpoint in
        force (nothing changes for the rejected one). The next control step reports the state again."""
        self._rejections += 1
        self._last_rejection = _rejection_text(status, reason)
        self.get_logger().warning(f"setpoint rejected: {self._last_rejection}; the last valid setpoint stays in force")
        self._publish_state(status, f"setpoint rejected: {self._last_rejection}", self.logic.setpoint, None,
                            np.full(2, math.nan), 0.0)

    def _on_rig_state(self, msg: RigState) -> None:
        self._rig_msg = msg
        self._granted = False      # from now on RigState.command_authority tells
        self.logic.update_rig(RigMeasurement(
            stamp=time.monotonic(), pose=np.array([msg.pitch, msg.roll]),
            leg_forces=np.array(msg.leg_forces, dtype=float),
            actuator_positions=np.array(msg.actuator_positions, dtype=float),
            enabled=bool(msg.enabled), faulted=msg.bus_state == RigState.BUS_FAULT,
            fault_reason=msg.fault_reason))
        self.estimate.add((msg.pitch, msg.roll), msg.leg_forces, msg.actuator_positions)

    def _branch_config(self, values=None) -> BranchConfig:
        get = (values or {}).get
        return BranchConfig(*(float(get(name, self.get_parameter(name).value)) for name in BRANCH_PARAMS))

    def _on_parameters(self, changed) -> SetParametersResult:
        values = {p.name: p.value for p in changed}
        branch = None
        if any(name in values for name in BRANCH_PARAMS):
            try:
                branch = self._branch_config(values)
            except ValueError as err:
                return SetParametersResult(successful=False, reason=str(err))
        if "objective" in values and values["objective"] not in CONFIG_OBJECTIVES:
            return SetParametersResult(successful=False,
                                       reason=f"objective must be one of {list(CONFIG_OBJECTIVES)}")
        try:
            loop = force_params.changed_loop_config(self.logic.config.force_loop, values)
            estimator = force_params.changed_estimator_config(self.estimate.estimator.config, values)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        for name in ("max_pose_rate", "max_actuator_speed", "rig_state_timeout", "load_filter_gain"):
            if name in values:
                self.logic.with_config(**{name: float(values[name])})
        if "objective" in values:
            self.logic.with_config(objective=values["objective"])
        if branch is not None:
            self.logic.with_config(branch=branch)
        if loop is not None:
            self.logic.with_config(force_loop=loop)
        if estimator is not None:
            self.estimate.set_config(estimator)
        return SetParametersResult(successful=True)

    def _on_solve(self, request: SolveInverse.Request, response: SolveInverse.Response):
        objective = OBJECTIVES.get(int(request.objective), "")
        if request.objective and not objective:
            response.success = False
            response.solution = self._state_message(
                STATUS_INVALID_SETPOINT, f"unknown objective code {request.objective} "
                f"(StiffnessSetpoint.OBJECTIVE_*: 0-{max(OBJECTIVES)})", None, None, np.full(2, math.nan), 0.0)
            return response
        sp = Setpoint(request.pitch, request.roll, request.pitch_stiffness, request.roll_stiffness,
                      (float(request.external_torque[0]), float(request.external_torque[1])),
                      MODE_COMPLIANT, objective)
        t0 = time.perf_counter()
        status, reason, solution = self.logic.validate(sp)
        response.success = status == STATUS_OK
        response.solution = self._state_message(status,
                                                reason if status == STATUS_OK else _rejection_text(status, reason),
                                                sp, solution,
                                                np.asarray(sp.feedforward_torque), time.perf_counter() - t0)
        return response

    # -- the control step ------------------------------------------------------------------------
    def _holds_authority(self, now: float) -> bool:
        """Whether the driver obeys our commands: the last RigState shows us holding the actuators,
        or a claim was granted after it; otherwise claim (again), at most every retry period."""
        if self.authority.holds(self._rig_msg) or self._granted:
            return True
        in_flight = self.authority.in_flight()
        if not in_flight and now - self._claimed_at >= self.get_parameter("authority_retry_period").value:
            future = self.authority.claim_async()
            if future is not None:
                self._claimed_at = now
                future.add_done_callback(self._on_claim_answer)
        return False

    def _on_claim_answer(self, future) -> None:
        answer = future.result()
        self._granted = answer is not None and answer.success

    def _on_timer(self) -> None:
        self._take_setpoint()
        now = time.monotonic()
        try:
            result = self.logic.step(now)
        except Exception as exc:   # noqa: BLE001 - the node outlives a step the logic did not foresee
            # nothing is sent: the driver's watchdog holds the actuators
            self.get_logger().error(f"control step failed, no command sent: {type(exc).__name__}: {exc}",
                                    throttle_duration_sec=1.0)
            return
        if result.command is None and self.authority.pending is None:
            self._holds_authority(now)            # claim at start, before the first command
        elif result.command is not None and self._holds_authority(now):
            # Also when a mid-ramp solve failed: the last valid command stays in force.
            cmd = ActuatorCommand()
            cmd.header.stamp = self.get_clock().now().to_msg()
            cmd.header.frame_id = self.authority.client_id
            cmd.actuator_lengths = [float(v) for v in result.command]
            cmd.velocity_limit = float(self.logic.config.max_actuator_speed)
            self.command_pub.publish(cmd)
        elif result.command is not None:
            holder = self._rig_msg.command_authority if self._rig_msg is not None else ""
            result.status_text += (f" (not commanding: the actuators' command authority is held by '{holder}')"
                                   if holder else " (not commanding: claiming the actuators' command authority)")
        self._publish_state(result.status, result.status_text, result.setpoint, result.solution,
                            result.external_torque, result.solve_time, result.branch)

    def _state_message(self, status, text, sp, solution, external_torque, solve_time, branch=None) -> ControllerState:
        msg = ControllerState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = int(status)
        msg.status_text = text
        msg.last_rejection = self._last_rejection
        msg.setpoints_rejected = self._rejections
        if sp is None:      # no setpoint in force yet: NaN, never a pose of 0 that looks like one
            msg.setpoint.pitch = msg.setpoint.roll = math.nan
            msg.setpoint.pitch_stiffness = msg.setpoint.roll_stiffness = math.nan
        else:
            msg.setpoint.pitch, msg.setpoint.roll = float(sp.pitch), float(sp.roll)
            msg.setpoint.pitch_stiffness = float(sp.pitch_stiffness)
            msg.setpoint.roll_stiffness = float(sp.roll_stiffness)
            msg.setpoint.feedforward_torque = [float(v) for v in sp.feedforward_torque]
            msg.setpoint.mode = int(sp.mode)
            msg.setpoint.objective = OBJECTIVE_CODES.get(sp.objective, 0)
        msg.external_torque = [float(v) for v in external_torque]
        nan3, nan2 = [math.nan] * 3, [math.nan] * 2
        msg.actuator_lengths, msg.spring_deflections, msg.leg_forces = nan3, nan3, nan3
        msg.stiffness_matrix, msg.stiffness_eigenvalues = [math.nan] * 4, nan2
        msg.reachable_pitch_stiffness, msg.reachable_roll_stiffness = nan2, nan2
        if solution is not None:
            _fill_solution(msg, solution)
        rig = self.logic.rig
        msg.measured_pose = [float(rig.pose[0]), float(rig.pose[1])] if rig is not None else nan2
        msg.solve_time = float(solve_time)
        _fill_branch(msg, branch if branch is not None else self.logic.branch.state)
        _fill_force_loop(msg, self.logic.force_loop.state)
        return msg

    def _publish_state(self, status, text, sp, solution, external_torque, solve_time, branch=None) -> None:
        self.state_pub.publish(self._state_message(status, text, sp, solution, external_torque, solve_time, branch))


def _rejection_text(status: int, reason: str) -> str:
    """The model's reason, said from the controller's side: for an unreachable target the solver
    returns its nearest admissible configuration, but the controller commands nothing for it."""
    if status == ControllerState.STATUS_UNREACHABLE:
        reason = reason.replace("; nearest admissible returned", "")
        return f"{reason}; nothing commanded for it"
    return reason


def _fill_branch(msg: ControllerState, state: BranchState) -> None:
    """The preload branch fields (controller/branch.py BranchState)."""
    msg.preload_branch = int(state.branch)
    msg.branch_transition = bool(state.transition)
    msg.branch_progress = float(state.progress)
    msg.preload_command = float(state.preload_command)
    msg.preload_goal = float(state.preload_goal)
    msg.branch_switches = int(state.switches)


def _fill_solution(msg: ControllerState, solution) -> None:
    """Copy a quasistatic.InverseResult into `msg` (NaN where the solve produced nothing)."""
    def floats(values, n):
        arr = np.asarray(values, dtype=float).ravel() if values is not None else np.full(n, math.nan)
        return [float(v) for v in arr] if arr.size == n else [math.nan] * n
    msg.actuator_lengths = floats(solution.actuator_lengths, 3)
    msg.spring_deflections = floats(solution.spring_deflections, 3)
    msg.leg_forces = floats(solution.leg_forces, 3)
    msg.stiffness_matrix = floats(solution.stiffness_matrix, 4)
    msg.stiffness_eigenvalues = floats(solution.stiffness_eigenvalues, 2)
    reachable = solution.reachable_range or {}
    msg.reachable_pitch_stiffness = floats(reachable.get("pitch_stiffness"), 2)
    msg.reachable_roll_stiffness = floats(reachable.get("roll_stiffness"), 2)
    msg.iterations = int(solution.iterations or 0)
    msg.residual = float((solution.residuals or {}).get("equilibrium", math.nan))


def _fill_force_loop(msg: ControllerState, state) -> None:
    msg.force_loop_enabled = bool(state.enabled)
    msg.preload_target = float(state.preload_target)
    msg.preload_measured = float(state.preload_measured)
    msg.preload_correction = float(state.preload_correction)
    msg.pose_error = [float(v) for v in state.pose_error]
    msg.pose_correction = [float(v) for v in state.pose_correction]
    msg.force_loop_saturated = bool(state.saturated)
def _release_authority(node: ControllerNode, executor) -> None:
    """Release the actuators' command authority and wait (release_timeout) for the driver's answer."""
    future = node.authority.release_async()
    deadline = time.monotonic() + node.get_parameter("release_timeout").value
    while future is not None and not future.done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)
    answer = future.result() if future is not None and future.done() else None
    if answer is not None and answer.success:
        node.get_logger().info(f"command authority released: {answer.message}")


def _stop_on_sigterm(signum, frame) -> None:
    raise KeyboardInterrupt    # SIGTERM as SIGINT: release the authority, then exit


def main(args=None) -> None:
    exit_unless_secure(args if args is not None else sys.argv)     # never run unsecured when asked to be secure
    # rclpy's signal handlers would shut the context down before the release could be sent.
    rclpy.init(args=args if args is not None else sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGTERM, _stop_on_sigterm)
    node = None
    # One thread: a SolveInverse request delays the next control step by its solve (milliseconds).
    # rclpy's MultiThreadedExecutor would run it beside the step, but its wait-set bookkeeping costs
    # ~40 % more CPU than the control itself at 100 Hz (py-spy), which the 2-core sim host lacks.
    executor = SingleThreadedExecutor()
    try:
        node = ControllerNode()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            if rclpy.ok():
                try:
                    _release_authority(node, executor)
                except KeyboardInterrupt:
                    pass
            executor.shutdown()
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
