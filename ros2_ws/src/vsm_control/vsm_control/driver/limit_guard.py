"""The cycle's guard of the setpoints driver.ramps computed: soft limits (driver.soft_limits) and the
slow start after every enable (activate, recover). Plain Python, called with the cycle's lock held.

  soft limits   each VSM step, and each load-unit leg-position step, is taken only if no predicted
                quantity grows beyond its soft limit (what was refused: `clamps`, for RigState and
                /diagnostics);
  slow start    for soft_limits.start_time [s] after the drives reach OPERATION ENABLED every
                setpoint moves at most recovery_velocity [m/s] from where it was (the drive's
                target was set to its actual position before enabling, driver.cycle): a
                controller's old command cannot make the rig jump on re-enable.
Units SI (m, m/s, s).
"""
from __future__ import annotations

import math

import numpy as np

from .soft_limits import Clamp, SoftLimits


class LimitGuard:
    def __init__(self, limits):
        self.limits = limits
        self.soft = SoftLimits(limits, limits.soft) if limits.soft is not None else None
        self.clamps: tuple[Clamp, ...] = ()
        self.clamp_cycles = 0                   # cycles with at least one clamp since start
        self._enabled_at = -math.inf

    def enabled(self, now: float) -> None:
        """The drives have just been enabled (activate or recover): the slow start begins."""
        self._enabled_at = now

    def slow(self, now: float) -> bool:
        return self.soft is not None and now - self._enabled_at < self.limits.soft.start_time

    def apply(self, now: float, dt: float, vsm, load, old_vsm, old_load, measurement, load_mode: str) -> None:
        """Correct the setpoints of the DriveCtl lists `vsm`, `load` (just stepped by driver.ramps
        from `old_vsm`, `old_load`) in place."""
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
        if any(a != b for a, b in zip(new, old_vsm)):
            out = soft.step_vsm(m.pose, m.actuator_positions, m.leg_forces, m.load_forces, old_vsm, new,
                                load_mode != "force", clamps)
            for c, v in zip(vsm, out):
                c.setpoint = v
        if load and load_mode == "position":
            new_l = [c.setpoint for c in load]
            out = soft.step_load_position(m.load_positions, m.pose, [c.setpoint for c in vsm], old_load, new_l,
                                          clamps)
            for c, v in zip(load, out):
                c.setpoint = v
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
        if target.mode == "position":
            bad = soft.check_load_position(target.values, q_a, pose)
        else:
            bad = soft.check_load_force(target.values, q_a, pose)
        if bad is None:
            return ""
        if not math.isfinite(bad.value):
            return f"load {target.mode} {np.asarray(target.values).tolist()}: no equilibrium in the work range"
        return (f"load {target.mode} {np.asarray(target.values).round(4).tolist()} refused: "
                f"{bad.text().replace('held at', 'would pass')} at the resulting equilibrium")
