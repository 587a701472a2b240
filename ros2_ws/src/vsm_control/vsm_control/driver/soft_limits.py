"""Soft limits: the driver stops motion that would take a leg force, a chamber pressure or the pose
beyond a margin below the rig's structural limits (thesis 5.1: 500 N, 10 bar, work range), instead of
faulting after the fact. Plain Python, no ROS; called by the cycle (driver.ramps) every RUNNING cycle
and by the command checks (driver.safety) on arrival.

Prediction (spring model at the measured pose x, thesis eq. 3.3, 3.4, 3.15-3.17):
  VSM leg i at actuator target q_a,i:  F_i = F_i(|d_i(x)| - q_a,i) + (F_meas,i - F_i(|d_i(x)| - q_meas,i))
      (the model's change from the measured actuator position, on top of the measured force: the
      measurement carries what the model lacks, seal friction, calibration residuals);
  chamber pressure: each law's pressures are monotonic in q_f, so "both chambers <= p_soft" is a
      force interval [F_p,lo, F_p,hi] per leg, computed once;
  load unit holding the pose (hold / leg position): it reacts the VSM torque at static equilibrium,
      J†ᵀ F + J_luᵀ f_lu = 0 (thesis eq. 3.12), f_lu = -J_lu⁻ᵀ J†ᵀ F, again on top of the measurement;
  load unit in force control (free ankle), every cycle: the equilibrium J†(x)ᵀ F(l(x) - q_a) + J_lu(x)ᵀ f_lu = 0
      linearised at the measurement (free_ankle_gains): δx = K_f⁻¹ (J†ᵀ diag(k) δq_a + J_luᵀ δf_lu) and
      δF = diag(k) (δq_a - J† δx), with K_f = K - Σ_j f_lu,j H_lu,j (K = -d(J†ᵀF)/dx at fixed q_a, eq.
      3.18 with the user sign; k_i = -dF_i/dq_f; H_lu,j the Hessian of load leg j's length). A step of
      one actuator moves the pose and with it every leg's force: all three, the pressures and the pose
      are checked for every VSM step and every load-force step (the stepped leg also at the fixed
      pose: before the ankle moves it takes the step alone);
  load unit in force control, a new load: the pose follows the equilibrium J†(x)ᵀ F(l(x) - q_a) = -J_lu(x)ᵀ f_lu
      (vsm_control.model.quasistatic.solve_forward), checked when the command arrives.
Rule: a step is taken only if every quantity stays within its soft limit or does not grow (a step
that reduces an excess is always allowed: the rig can always move back out of a limit). Beyond
slow_fraction of a force limit a step that raises that force is cut to slow_velocity x dt: near the
limit the spring is stiff (force rate k v), and a cycle that comes late (a starved process) must not
carry the force across the margin.
The soft limits are config/driver.yaml soft_limits (fractions of the rig.yaml limits, validated).
Units SI (m, N, Pa, rad); legs 0..2 = thesis legs 1..3; load-unit legs 0..1.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vsm_control.config import ConfigError, config_path, load_yaml, require, section_number
from vsm_control.model import kinematics
from vsm_control.model.kinematics import leg_geometry_scalar

EPS_FORCE = 1e-6        # [N] an "increase" smaller than this is rounding, not motion toward a limit
EPS_POSE = 1e-9         # [rad] likewise for the pose


@dataclass(frozen=True)
class SoftLimitConfig:
    force_fraction: float           # [-] of max_leg_force (VSM legs)
    pressure_fraction: float        # [-] of max_chamber_pressure (absolute)
    load_force_fraction: float      # [-] of the load unit's max_leg_force
    pose_margin: float              # [rad] kept inside the work range
    recovery_velocity: float        # [m/s] VSM / load-unit setpoint rate while moving out of a limit
    start_time: float = 1.0         # [s] after every enable the setpoints move at recovery_velocity
    slow_fraction: float = 0.75     # [-] of the limits: beyond it a step that raises a force is slow
    slow_velocity: float = 0.001    # [m/s] the setpoint rate there (force rate k v: a late cycle adds little)


def _fraction(section, key: str) -> float:
    v = section_number(section, key, "soft_limits", positive=True)
    if v > 1.0:
        raise ConfigError(f"soft_limits.{key}: {v:g} must be in (0, 1] (a fraction of the rig limit)")
    return v


def load_soft_limit_config(driver_config: str | Path | None = None) -> SoftLimitConfig:
    """config/driver.yaml soft_limits, every value checked (ConfigError with the key)."""
    path = Path(driver_config) if driver_config is not None else config_path("driver.yaml")
    sec = require(load_yaml(path), "soft_limits", str(path))
    return SoftLimitConfig(
        force_fraction=_fraction(sec, "force_fraction"),
        pressure_fraction=_fraction(sec, "pressure_fraction"),
        load_force_fraction=_fraction(sec, "load_force_fraction"),
        pose_margin=section_number(sec, "pose_margin", "soft_limits", nonneg=True),
        recovery_velocity=section_number(sec, "recovery_velocity", "soft_limits", positive=True),
        start_time=section_number(sec, "start_time", "soft_limits", nonneg=True),
        slow_fraction=_fraction(sec, "slow_fraction"),
        slow_velocity=section_number(sec, "slow_velocity", "soft_limits", positive=True))


@dataclass(frozen=True)
class FreeAnkleGains:
    """Linear response of the free ankle (soft_limits.free_ankle_gains): rows pitch/roll or legs 1..3."""

    dx_dq: np.ndarray               # (2, 3) [rad/m] pose per actuator position
    df_dq: np.ndarray               # (3, 3) [N/m] VSM leg force per actuator position
    dx_df: np.ndarray               # (2, 2) [rad/N] pose per load-unit leg force
    df_df: np.ndarray               # (3, 2) [-] VSM leg force per load-unit leg force


@dataclass
class Clamp:
    """One quantity the soft limits stopped: e.g. ('vsm_leg_2', 'force', 452.1, 450.0)."""

    what: str                       # 'vsm_leg_N' / 'load_leg_N' / 'pose'
    quantity: str                   # 'force' [N], 'pressure' [Pa], 'pitch' / 'roll' [rad]
    value: float                    # the predicted value that was refused
    limit: float                    # the soft limit

    def text(self) -> str:
        unit = {"force": "N", "pressure": "bar"}.get(self.quantity, "rad")
        scale = 1e-5 if self.quantity == "pressure" else 1.0
        return (f"{self.what} {self.quantity} {self.value * scale:.4g} {unit} held at the soft limit "
                f"{self.limit * scale:.4g} {unit}")


class SoftLimits:
    """The soft-limit checks of one rig (module docstring)."""

    def __init__(self, limits, cfg: SoftLimitConfig):
        self.limits, self.cfg = limits, cfg
        p = limits.params
        self.params = p
        self.laws = p.laws
        self.load_unit = p.load_unit
        self.force_soft = cfg.force_fraction * limits.max_leg_force
        self.pressure_soft = cfg.pressure_fraction * limits.max_chamber_pressure
        self.load_force_soft = cfg.load_force_fraction * limits.load_max_force
        # pressure soft limit as a force interval per leg (F decreasing in q_f, pressures monotonic)
        self.pressure_force_range = []
        for law in self.laws:
            q_lo, q_hi = law.deflection_for_pressure(self.pressure_soft)
            self.pressure_force_range.append((law.force(q_hi), law.force(q_lo)))
        self.force_slow = cfg.slow_fraction * limits.max_leg_force
        self.load_force_slow = cfg.slow_fraction * limits.load_max_force
        self.pose_soft = [(lo + cfg.pose_margin, hi - cfg.pose_margin)
                          for lo, hi in (limits.pitch_range, limits.roll_range)]

    # ---- scalar pieces -------------------------------------------------------------------------
    def model_force(self, leg: int, length: float, q_a: float) -> float:
        """F_i(l_i - q_a,i) [N], eq. 3.16; +-inf beyond the chamber range (piston on its stop)."""
        law = self.laws[leg]
        q = length - q_a
        return law.force(q) if -law.d_a < q < law.d_b else math.copysign(math.inf, -q)

    def excess(self, leg: int, force: float) -> tuple[float, float]:
        """(force excess [N], pressure excess as force [N]) of VSM leg `leg` at `force`: > 0 beyond."""
        lo, hi = self.pressure_force_range[leg]
        return abs(force) - self.force_soft, max(lo - force, force - hi)

    def pressure_at(self, leg: int, force: float) -> float:
        """Higher chamber pressure [Pa] at leg force `force` (eq. 3.15 at the deflection of eq. 3.16)."""
        law = self.laws[leg]
        if not math.isfinite(force):
            return math.inf
        return max(law.pressures(law.deflection(force)))

    def _reaction(self, pose):
        """A (2,3): load-unit leg forces reacting VSM leg forces at `pose`, f_lu = A F (module docstring)."""
        return np.array(self._reaction_rows(pose))

    def _reaction_rows(self, pose) -> tuple:
        """A = -J_lu⁻ᵀ J†ᵀ as two tuples of 3 (scalar code: it runs in the cycle)."""
        b, g = float(pose[0]), float(pose[1])
        _, jac, _ = leg_geometry_scalar(self.params, b, g, second_order=False)
        _, jlu, _ = leg_geometry_scalar(self.load_unit, b, g, second_order=False)
        (a11, a12), (a21, a22) = jlu          # rows: legs; J_luᵀ = [[a11, a21], [a12, a22]]
        det = a11 * a22 - a12 * a21
        if det == 0.0 or not math.isfinite(det):
            raise np.linalg.LinAlgError("load-unit Jacobian singular")
        rows = ([], [])
        for jb, jg in jac:
            # solve J_luᵀ y = (jb, jg): y1 = (a22 jb - a21 jg)/det, y2 = (-a12 jb + a11 jg)/det
            rows[0].append(-(a22 * jb - a21 * jg) / det)
            rows[1].append(-(-a12 * jb + a11 * jg) / det)
        return tuple(rows[0]), tuple(rows[1])

    # ---- VSM targets -------------------------------------------------------------------------
    def pose_sensitivity(self, pose, q_a) -> np.ndarray:
        """dx/dq_a (2,3) [rad/m] of the free ankle at `pose`, actuator positions q_a, no load (module docstring)."""
        gains = self.free_ankle_gains(pose, q_a, (0.0, 0.0))
        if gains is None:
            raise np.linalg.LinAlgError("no stable free-ankle equilibrium to linearise")
        return gains.dx_dq

    def free_ankle_gains(self, pose, q_a, f_lu) -> FreeAnkleGains | None:
        """The free ankle's linear response at `pose` [rad], actuator positions q_a [m], load-unit leg
        forces f_lu [N] held constant (module docstring); None where the model has no stable
        equilibrium to linearise (K_f not positive definite, a spring on its stop)."""
        from vsm_control.model.stiffness import stiffness_matrix
        b, g = float(pose[0]), float(pose[1])
        lengths, jac, _ = leg_geometry_scalar(self.params, b, g, second_order=False)
        _, jlu, hlu = leg_geometry_scalar(self.load_unit, b, g)
        try:
            k = np.array([-law.rate(length - float(q)) for law, length, q in zip(self.laws, lengths, q_a)])
            kf = stiffness_matrix(self.params, pose, q_a)
        except ValueError:
            return None
        (k11, k12), (_, k22) = kf.tolist()
        for f, (hbb, hbg, hgg) in zip(f_lu, hlu):
            k11, k12, k22 = k11 - float(f) * hbb, k12 - float(f) * hbg, k22 - float(f) * hgg
        det = k11 * k22 - k12 * k12
        if not (math.isfinite(det) and all(math.isfinite(v) for v in k)) or k11 <= 0.0 or det <= 0.0:
            return None
        kinv = np.array([[k22, -k12], [-k12, k11]]) / det
        j = np.array(jac, dtype=float)                  # (3, 2): dl_i/dx
        dx_dq = kinv @ (j.T * k)                        # (2, 3)
        dx_df = kinv @ np.array(jlu, dtype=float).T     # (2, 2)
        kj = k[:, None] * j
        df_dq = np.diag(k) - kj @ dx_dq                 # (3, 3)
        df_df = -kj @ dx_df                             # (3, 2)
        return FreeAnkleGains(dx_dq, df_dq, dx_df, df_df)

    def _leg_clamp(self, i: int, f_old: float, f_new: float) -> Clamp | None:
        """VSM leg i's force or pressure beyond its soft limit at `f_new` [N] and further than at
        `f_old` (a Clamp), else None."""
        e_old, e_new = self.excess(i, f_old), self.excess(i, f_new)
        for k, name in enumerate(("force", "pressure")):
            if e_new[k] > 0.0 and e_new[k] > e_old[k] + EPS_FORCE:
                value = abs(f_new) if name == "force" else self.pressure_at(i, f_new)
                return Clamp(f"vsm_leg_{i + 1}", name, value,
                             self.force_soft if name == "force" else self.pressure_soft)
        return None

    def _excess_grows(self, forces_old, forces_new, x_old, x_new) -> Clamp | None:
        """The first VSM force, pressure or pose quantity that is beyond its soft limit at the new
        state and further than at the old one (a Clamp), else None."""
        for i in range(3):
            clamp = self._leg_clamp(i, float(forces_old[i]), float(forces_new[i]))
            if clamp is not None:
                return clamp
        for k, (e_o, e_n) in enumerate(zip(self.pose_excess(x_old), self.pose_excess(x_new))):
            if e_n > 0.0 and e_n > e_o + EPS_POSE:
                return Clamp("pose", ("pitch", "roll")[k], float(x_new[k]),
                             self.pose_soft[k][1] if x_new[k] > 0 else self.pose_soft[k][0])
        return None

    def step_load_force(self, pose, measured_q, measured_f, measured_f_lu, q_setpoints, old, new,
                        clamps: list, gains: FreeAnkleGains | None = None) -> list[float]:
        """Load-unit force setpoints (2,) [N] of this cycle (free ankle): each leg's step from `old`
        to `new` only if the linearised equilibrium (module docstring) with the VSM at its setpoints
        `q_setpoints` keeps every VSM force, pressure and the pose inside the soft limits or moves
        them back. Without a stable equilibrium to linearise only steps that reduce |f_lu| are taken.
        `gains`: free_ankle_gains of this measurement if the caller has them (else computed)."""
        out = [float(v) for v in old]
        if all(float(a) == float(b) for a, b in zip(old, new)):
            return out
        if gains is None:
            gains = self.free_ankle_gains(pose, measured_q, measured_f_lu)
        f_lu_meas = np.asarray(measured_f_lu, dtype=float)
        if gains is not None:
            base_f = np.asarray(measured_f, dtype=float) + gains.df_dq @ (np.asarray(q_setpoints) - measured_q)
            base_x = np.asarray(pose, dtype=float) + gains.dx_dq @ (np.asarray(q_setpoints) - measured_q)
        for j in range(2):
            target = float(new[j])
            if target == out[j]:
                continue
            if gains is None:
                if abs(target) > abs(out[j]):
                    clamps.append(Clamp("pose", "pitch", math.nan, math.nan))
                    continue
                out[j] = target
                continue
            trial = list(out)
            trial[j] = target
            d_old, d_new = np.array(out) - f_lu_meas, np.array(trial) - f_lu_meas
            bad = self._excess_grows(base_f + gains.df_df @ d_old, base_f + gains.df_df @ d_new,
                                     base_x + gains.dx_df @ d_old, base_x + gains.dx_df @ d_new)
            if bad is not None:
                clamps.append(bad)
                continue
            out[j] = target
        return out

    def step_vsm(self, pose, measured_q, measured_f, measured_f_lu, old, new, load_holds_pose: bool,
                 clamps: list, slow_step: float = math.inf, gains: FreeAnkleGains | None = None) -> list[float]:
        """Setpoints (3,) [m] of this cycle: each leg's step from `old` to `new` is taken only if it
        does not take its predicted force or pressure, or (load unit holding the pose) a load-unit
        leg force, or (free ankle) any leg's force or pressure or the pose, beyond its soft limit
        further than `old` does (module docstring). Refused steps keep `old` and append a Clamp.
        `gains`: free_ankle_gains of this measurement if the caller has them (else computed)."""
        lengths, _, _ = leg_geometry_scalar(self.params, float(pose[0]), float(pose[1]), second_order=False)
        bias = [float(measured_f[i]) - self.model_force(i, lengths[i], float(measured_q[i])) for i in range(3)]
        if not all(math.isfinite(b) for b in bias):
            return list(old)                     # the model cannot place a leg: no motion (the fault follows)

        def force(i, q):
            return self.model_force(i, lengths[i], q) + bias[i]

        out = [float(v) for v in old]
        forces = [force(i, out[i]) for i in range(3)]
        reaction = None
        f_meas = [float(v) for v in measured_f]
        f_lu_meas = [float(v) for v in measured_f_lu]
        if load_holds_pose:
            gains = None
        elif gains is None:
            gains = self.free_ankle_gains(pose, measured_q, measured_f_lu)
        if gains is not None:
            # free-ankle state of `out` (linearised at the measurement), updated per accepted step
            dfq, dxq = gains.df_dq.tolist(), gains.dx_dq.tolist()
            dq0 = [o - float(qm) for o, qm in zip(out, measured_q)]
            free_f = [f_meas[n] + sum(dfq[n][c] * dq0[c] for c in range(3)) for n in range(3)]
            free_x = [float(pose[k]) + sum(dxq[k][c] * dq0[c] for c in range(3)) for k in range(2)]

        def free_trial(i, d):
            """(forces, pose) of the free ankle with leg i's setpoint moved by d [m] from `out`."""
            return [free_f[n] + dfq[n][i] * d for n in range(3)], [free_x[k] + dxq[k][i] * d for k in range(2)]

        for i in range(3):
            if new[i] == out[i]:
                continue
            target = float(new[i])
            f_new = force(i, target)
            if abs(target - out[i]) > slow_step:
                # slow zone: a step raising |F_i| (or, held, a load-unit force; free, any leg's force)
                # beyond slow_fraction
                raising = abs(f_new) > self.force_slow and abs(f_new) > abs(forces[i])
                if not raising and gains is not None:
                    f_n = free_trial(i, target - out[i])[0]
                    raising = any(abs(b) > self.force_slow and abs(b) > abs(a) + EPS_FORCE
                                  for a, b in zip(free_f, f_n))
                if not raising and load_holds_pose:
                    if reaction is None:
                        reaction = self._reaction_rows(pose)
                    for j in range(2):
                        row = reaction[j]
                        base = f_lu_meas[j] + sum(row[n] * (forces[n] - f_meas[n]) for n in range(3))
                        lu_new = base + row[i] * (f_new - forces[i])
                        raising = raising or (abs(lu_new) > self.load_force_slow and abs(lu_new) > abs(base))
                if raising:
                    target = out[i] + math.copysign(slow_step, target - out[i])
                    f_new = force(i, target)
            refused = self._leg_clamp(i, forces[i], f_new)
            if refused is None and load_holds_pose:
                if reaction is None:
                    reaction = self._reaction_rows(pose)
                for j in range(2):
                    row = reaction[j]
                    base = f_lu_meas[j] + sum(row[n] * (forces[n] - f_meas[n]) for n in range(3))
                    lu_old, lu_new = base, base + row[i] * (f_new - forces[i])
                    ex_new, ex_old = abs(lu_new) - self.load_force_soft, abs(lu_old) - self.load_force_soft
                    if ex_new > 0.0 and ex_new > ex_old + EPS_FORCE:
                        refused = Clamp(f"load_leg_{j + 1}", "force", abs(lu_new), self.load_force_soft)
                        break
            if refused is None and gains is not None:
                f_n, x_n = free_trial(i, target - out[i])
                refused = self._excess_grows(free_f, f_n, free_x, x_n)
                if refused is None:
                    free_f, free_x = f_n, x_n
            if refused is not None:
                clamps.append(refused)
                continue
            out[i] = target
            forces[i] = f_new
        return out

    # ---- load-unit targets ---------------------------------------------------------------------
    def pose_excess(self, pose) -> list[float]:
        """Per axis (pitch, roll): how far [rad] `pose` is beyond the soft work range (> 0: beyond)."""
        return [max(lo - float(x), float(x) - hi) for x, (lo, hi) in zip(pose, self.pose_soft)]

    def _state_excess(self, pose, q_a, f_lu):
        """Clamps-to-be of a static state: VSM forces F(l(x) - q_a) (absolute model), the load-unit
        forces f_lu and the pose; returns [(Clamp, excess)] of the quantities beyond their soft limit."""
        lengths, _, _ = leg_geometry_scalar(self.params, float(pose[0]), float(pose[1]), second_order=False)
        out = []
        for i in range(3):
            f = self.model_force(i, lengths[i], float(q_a[i]))
            ef, ep = self.excess(i, f)
            if ef > 0:
                out.append((Clamp(f"vsm_leg_{i + 1}", "force", abs(f), self.force_soft), ef))
            if ep > 0:
                out.append((Clamp(f"vsm_leg_{i + 1}", "pressure", self.pressure_at(i, f), self.pressure_soft), ep))
        for j, f in enumerate(f_lu):
            e = abs(float(f)) - self.load_force_soft
            if e > 0:
                out.append((Clamp(f"load_leg_{j + 1}", "force", abs(float(f)), self.load_force_soft), e))
        for k, e in enumerate(self.pose_excess(pose)):
            if e > 0:
                out.append((Clamp("pose", ("pitch", "roll")[k], float(pose[k]),
                                  self.pose_soft[k][1] if pose[k] > 0 else self.pose_soft[k][0]), e))
        return out

    def held_state(self, lengths_lu, q_a, pose_guess):
        """(pose, f_lu) when the load unit holds leg lengths `lengths_lu` [m] (rigid legs, eq. 3.3)
        with the VSM at actuator positions q_a [m]: the load unit reacts the VSM torque."""
        pose = kinematics.load_unit_forward(self.load_unit, np.asarray(lengths_lu, dtype=float), x0=pose_guess)
        lengths, _, _ = leg_geometry_scalar(self.params, float(pose[0]), float(pose[1]), second_order=False)
        forces = np.array([self.model_force(i, lengths[i], float(q_a[i])) for i in range(3)])
        f_lu = self._reaction(pose) @ forces if np.all(np.isfinite(forces)) else np.full(2, math.inf)
        return pose, f_lu

    def check_load_position(self, target, q_a, pose) -> Clamp | None:
        """A leg-position target [m] (command time): the pose it gives and the forces there must be
        inside the soft limits (first violation as a Clamp, else None)."""
        try:
            p, f_lu = self.held_state(target, q_a, pose)
        except (ValueError, np.linalg.LinAlgError, RuntimeError):
            return Clamp("pose", "pitch", math.nan, math.nan)
        if not np.all(np.isfinite(p)):
            return Clamp("pose", "pitch", math.nan, math.nan)
        bad = self._state_excess(p, q_a, f_lu)
        return bad[0][0] if bad else None

    def step_load_position(self, measured_lengths, measured_pose, q_a, old, new, clamps: list) -> list[float]:
        """Load-unit leg-length setpoints (2,) [m] of this cycle: the step from `old` to `new` only if no
        quantity of the held state (pose, VSM forces, load forces) grows beyond its soft limit."""
        if all(float(a) == float(b) for a, b in zip(old, new)):
            return [float(v) for v in old]
        try:
            p_old, f_old = self.held_state(old, q_a, measured_pose)
            p_new, f_new = self.held_state(new, q_a, p_old)
        except (ValueError, np.linalg.LinAlgError, RuntimeError):
            clamps.append(Clamp("pose", "pitch", math.nan, math.nan))
            return [float(v) for v in old]
        before = {(c.what, c.quantity): e for c, e in self._state_excess(p_old, q_a, f_old)}
        for c, e in self._state_excess(p_new, q_a, f_new):
            if e > before.get((c.what, c.quantity), 0.0) + 1e-12:
                clamps.append(c)
                return [float(v) for v in old]
        return [float(v) for v in new]

    def check_load_force(self, f_lu, q_a, pose) -> Clamp | None:
        """Leg forces [N] the load unit would apply (command time): the equilibrium they lead to
        (module docstring) must keep the VSM forces, pressures and the pose inside the soft limits."""
        from vsm_control.model.quasistatic import solve_forward
        f_lu = np.asarray(f_lu, dtype=float)
        x = np.asarray(pose, dtype=float)
        try:
            for _ in range(3):      # J_lu depends on the pose: a short fixed-point iteration
                _, jlu, _ = leg_geometry_scalar(self.load_unit, float(x[0]), float(x[1]), second_order=False)
                torque = -(np.array(jlu, dtype=float).T @ f_lu)
                res = solve_forward(self.params, q_a, external_torque=torque, x0=x)
                x_new = np.array(res.pose, dtype=float)
                if not np.all(np.isfinite(x_new)):
                    return Clamp("pose", "pitch", math.nan, math.nan)
                done = np.max(np.abs(x_new - x)) < 1e-6
                x = x_new
                if done:
                    break
        except (ValueError, np.linalg.LinAlgError, RuntimeError, ArithmeticError):
            return Clamp("pose", "pitch", math.nan, math.nan)
        bad = self._state_excess(x, q_a, f_lu)
        return bad[0][0] if bad else None
