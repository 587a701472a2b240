"""The cycle's guard of the setpoints driver.ramps computed: soft limits (driver.soft_limits) and the
slow start after every enable (activate, recover). Plain Python, called with the cycle's lock held.

  soft limits   each VSM step, each load-unit leg-position step and (free ankle) each load-unit
                force step is taken only if no predicted quantity grows beyond its soft limit (what
                was refused: `clamps`, for RigState and /diagnostics);
  limit recovery after a fault on a measured limit (500 N, 10 bar, spring stroke, actuator stroke, work
                range), recover() is allowed while the value is still beyond it: the driver then
                moves at recovery_velocity, only in steps the soft limits admit (toward the
                admissible side), and faults again only if an excess grows by more than
                LIMIT_RECOVERY_TOLERANCE (of its unit) over what it was at recover; back inside
                every hard limit, normal operation resumes (both logged with the reason);
  slow start    for soft_limits.start_time [s] after the drives reach OPERATION ENABLED every
                setpoint moves at most recovery_velocity [m/s] from where it was (the drive's
                target was set to its actual position before enabling, driver.cycle): a
                controller's old command cannot make the rig jump on re-enable.
Units SI (m, m/s, s).
"""
from __future__ import annotations

import logging
import math

import numpy as np

from .soft_limits import Clamp, SoftLimits

logger = logging.getLogger(__name__)

CACHE_Q = 1e-4          # [m] a load check stays valid while the actuators moved less than this
CACHE_POSE = 1e-3       # [rad] and the pose less than this

#: growth of an excess during limit recovery that faults again: [N] for forces (pressure as force),
#: [m] positions, [rad] pose (one unit each: the noise of the readings, not a motion)
LIMIT_RECOVERY_TOLERANCE = {"force": 5.0, "pressure": 5.0, "stroke": 5.0, "position": 2e-4, "pose": 2e-3}
#: substrings of the FeedbackMonitor reasons that are measured limits (not sensor faults)
LIMIT_REASONS = ("exceeds", "beyond the", "outside")


def limit_excess(limits, m) -> dict:
    """{(what, kind): excess} of measurement `m` beyond the hard limits (driver.safety.FeedbackMonitor's
    limits: 500 N + force_margin, 10 bar, spring stroke as force intervals, actuator strokes + margin,
    work range + pose_margin); only the quantities beyond (excess > 0)."""
    out = {}
    f_lim = limits.max_leg_force + limits.force_margin
    for i, (f, law) in enumerate(zip(m.leg_forces, limits.params.laws)):
        f = float(f)
        if abs(f) > f_lim:
            out[(f"vsm_leg_{i + 1}", "force")] = abs(f) - f_lim
        q_lo, q_hi = law.deflection_for_pressure(limits.max_chamber_pressure)
        lo, hi = law.force(q_hi), law.force(q_lo)
        if not lo <= f <= hi:
            out[(f"vsm_leg_{i + 1}", "pressure")] = max(lo - f, f - hi)
        stroke = float(limits.params.limits.spring_strokes[i])
        lo, hi = law.force(stroke), law.force(-stroke)
        if not lo <= f <= hi:
            out[(f"vsm_leg_{i + 1}", "stroke")] = max(lo - f, f - hi)
    lf = limits.load_max_force + limits.force_margin
    for j, f in enumerate(m.load_forces):
        if abs(float(f)) > lf:
            out[(f"load_leg_{j + 1}", "force")] = abs(float(f)) - lf
    for i, (q, lo, hi) in enumerate(zip(m.actuator_positions, limits.actuator_min, limits.actuator_max)):
        e = max(lo - limits.vsm_position_margin - q, q - hi - limits.vsm_position_margin)
        if e > 0:
            out[(f"vsm_leg_{i + 1}", "position")] = float(e)
    for j, (q, lo, hi) in enumerate(zip(m.load_positions, limits.load_min, limits.load_max)):
        e = max(lo - limits.load_position_margin - q, q - hi - limits.load_position_margin)
        if e > 0:
            out[(f"load_leg_{j + 1}", "position")] = float(e)
    for k, (lo, hi) in enumerate((limits.pitch_range, limits.roll_range)):
        e = max(lo - limits.pose_margin - m.pose[k], m.pose[k] - hi - limits.pose_margin)
        if e > 0:
            out[("pose", ("pitch", "roll")[k])] = float(e)
    return out


class LimitGuard:
    def __init__(self, limits):
        self.limits = limits
        self.soft = SoftLimits(limits, limits.soft) if limits.soft is not None else None
        self.clamps: tuple[Clamp, ...] = ()
        self.clamp_cycles = 0                   # cycles with at least one clamp since start
        self._enabled_at = -math.inf
        #: limit recovery: the excesses at recover ({} when not recovering)
        self.recovery_baseline: dict = {}
        self.recovery_reason = ""
        self._load_cache = None

    def enabled(self, now: float) -> None:
        """The drives have just been enabled (activate or recover): the slow start begins."""
        self._enabled_at = now

    def slow(self, now: float) -> bool:
        return self.soft is not None and (bool(self.recovery_baseline)
                                          or now - self._enabled_at < self.limits.soft.start_time)

    # ---- limit recovery --------------------------------------------------------------------------
    def begin_limit_recovery(self, reason: str, measurement) -> None:
        self.recovery_baseline = limit_excess(self.limits, measurement) or {("fault", "limit"): 0.0}
        self.recovery_reason = reason
        logger.warning("limit recovery: recover while %s; moving out at %g m/s, only toward the admissible "
                       "side", reason, self.limits.soft.recovery_velocity if self.limits.soft else 0.0)

    def screen(self, reason: str, measurement) -> str:
        """During limit recovery: `reason` of the feedback monitor is dropped while it is a measured
        limit whose excess has not grown (see the module docstring); returns the reason to fault on."""
        if not self.recovery_baseline or measurement is None:
            return reason
        now = limit_excess(self.limits, measurement)
        for key, e in now.items():
            if e > self.recovery_baseline.get(key, 0.0) + LIMIT_RECOVERY_TOLERANCE.get(key[1], 0.0):
                return (f"limit recovery: {key[0]} {key[1]} moved further beyond its limit "
                        f"({e:.4g} over, {self.recovery_baseline.get(key, 0.0):.4g} at recover)")
        for key in list(self.recovery_baseline):     # an excess that shrinks tightens the bound
            self.recovery_baseline[key] = min(self.recovery_baseline[key], now.get(key, 0.0))
        if not now:
            logger.warning("limit recovery finished: back inside every limit (was: %s)", self.recovery_reason)
            self.recovery_baseline, self.recovery_reason = {}, ""
            return reason
        if reason and any(s in reason for s in LIMIT_REASONS) and "implausible" not in reason:
            return ""
        return reason

    def end_limit_recovery(self) -> None:
        self.recovery_baseline, self.recovery_reason = {}, ""

    def apply(self, now: float, dt: float, vsm, load, old_vsm, old_load, measurement, load_mode: str,
              old_load_force=None) -> None:
        """Correct the setpoints of the DriveCtl lists `vsm`, `load` (just stepped by driver.ramps
        from `old_vsm`, `old_load` [m] and, in force mode, the force setpoints `old_load_force` [N])
        in place."""
        clamps: list[Clamp] = []
        soft = self.soft
        if soft is None or measurement is None:
            self.clamps = ()
            return
        if self.slow(now):
            step = self.limits.soft.recovery_velocity * dt
            for c, o in zip(vsm, old_vsm):
                c.setpoint = o + max(-step, min(step, c.setpoint - o))
            for c, o in zip(load, old_load):
                if load_mode != "force":
                    c.setpoint = o + max(-step, min(step, c.setpoint - o))
        m = measurement
        new = [c.setpoint for c in vsm]
        vsm_moves = any(a != b for a, b in zip(new, old_vsm))
        force_moves = bool(load) and load_mode == "force" and old_load_force is not None and \
            any(c.force_setpoint != o for c, o in zip(load, old_load_force))
        # free ankle: one linearisation of this measurement serves both checks
        gains = soft.free_ankle_gains(m.pose, m.actuator_positions, m.load_forces) \
            if load_mode == "force" and (vsm_moves or force_moves) else None
        if vsm_moves:
            out = soft.step_vsm(m.pose, m.actuator_positions, m.leg_forces, m.load_forces, old_vsm, new,
                                load_mode != "force", clamps, self.limits.soft.slow_velocity * dt, gains)
            for c, v in zip(vsm, out):
                c.setpoint = v
        if load and load_mode == "position":
            new_l = [c.setpoint for c in load]
            out = soft.step_load_position(m.load_positions, m.pose, [c.setpoint for c in vsm], old_load, new_l,
                                          clamps)
            for c, v in zip(load, out):
                c.setpoint = v
        if force_moves:
            new_f = [c.force_setpoint for c in load]
            out = soft.step_load_force(m.pose, m.actuator_positions, m.leg_forces, m.load_forces,
                                       [c.setpoint for c in vsm], old_load_force, new_f, clamps, gains)
            for c, v in zip(load, out):
                c.force_setpoint = v
        self.clamps = tuple(clamps)
        if clamps:
            self.clamp_cycles += 1

    def describe(self) -> str:
        """'vsm_leg_2 force 452 N held at the soft limit 450 N; ...' ('' when nothing is clamped)."""
        return "; ".join(c.text() for c in self.clamps)

    def check_load(self, target, q_a, pose) -> str:
        """A validated LoadTarget against the soft limits at the measured state: '' or the reason."""
        soft = self.soft
        if soft is None or target.mode == "hold":
            return ""
        if pose is None or q_a is None or not (np.all(np.isfinite(pose)) and np.all(np.isfinite(q_a))):
            return "no measured pose to check the load against"
        # A command repeated at its publisher's rate (the usual case) at about the same state: the
        # last answer stands (the equilibrium solve is ~10 ms of the node's thread, not the cycle's).
        key = (target.mode, tuple(float(v) for v in target.values))
        cached = self._load_cache
        if cached is not None and cached[0] == key and np.max(np.abs(np.asarray(q_a) - cached[1])) < CACHE_Q \
                and np.max(np.abs(np.asarray(pose) - cached[2])) < CACHE_POSE:
            return cached[3]
        answer = self._check_load(target, q_a, pose)
        self._load_cache = (key, np.array(q_a, dtype=float), np.array(pose, dtype=float), answer)
        return answer

    def _check_load(self, target, q_a, pose) -> str:
        soft = self.soft
        try:
            if target.mode == "position":
                bad = soft.check_load_position(target.values, q_a, pose)
            else:
                bad = soft.check_load_force(target.values, q_a, pose)
        except Exception as exc:      # a model that cannot answer refuses the load (never ends the node)
            return f"load {target.mode}: the soft-limit check failed ({type(exc).__name__}: {exc}), refused"
        if bad is None:
            return ""
        if not math.isfinite(bad.value):
            return f"load {target.mode} {np.asarray(target.values).tolist()}: no equilibrium in the work range"
        return (f"load {target.mode} {np.asarray(target.values).round(4).tolist()} refused: "
                f"{bad.text().replace('held at', 'would pass')} at the resulting equilibrium")
