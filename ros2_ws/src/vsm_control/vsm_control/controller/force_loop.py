"""Force-based control (thesis 5): the loop the controller closes on the measured leg forces and pose.

The inverse quasi-static solution (pose x*, load f, preload s* along the kernel direction n of J†ᵀ,
leg forces τ* = τ_p + s* n, thesis eq. 3.12 / Fig. 3.6) is exact only for the model. On the rig,
residual model error (attachment points, filling pressures, dead volume) and seal friction make the
realised preload and pose differ. Two slow integral actions correct the feed-forward solution:

  * preload [N]: the measured preload s_m = n·τ_m (τ_m the measured leg forces, n the solution's
    unit kernel direction; n·τ_p = 0, so s_m does not see the load) is driven to s*:
        dc/dt = k_s (s* - s_m),   |dc/dt| <= preload_rate_limit,   |c| <= preload_max,
    and the command realises τ* + c n for the model: q_a,i = l_i(x) - F_i⁻¹(τ*_i + c n_i) (eq. 3.4,
    3.16/3.17). Since J†ᵀ n = 0 the correction changes no torque, hence (to first order) no pose.
  * pose [rad], hold-pose mode only: the pose the controller solves for is the setpoint plus an
    offset o with do/dt = k_x (x_sp - x_m), |do/dt| <= pose_rate_limit, |o_j| <= pose_max, and
    x_sp + o kept inside the work range.

Anti-windup by clamping the integrator states themselves (conditional integration), judged on
what the rig measures, not on the model (which is what is wrong): |c| <= preload_max; no
integration that would push a leg whose measured force is within `limit_band` of its force bound
further out (the bound of quasistatic.limits.LimitTable under the controller's limit margin: the
leg force limit, and the chamber pressure limit as a force through the spring law, as the driver
estimates pressures from the leg forces); no correction whose command leaves the actuator range
or the model's spring stroke (the step is refused, c keeps its value). So the loop never drives a
leg toward the driver's limits (the driver keeps its own, whatever it is sent). A clamp or a
refused step sets `saturated`.
Integration pauses while the pose ramp or the actuators are still moving (the controller's
command ramp and the drives' following error are no model error): the loop integrates only once
the pose ramp has arrived, the command has reached its target and the measured actuator positions
are within `settle_tolerance` of the command.
SI units; pose [pitch β, roll γ] in frame {b} against {s}.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vsm_control.model.quasistatic.limits import limit_table, stroke_limits


@dataclass(frozen=True)
class ForceLoopConfig:
    enabled: bool = False
    preload_gain: float = 2.0            # k_s [1/s]
    preload_rate_limit: float = 200.0    # |dc/dt| max [N/s]
    preload_max: float = 600.0           # |c| max [N]
    pose_gain: float = 1.0               # k_x [1/s]
    pose_rate_limit: float = 0.02        # |do/dt| max per axis [rad/s]
    pose_max: float = 0.03               # |o| max per axis [rad]
    limit_band: float = 10.0             # [N] a leg measured this close to its force bound is not pushed further
    settle_tolerance: float = 2e-4       # [m] actuators this close to the command count as arrived

    def check(self) -> None:
        for name in ("preload_gain", "preload_rate_limit", "preload_max", "pose_gain", "pose_rate_limit",
                     "pose_max", "limit_band", "settle_tolerance"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"force loop {name}: must be finite and >= 0, got {value!r}")


@dataclass
class ForceLoopState:
    """What ControllerState reports of the loop (NaN where there is nothing to report)."""
    enabled: bool = False
    preload_target: float = math.nan        # s* [N]
    preload_measured: float = math.nan      # n·τ_m [N]
    preload_correction: float = 0.0         # c [N]
    pose_error: tuple = (math.nan, math.nan)         # x_sp - x_m [rad]
    pose_correction: tuple = (0.0, 0.0)     # o [rad]
    saturated: bool = False


class ForceLoop:
    """The two integrators and the corrected actuator command (ROS free)."""

    def __init__(self, params, config: ForceLoopConfig, limits):
        """limits: the controller's (margined) model Limits the loop keeps the rig inside."""
        config.check()
        self.params = params
        self.config = config
        self.limits = limits
        stroke = stroke_limits(limits)
        table = limit_table(params.laws, limits, stroke)
        self._force_bounds = tuple((t_lo, t_hi) for _, t_hi, _, t_lo in table.bounds)   # [N] per leg
        self._stroke = stroke
        self.correction = 0.0
        self.pose_offset = np.zeros(2)
        self.state = ForceLoopState(enabled=config.enabled)

    def reset(self) -> None:
        self.correction = 0.0
        self.pose_offset = np.zeros(2)
        self.state = ForceLoopState(enabled=self.config.enabled)

    def set_config(self, config: ForceLoopConfig) -> None:
        config.check()
        was = self.config.enabled
        self.config = config
        if was != config.enabled:
            self.reset()     # switching on starts from the feed-forward solution, off drops the correction

    # -- pose ---------------------------------------------------------------------------------
    def solve_pose(self, ramp_pose, setpoint_pose, limits, hold_pose: bool) -> np.ndarray:
        """The pose to solve for: the ramped pose plus the pose offset (hold-pose mode, loop on),
        inside the work range."""
        pose = np.asarray(ramp_pose, dtype=float)
        if not (self.config.enabled and hold_pose):
            return pose.copy()
        out = pose + self.pose_offset
        out[0] = min(max(out[0], limits.pitch_range[0]), limits.pitch_range[1])
        out[1] = min(max(out[1], limits.roll_range[0]), limits.roll_range[1])
        return out

    def update_pose(self, dt: float, setpoint_pose, measured_pose, limits, settled: bool) -> bool:
        """Integrate the pose error (hold-pose mode); True when a clamp acted."""
        cfg = self.config
        error = np.asarray(setpoint_pose, dtype=float) - np.asarray(measured_pose, dtype=float)
        self.state.pose_error = (float(error[0]), float(error[1]))
        if not settled or dt <= 0.0:
            return False
        rate = np.clip(cfg.pose_gain * error, -cfg.pose_rate_limit, cfg.pose_rate_limit)
        offset = self.pose_offset + rate * dt
        clamped = np.clip(offset, -cfg.pose_max, cfg.pose_max)
        # keep setpoint + offset inside the work range (no windup against the range's edge)
        sp = np.asarray(setpoint_pose, dtype=float)
        lo = np.array([limits.pitch_range[0], limits.roll_range[0]]) - sp
        hi = np.array([limits.pitch_range[1], limits.roll_range[1]]) - sp
        clamped = np.minimum(np.maximum(clamped, lo), hi)
        saturated = bool(np.any(np.abs(clamped - offset) > 1e-15))
        self.pose_offset = clamped
        self.state.pose_correction = (float(clamped[0]), float(clamped[1]))
        return saturated

    # -- preload ------------------------------------------------------------------------------
    def update_preload(self, dt: float, solution, measured_leg_forces, settled: bool) -> tuple[float, bool]:
        """The next preload correction c [N] against `solution` (quasistatic InverseResult) and
        whether a clamp or the leg force guard acted (the state is committed by step())."""
        cfg = self.config
        n = np.asarray(solution.kernel_direction, dtype=float)
        tau_m = np.asarray(measured_leg_forces, dtype=float)
        target = float(solution.preload)
        measured = float(n @ tau_m)
        self.state.preload_target, self.state.preload_measured = target, measured
        saturated = False
        c = self.correction
        if settled and dt > 0.0:
            rate = min(max(cfg.preload_gain * (target - measured), -cfg.preload_rate_limit), cfg.preload_rate_limit)
            step = rate * dt
            if step != 0.0 and self._pushes_a_leg_at_its_bound(tau_m, step * n):
                step, saturated = 0.0, True
            c += step
        if abs(c) > cfg.preload_max:
            c, saturated = math.copysign(cfg.preload_max, c), True
        return c, saturated

    def _pushes_a_leg_at_its_bound(self, tau_m, delta_tau) -> bool:
        band = self.config.limit_band
        for t, d, (t_lo, t_hi) in zip(tau_m, delta_tau, self._force_bounds):
            if (d > 0.0 and t >= t_hi - band) or (d < 0.0 and t <= t_lo + band):
                return True
        return False

    def _admissible(self, solution, q_a) -> bool:
        """The corrected command inside the actuator range and the model's spring stroke."""
        amin, amax = self.limits.actuator_bounds
        lengths = np.asarray(solution.leg_lengths, dtype=float)
        return all(amin[i] <= q_a[i] <= amax[i] and abs(lengths[i] - q_a[i]) <= self._stroke[i] for i in range(3))

    def corrected_lengths(self, solution, c: float | None = None) -> np.ndarray:
        """q_a realising τ* + c n for the model: q_a,i = l_i - F_i⁻¹(τ*_i + c n_i) [m]."""
        q_a = np.asarray(solution.actuator_lengths, dtype=float).copy()
        c = self.correction if c is None else c
        if c == 0.0:
            return q_a
        n = np.asarray(solution.kernel_direction, dtype=float)
        tau = np.asarray(solution.leg_forces, dtype=float) + c * n
        lengths = np.asarray(solution.leg_lengths, dtype=float)
        q_f0 = np.asarray(solution.spring_deflections, dtype=float)
        for i, law in enumerate(self.params.laws):
            q_a[i] = lengths[i] - law.deflection_safe(float(tau[i]), q_guess=float(q_f0[i]))
        return q_a

    def step(self, dt: float, solution, measurement, setpoint_pose, limits, hold_pose: bool,
             settled: bool) -> np.ndarray:
        """One loop step after a successful solve: integrate, return the actuator target [m]."""
        if not self.config.enabled:
            self.state = ForceLoopState(enabled=False)
            return np.asarray(solution.actuator_lengths, dtype=float).copy()
        self.state.enabled = True
        c, saturated = self.update_preload(dt, solution, measurement.leg_forces, settled)
        command = self.corrected_lengths(solution, c)
        if c != self.correction and not self._admissible(solution, command):
            c, saturated = self.correction, True        # refuse the step; keep the last correction
            command = self.corrected_lengths(solution, c)
        self.correction = c
        self.state.preload_correction = c
        if hold_pose:
            saturated |= self.update_pose(dt, setpoint_pose, measurement.pose, limits, settled)
        else:
            self.pose_offset = np.zeros(2)
            self.state.pose_error = tuple(float(v) for v in np.asarray(setpoint_pose) - measurement.pose)
            self.state.pose_correction = (0.0, 0.0)
        self.state.saturated = saturated
        return command

    def settled(self, ramp_pose, target_pose, command, last_target, measured_actuators) -> bool:
        """True once the pose ramp has arrived, the last command equals the last target and the
        drives are within settle_tolerance of it."""
        if command is None or last_target is None or not np.array_equal(ramp_pose, target_pose):
            return False
        tol = self.config.settle_tolerance
        return bool(np.max(np.abs(np.asarray(command) - last_target)) <= 1e-12
                    and np.max(np.abs(np.asarray(measured_actuators) - command)) <= tol)
