"""The stiffness/position controller's logic, free of ROS (the node only translates messages).

Per control step it
  1. validates a new setpoint once, at its final pose (NaN, work range, reachable stiffness): an
     invalid one is reported and the last valid setpoint stays in force;
  2. ramps the pose it solves for toward the setpoint at `max_pose_rate` [rad/s];
  3. picks the external load torque f the solution must carry [Nm, frame {b}; thesis sense,
     eq. 3.12: at equilibrium the legs carry f = J†ᵀ τ, the environment acts with -f]: the
     setpoint's feed-forward torque (compliant mode), or the estimate f = J†ᵀ(x_meas) τ_meas from
     the measured leg forces and pose (hold-pose mode), low-pass filtered;
  4. solves the inverse quasi-static problem (pose and load exact, preload by the objective),
     warm-started from the previous step;
  5. moves the actuator command toward the solution at `max_actuator_speed` [m/s].
With the rig faulted or disabled it sends nothing and, once the rig is enabled again, restarts the
command ramp from the measured actuator positions, so a recovery never jumps to a stale target.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from vsm_control.controller.branch import BranchConfig, BranchState, BranchTracker
from vsm_control.controller.force_loop import ForceLoop, ForceLoopConfig
from vsm_control.model import kinematics, quasistatic
from vsm_control.model.params import VSMParams

MODE_COMPLIANT = 0
MODE_HOLD_POSE = 1

# Status codes, as vsm_interfaces/ControllerState.
STATUS_OK = 0
STATUS_IDLE = 1
STATUS_INVALID_SETPOINT = 2
STATUS_UNREACHABLE = 3
STATUS_LIMIT = 4
STATUS_SOLVER_FAILED = 5
STATUS_NO_RIG_STATE = 6
STATUS_RIG_FAULT = 7

#: what a solve raises on inputs the model cannot evaluate (a step holds the last command on them)
SOLVE_ERRORS = (ValueError, ArithmeticError, np.linalg.LinAlgError)

# StiffnessSetpoint.OBJECTIVE_* -> model objective names (0 = the configured default).
OBJECTIVES = {1: "pitch_stiffness", 2: "roll_stiffness", 3: "weighted_fit", 4: "min_energy", 5: "min_force"}
OBJECTIVE_CODES = {name: code for code, name in OBJECTIVES.items()}
# 'auto': the stiffness targets the setpoint gives decide (both: weighted_fit, one: that axis,
# none: the no-target objective).
CONFIG_OBJECTIVES = ("auto", *OBJECTIVE_CODES)

# quasistatic.solve_inverse failure codes -> ControllerState status.
_FAILURE_STATUS = {
    "pose_outside_workspace": STATUS_INVALID_SETPOINT,
    "stiffness_target_unreachable": STATUS_UNREACHABLE,
    "infeasible_limits": STATUS_LIMIT,
    "preload_outside_range": STATUS_LIMIT,
}


@dataclass(frozen=True)
class Setpoint:
    """Pose [rad], stiffness targets [Nm/rad] (NaN = no preference), feed-forward torque [Nm]."""
    pitch: float
    roll: float
    pitch_stiffness: float = math.nan
    roll_stiffness: float = math.nan
    feedforward_torque: tuple[float, float] = (0.0, 0.0)
    mode: int = MODE_COMPLIANT
    objective: str = ""          # "" = the configured default

    @property
    def pose(self) -> np.ndarray:
        return np.array([self.pitch, self.roll])


@dataclass(frozen=True)
class RigMeasurement:
    """What the controller uses of RigState (SI; pose [pitch, roll] in rad)."""
    stamp: float                  # local monotonic time of reception [s]
    pose: np.ndarray
    leg_forces: np.ndarray        # [N], sign of eq. 3.17
    actuator_positions: np.ndarray  # [m]
    enabled: bool
    faulted: bool
    fault_reason: str = ""


@dataclass(frozen=True)
class ControllerConfig:
    objective: str = "auto"
    no_target_objective: str = "min_energy"   # 'auto' without stiffness targets
    max_pose_rate: float = 0.5            # [rad/s] setpoint ramp
    max_actuator_speed: float = 0.02      # [m/s] command ramp per leg (the driver enforces its own limit too)
    rig_state_timeout: float = 0.5        # [s] hold-pose needs a RigState younger than this
    load_filter_gain: float = 0.2         # per step, first-order filter of the hold-pose load estimate
    stiffness_weights: tuple[float, float] | None = None  # weighted_fit (w_b, w_g) [(rad/Nm)^2]; None: 1/t^2
    # The controller plans within this fraction of the leg-force and chamber-pressure limits, so
    # that transients and sensor noise stay clear of the driver's hard limits.
    limit_margin: float = 0.9
    # Preload branch of the multi-minimum objectives: hysteresis and transition ramp (branch.py).
    branch: BranchConfig = BranchConfig()
    force_loop: ForceLoopConfig = field(default_factory=ForceLoopConfig)  # thesis 5, controller/force_loop.py


@dataclass
class StepResult:
    """One control step: the command to send (None = send nothing) and what to report."""
    command: np.ndarray | None
    status: int
    status_text: str
    setpoint: Setpoint | None
    solution: object | None = None        # quasistatic InverseResult of this step
    external_torque: np.ndarray = field(default_factory=lambda: np.zeros(2))
    solve_time: float = 0.0
    branch: BranchState | None = None     # the preload branch followed (branch.py)


class StiffnessController:
    def __init__(self, params: VSMParams, config: ControllerConfig):
        if config.objective not in CONFIG_OBJECTIVES:
            raise ValueError(f"objective: must be one of {CONFIG_OBJECTIVES}, got {config.objective!r}")
        if config.no_target_objective not in ("min_energy", "min_force"):
            raise ValueError("no_target_objective: must be min_energy or min_force, "
                             f"got {config.no_target_objective!r}")
        if not 0.0 < config.limit_margin <= 1.0:
            raise ValueError(f"limit_margin: must be in (0, 1], got {config.limit_margin!r}")
        self.params = params
        self.config = config
        self.limits = replace(params.limits, max_leg_force=config.limit_margin * params.limits.max_leg_force,
                              max_chamber_pressure=config.limit_margin * params.limits.max_chamber_pressure)
        self.setpoint: Setpoint | None = None
        self.rig: RigMeasurement | None = None
        self._ramp_pose: np.ndarray | None = None
        self._command: np.ndarray | None = None
        self._warm = None
        self._load_estimate = np.zeros(2)
        self._last_step: float | None = None
        self._rig_was_ready = False
        self.last_rejection: tuple[int, str] | None = None
        self.branch = BranchTracker(config.branch)
        self.force_loop = ForceLoop(params, config.force_loop, self.limits)
        self._loop_target: np.ndarray | None = None

    # -- inputs ------------------------------------------------------------------------------
    def objective_of(self, setpoint: Setpoint) -> str:
        """The model objective for `setpoint`: its own, else the configured one ('auto' resolved)."""
        objective = setpoint.objective or self.config.objective
        if objective != "auto":
            return objective
        has_pitch, has_roll = math.isfinite(setpoint.pitch_stiffness), math.isfinite(setpoint.roll_stiffness)
        if has_pitch and has_roll:
            return "weighted_fit"
        if has_pitch:
            return "pitch_stiffness"
        if has_roll:
            return "roll_stiffness"
        return self.config.no_target_objective

    def solve(self, pose, external_torque, setpoint: Setpoint, warm_start=None):
        """The inverse quasi-static solve for `setpoint`'s stiffness objective at `pose`
        (raises ValueError on malformed input, e.g. a stiffness objective without its target)."""
        objective = self.objective_of(setpoint)
        return quasistatic.solve_inverse(
            self.params, pose, external_torque, objective=objective,
            pitch_stiffness=setpoint.pitch_stiffness if objective in ("pitch_stiffness", "weighted_fit") else None,
            roll_stiffness=setpoint.roll_stiffness if objective in ("roll_stiffness", "weighted_fit") else None,
            weights=self.config.stiffness_weights if objective == "weighted_fit" else None,
            warm_start=warm_start, limits=self.limits)

    def validate(self, setpoint: Setpoint):
        """(status, reason, solution at the final pose) for a candidate setpoint."""
        values = [setpoint.pitch, setpoint.roll, *setpoint.feedforward_torque]
        if not all(math.isfinite(v) for v in values):
            return STATUS_INVALID_SETPOINT, f"setpoint has a non-finite pose or torque: {values}", None
        for name, value in (("pitch_stiffness", setpoint.pitch_stiffness), ("roll_stiffness", setpoint.roll_stiffness)):
            if math.isinf(value) or (math.isfinite(value) and value <= 0.0):
                return STATUS_INVALID_SETPOINT, f"{name} must be positive or NaN (no preference), got {value}", None
        if setpoint.mode not in (MODE_COMPLIANT, MODE_HOLD_POSE):
            return STATUS_INVALID_SETPOINT, f"unknown mode {setpoint.mode}", None
        if self.objective_of(setpoint) not in OBJECTIVE_CODES:
            return STATUS_INVALID_SETPOINT, f"unknown objective {setpoint.objective!r}", None
        limits = self.params.limits
        if not limits.pose_in_range(setpoint.pose):
            return (STATUS_INVALID_SETPOINT,
                    f"pose [{setpoint.pitch:.4f}, {setpoint.roll:.4f}] rad outside the work range "
                    f"pitch {list(limits.pitch_range)}, roll {list(limits.roll_range)} rad", None)
        load = np.asarray(setpoint.feedforward_torque, dtype=float)
        if setpoint.mode == MODE_HOLD_POSE:
            load = self._load_estimate
        try:
            solution = self.solve(setpoint.pose, load, setpoint, warm_start=self._reference())
        except (ValueError, ArithmeticError) as err:     # e.g. a zero target stiffness (1/k^2 weights)
            return STATUS_INVALID_SETPOINT, f"{type(err).__name__}: {err}", None
        if not solution.success:
            return _status_of(solution), f"{solution.status}: {solution.reason}", solution
        return STATUS_OK, "ok", solution

    def set_setpoint(self, setpoint: Setpoint) -> tuple[int, str]:
        """Accept `setpoint` if valid (returns STATUS_OK); otherwise keep the last valid one."""
        status, reason, solution = self.validate(setpoint)
        if status != STATUS_OK:
            self.last_rejection = (status, reason)
            return status, reason
        self.last_rejection = None
        if self.setpoint is None or setpoint.mode != self.setpoint.mode:
            self._load_estimate = np.asarray(setpoint.feedforward_torque, dtype=float).copy()
        self.setpoint = setpoint
        if self._ramp_pose is None:
            self._ramp_pose = self.rig.pose.copy() if self._rig_fresh() else setpoint.pose.copy()
        return STATUS_OK, "ok"

    def update_rig(self, measurement: RigMeasurement) -> None:
        self.rig = measurement

    # -- the control step ----------------------------------------------------------------------
    def _rig_fresh(self, now: float | None = None) -> bool:
        if self.rig is None:
            return False
        now = time.monotonic() if now is None else now
        return now - self.rig.stamp <= self.config.rig_state_timeout

    def _reference(self):
        """Warm start of the next solve: the previous solution, else the preload the rig has now
        (s = n·τ along the kernel direction n), so the first solve picks the stiffness branch
        nearest to the present state instead of flipping the preload's sign."""
        if self._warm is not None:
            return self._warm
        if self._rig_fresh():
            normal = kinematics.kernel_direction(self.params, self.rig.pose)
            return float(np.dot(normal, self.rig.leg_forces))
        return None

    def measured_external_torque(self) -> np.ndarray:
        """f = J†ᵀ(x_meas) τ_meas [Nm] (eq. 3.12): the load torque the legs carry at the measured pose."""
        return kinematics.torque_from_leg_forces(self.params, self.rig.pose, self.rig.leg_forces)

    def step(self, now: float) -> StepResult:
        dt = 0.0 if self._last_step is None else max(0.0, now - self._last_step)
        self._last_step = now
        sp = self.setpoint
        rig_fresh = self._rig_fresh(now)
        if rig_fresh and self.rig.faulted:
            self._rig_was_ready = False
            return StepResult(None, STATUS_RIG_FAULT, f"rig fault: {self.rig.fault_reason}", sp)
        rig_ready = rig_fresh and self.rig.enabled
        if rig_ready and not self._rig_was_ready:
            # (Re-)enabled: continue from where the rig is, never from a stale command.
            self._command = self.rig.actuator_positions.copy()
            self._ramp_pose = self.rig.pose.copy()
            self.force_loop.reset()
        self._rig_was_ready = rig_ready
        if sp is None:
            return StepResult(None, STATUS_IDLE, "no valid setpoint yet", None)
        if self.rig is not None and not rig_fresh:
            # The driver went silent (e.g. its process died): command nothing; the rig's drives
            # hold, and a restarted driver re-synchronises before the ramp restarts from there.
            return StepResult(None, STATUS_NO_RIG_STATE,
                              f"no RigState for more than {self.config.rig_state_timeout} s; sending no commands", sp)
        if sp.mode == MODE_HOLD_POSE:
            if not rig_fresh:
                return StepResult(None, STATUS_NO_RIG_STATE, "hold-pose mode needs a fresh RigState", sp)
            gain = self.config.load_filter_gain
            self._load_estimate = self._load_estimate + gain * (self.measured_external_torque() - self._load_estimate)
            load = self._load_estimate
            target_pose = sp.pose
        else:
            load = np.asarray(sp.feedforward_torque, dtype=float)
            target_pose = sp.pose
        self._ramp_pose = _toward(self._ramp_pose if self._ramp_pose is not None else target_pose,
                                  target_pose, self.config.max_pose_rate * dt)
        hold = sp.mode == MODE_HOLD_POSE
        solve_pose = self.force_loop.solve_pose(self._ramp_pose, target_pose, self.params.limits, hold)
        t0 = time.perf_counter()
        try:
            solution = self.solve(solve_pose, load, sp, warm_start=self._reference())
        except SOLVE_ERRORS as err:
            # a ramp pose or load the accepted setpoint did not show (validate solves the final pose)
            return StepResult(self._command, STATUS_SOLVER_FAILED,
                              f"holding the last command: the inverse solve failed at pose "
                              f"{np.round(solve_pose, 4).tolist()} rad, load {np.asarray(load).tolist()} Nm: "
                              f"{type(err).__name__}: {err}", sp, None, np.array(load), time.perf_counter() - t0)
        solve_time = time.perf_counter() - t0
        if not solution.success:
            return StepResult(self._command, _status_of(solution),
                              f"holding the last command: {solution.status}: {solution.reason}",
                              sp, solution, np.array(load), solve_time)
        self._warm = solution  # the global solve (its minima seed the next one)
        pose = self._ramp_pose
        try:
            solution = self.branch.follow(solution, dt, lambda s: self.solve_preload(pose, load, s))
        except SOLVE_ERRORS as err:
            return StepResult(self._command, STATUS_SOLVER_FAILED,
                              f"holding the last command: preload branch step failed: {type(err).__name__}: {err}",
                              sp, None, np.array(load), solve_time, self.branch.state)
        if not solution.success:
            return StepResult(self._command, _status_of(solution),
                              f"holding the last command: preload branch step: {solution.status}: {solution.reason}",
                              sp, solution, np.array(load), solve_time, self.branch.state)
        target = np.asarray(solution.actuator_lengths, dtype=float)
        if rig_fresh and self.rig.enabled:
            # Force-based loop (thesis 5): integrates only once ramp, command and drives have arrived.
            settled = self.force_loop.settled(self._ramp_pose, target_pose, self._command, self._loop_target,
                                              self.rig.actuator_positions)
            target = self.force_loop.step(dt, solution, self.rig, target_pose, self.params.limits, hold, settled)
            self._loop_target = target
        if self._command is None:
            self._command = target.copy()
        else:
            self._command = _toward(self._command, target, self.config.max_actuator_speed * dt)
        return StepResult(self._command.copy(), STATUS_OK, "ok", sp, solution, np.array(load), solve_time,
                          self.branch.state)

    def solve_preload(self, pose, external_torque, preload: float):
        """The configuration at `pose` and load with the internal preload s [N] given (a branch
        transition's intermediate step), within the controller's limits."""
        return quasistatic.solve_inverse(self.params, pose, external_torque, "preload", preload=preload,
                                         limits=self.limits, report_range=False)

    def with_config(self, **changes) -> None:
        self.config = replace(self.config, **changes)
        self.branch.config = self.config.branch
        if "force_loop" in changes:
            self.force_loop.set_config(self.config.force_loop)


def _toward(current: np.ndarray, target: np.ndarray, max_step: float) -> np.ndarray:
    """Move `current` toward `target` by at most `max_step` (Euclidean), keeping the direction."""
    delta = np.asarray(target, dtype=float) - current
    dist = float(np.linalg.norm(delta))
    if dist <= max_step or dist == 0.0:
        return np.asarray(target, dtype=float).copy()
    return current + delta * (max_step / dist)


def _status_of(solution) -> int:
    return _FAILURE_STATUS.get(solution.status, STATUS_SOLVER_FAILED)
