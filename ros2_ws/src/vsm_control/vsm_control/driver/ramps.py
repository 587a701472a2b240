"""The setpoints of one RUNNING cycle: rate-limited toward the last valid command, held when it is stale.

  VSM drives   each target q_a moves toward the commanded length by at most v * dt per cycle
               (v: the command's velocity limit, at most config/driver.yaml vsm_drives.velocity_limit);
               no ActuatorCommand for watchdog_timeout: the setpoints hold where they are.
  load unit    'position': leg lengths at load_drives.velocity_limit; 'force': leg forces at
               load_drives.force_rate_limit [N/s] in CST mode; while a drive's mode of operation
               changes, its setpoints follow the measurement (bumpless switch).
Units SI: m, m/s, N, N/s, s.
"""
from __future__ import annotations

import math

import numpy as np

from vsm_control.canbus import cia402

from .feedback import DriveCtl
from .safety import LoadTarget, SafetyLimits, step_toward


def ramp_vsm(drives: list[DriveCtl], goal: np.ndarray | None, velocity: float, command_age: float,
             limits: SafetyLimits, dt: float, warnings: list[str]) -> bool:
    """Step the VSM drives' setpoints toward `goal` [m] at `velocity` [m/s] for one cycle of `dt` [s].
    Returns True when holding (no goal, or its command is `command_age` [s] old, beyond the watchdog)."""
    if goal is not None and command_age <= limits.watchdog_timeout:
        step = velocity * dt
        for c, target in zip(drives, goal):
            c.setpoint = step_toward(c.setpoint, float(target), step)
        return False
    if goal is not None:
        warnings.append(f"command watchdog: no ActuatorCommand for {command_age:.3f} s, holding")
    return True


def ramp_load(drives: list[DriveCtl], target: LoadTarget, limits: SafetyLimits, dt: float,
              warnings: list[str]) -> None:
    """Mode of operation and setpoints of the load-unit drives toward `target` for one cycle."""
    for j, c in enumerate(drives):
        c.mode_wanted = cia402.MODE_CST if target.mode == "force" else cia402.MODE_CSP
        if c.mode_shown != c.mode_wanted:
            # switching: hold the position, keep the force setpoint at the measured force (bumpless)
            c.track()
            warnings.append(f"{c.drive.name}: switching to mode {c.mode_wanted}")
        elif target.mode == "position":
            c.setpoint = step_toward(c.setpoint, float(target.values[j]), limits.load_velocity_limit * dt)
        elif target.mode == "force":
            c.force_setpoint = step_toward(c.force_setpoint, float(target.values[j]), limits.load_force_rate_limit * dt)
            if math.isfinite(c.position):
                c.setpoint = c.position
