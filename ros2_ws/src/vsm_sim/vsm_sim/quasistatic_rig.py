"""Quasi-static rig model: a RigModel stand-in built on the model library's forward solve.

No inertia, no servo dynamics: after every step the end-effector is in static equilibrium
(thesis 3.6, Alg. 2)

    J†(x)ᵀ τ + J†_lu(x)ᵀ τ_lu + τ_ext = 0,    τ_i = F(|d_i(x)| - q_a,i)   (eq. 3.4, 3.12, 3.16/3.17)

  * VSM drives: an enabled drive moves its q_a toward the target at most at the drive's velocity
    limit (sim.yaml vsm_drives.velocity_limit); a disabled or quick-stopped one holds.
  * Load unit, both drives enabled in mode 'force': leg forces τ_lu = targets; the pose follows
    from the forward solve with the load f = -(J†_luᵀ τ_lu + τ_ext) the VSM carries
    (vsm_control.model.quasistatic.solve_forward, fixed point over the pose-dependent J†_lu).
  * Load unit otherwise (position mode, or braked): its rigid legs fix the pose (non-redundant
    2-leg forward kinematics on the held/commanded lengths) and carry whatever balances the VSM:
    τ_lu = -(J†_luᵀ)⁻¹ (J†ᵀ τ + τ_ext).

Spring deflections are kept inside the chamber range (end stops) so that an over-travel shows up
as a large force instead of an exception. SI units; pose [beta, gamma] [rad]; legs 0..2.
One spring law per leg (vsm_sim.truth.leg_springs); the force-mode solve is the model's
(quasistatic.solve_forward), which reads the same parameters.
A truth's seal friction is refused: the smooth friction law needs the piston velocity, which a
model without dynamics does not have (use the dynamic rig, vsm_sim.physics).
"""
from __future__ import annotations

import math

import numpy as np

from vsm_control.model import kinematics, quasistatic
from vsm_control.model.params import VSMParams, load_params

from .truth import Imperfections, leg_springs

N_DRIVES = 5
END_STOP_FRACTION = 0.999          # of the chamber length: deflection where the piston touches the stop
FIXED_POINT_ITERATIONS = 12       # the pose-dependent load-unit Jacobian contracts by ~1e-2 per pass
FIXED_POINT_TOL = 1e-12            # [rad]


class QuasiStaticRig:
    """RigModel (vsm_sim.rig_interface) in quasi-static equilibrium after every step."""

    def __init__(self, params: VSMParams | None = None, vsm_velocity_limit: float | None = None,
                 load_velocity_limit: float | None = None, initial_actuator_positions=None,
                 imperfections: Imperfections | None = None):
        self.params = load_params() if params is None else params
        if self.params.load_unit is None:
            raise ValueError("QuasiStaticRig needs the load unit (rig.yaml load_unit)")
        if imperfections is not None and any(imperfections.seal_friction):
            raise ValueError("QuasiStaticRig has no velocities for the seal-friction law: "
                             "use the dynamic rig (vsm_sim.physics.DynamicRig, `vsm_sim rig --model dynamic`)")
        if vsm_velocity_limit is None or load_velocity_limit is None:
            from vsm_sim.sim_config import load_sim_config

            sim = load_sim_config()
            vsm_velocity_limit = vsm_velocity_limit or float(sim["vsm_drives"]["velocity_limit"])
            load_velocity_limit = load_velocity_limit or float(sim["load_unit"]["velocity_limit"])
        self.vsm_velocity_limit = float(vsm_velocity_limit)
        self.load_velocity_limit = float(load_velocity_limit)
        self._laws = [spring.law for spring in leg_springs(self.params)]
        self._stops = [(-END_STOP_FRACTION * law.d_a, END_STOP_FRACTION * law.d_b) for law in self._laws]
        self._lu = self.params.load_unit
        self._time = 0.0
        if initial_actuator_positions is None:
            q_f0 = np.array([law.deflection(0.0) for law in self._laws])
            initial_actuator_positions = self.params.zero_pose_lengths - q_f0
        self._q_a = np.array(initial_actuator_positions, dtype=float)
        self._v_a = np.zeros(3)
        self._pose = np.zeros(2)
        self._tau_ext = np.zeros(2)
        self._enabled = np.zeros(N_DRIVES, dtype=bool)
        self._q_a_target = self._q_a.copy()
        self._lu_mode = "position"
        self._lu_len = kinematics.load_unit_leg_lengths(self._lu, self._pose)
        self._lu_target = self._lu_len.copy()
        self._lu_force_target = np.zeros(2)
        self._lu_force = np.zeros(2)
        self._forces = np.zeros(3)
        self._solved_for = None
        self._pose_for_lengths = None
        self._equilibrate_rigid()

    # ---- inputs -----------------------------------------------------------------------------
    def set_actuator_targets(self, q_a_target) -> None:
        q = np.asarray(q_a_target, dtype=float)
        if q.shape != (3,) or not np.all(np.isfinite(q)):
            raise ValueError(f"actuator targets: 3 finite values [m], got {q_a_target!r}")
        self._q_a_target = q.copy()

    def set_load_unit_targets(self, target, mode: str) -> None:
        t = np.asarray(target, dtype=float)
        if mode not in ("position", "force") or t.shape != (2,) or not np.all(np.isfinite(t)):
            raise ValueError(f"load-unit targets: mode position/force and 2 finite values, got {mode!r} {target!r}")
        self._lu_mode = mode
        if mode == "force":
            self._lu_force_target = t.copy()
        else:
            self._lu_target = t.copy()

    def set_external_torque(self, torque) -> None:
        t = np.asarray(torque, dtype=float)
        if t.shape != (2,) or not np.all(np.isfinite(t)):
            raise ValueError(f"external torque: 2 finite values [Nm], got {torque!r}")
        self._tau_ext = t.copy()

    def set_drives_enabled(self, enabled) -> None:
        e = np.asarray(enabled, dtype=bool)
        if e.shape != (N_DRIVES,):
            raise ValueError(f"drives enabled: expected {N_DRIVES} flags, got {e.shape}")
        self._enabled = e.copy()

    # ---- dynamics-free step -------------------------------------------------------------------
    def step(self, dt: float) -> None:
        if not dt > 0.0:
            return
        q_old = self._q_a.copy()
        step = self.vsm_velocity_limit * dt
        for i in range(3):
            if self._enabled[i]:
                self._q_a[i] += min(max(self._q_a_target[i] - self._q_a[i], -step), step)
        self._v_a = (self._q_a - q_old) / dt
        lu_enabled = self._enabled[3:]
        force_mode = self._lu_mode == "force" and lu_enabled[0] and lu_enabled[1]
        if not force_mode:
            step = self.load_velocity_limit * dt
            for j in range(2):
                if lu_enabled[j] and self._lu_mode == "position":
                    self._lu_len[j] += min(max(self._lu_target[j] - self._lu_len[j], -step), step)
        # The equilibrium depends only on these inputs: at rest there is nothing to solve.
        key = (force_mode, tuple(self._q_a), tuple(self._tau_ext),
               tuple(self._lu_force_target) if force_mode else tuple(self._lu_len))
        if key != self._solved_for:
            if force_mode:
                self._equilibrate_force()
            else:
                self._equilibrate_rigid()
            self._solved_for = key
        self._time += dt

    def _spring_forces(self, pose) -> np.ndarray:
        lengths, _, _ = kinematics.leg_geometry_scalar(self.params, float(pose[0]), float(pose[1]),
                                                       second_order=False)
        return np.array(self._clamped_forces(lengths))

    def _clamped_forces(self, lengths) -> list[float]:
        """Spring force of each leg at deflection L - q_a, held inside the chamber range (end stops)."""
        return [law.force(min(max(length - q, lo), hi))
                for law, (lo, hi), length, q in zip(self._laws, self._stops, lengths, self._q_a)]

    def _equilibrate_rigid(self) -> None:
        """Load-unit legs rigid at their lengths: pose from their forward kinematics, leg forces
        τ_lu = -(J†_luᵀ)⁻¹ (J†ᵀ τ + τ_ext). Scalar 2x2 algebra: this runs every SYNC."""
        lengths_key = tuple(self._lu_len)
        if lengths_key != self._pose_for_lengths:
            try:
                self._pose = kinematics.load_unit_forward(self._lu, self._lu_len, x0=self._pose)
                self._pose_for_lengths = lengths_key
            except ValueError:
                pass        # unreachable lengths: keep the last pose
        beta, gamma = float(self._pose[0]), float(self._pose[1])
        lengths, jac, _ = kinematics.leg_geometry_scalar(self.params, beta, gamma, second_order=False)
        forces = self._clamped_forces(lengths)
        cb = sum(f * j[0] for f, j in zip(forces, jac)) + float(self._tau_ext[0])
        cg = sum(f * j[1] for f, j in zip(forces, jac)) + float(self._tau_ext[1])
        _, (ja, jb), _ = kinematics.leg_geometry_scalar(self._lu, beta, gamma, second_order=False)
        # J†_luᵀ τ_lu = -c with J†_lu rows ja, jb: [[ja0, jb0], [ja1, jb1]] τ_lu = -[cb, cg]
        det = ja[0] * jb[1] - jb[0] * ja[1]
        self._forces = np.array(forces)
        self._lu_force = np.array([(-cb * jb[1] + cg * jb[0]) / det, (-cg * ja[0] + cb * ja[1]) / det])

    def _equilibrate_force(self) -> None:
        """Load-unit legs push with the force targets: forward quasi-static solve of the VSM."""
        pose = self._pose
        tau_lu = self._lu_force_target
        for _ in range(FIXED_POINT_ITERATIONS):
            load = -(kinematics.load_unit_jacobian(self._lu, pose).T @ tau_lu + self._tau_ext)
            sol = quasistatic.solve_forward(self.params, self._q_a, load, x0=pose)
            if not np.all(np.isfinite(sol.pose)):
                break
            converged = np.max(np.abs(sol.pose - pose)) < FIXED_POINT_TOL
            pose = sol.pose
            if converged:
                break
        if np.all(np.isfinite(pose)):
            self._pose = np.array(pose, dtype=float)
        self._lu_force = tau_lu.copy()
        self._lu_len = kinematics.load_unit_leg_lengths(self._lu, self._pose)
        self._pose_for_lengths = tuple(self._lu_len)
        self._forces = self._spring_forces(self._pose)

    # ---- true state ---------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return self._time

    @property
    def actuator_positions(self) -> np.ndarray:
        return self._q_a.copy()

    @property
    def actuator_velocities(self) -> np.ndarray:
        return self._v_a.copy()

    @property
    def leg_forces(self) -> np.ndarray:
        return self._forces.copy()

    @property
    def pose(self) -> np.ndarray:
        return self._pose.copy()

    @property
    def load_unit_positions(self) -> np.ndarray:
        return self._lu_len.copy()

    @property
    def load_unit_forces(self) -> np.ndarray:
        return self._lu_force.copy()

    def equilibrium_residual(self) -> float:
        """|J†ᵀτ + J†_luᵀτ_lu + τ_ext| [Nm] of the current state."""
        total = (kinematics.torque_from_leg_forces(self.params, self._pose, self._forces)
                 + kinematics.load_unit_jacobian(self._lu, self._pose).T @ self._lu_force + self._tau_ext)
        return float(math.hypot(*total))
