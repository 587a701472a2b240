"""The sensors' cross-check through the spring model (analytic redundancy), one leg at a time.

Each leg's spring model force for the measured pose x and actuator coordinate q_a,i (eq. 3.3, 3.4,
3.16 with that leg's own law, VSMParams.laws[i]):

    F_model,i = F_i(|d_i(x)| - q_a,i)       (the piston on an end stop outside the chamber range: +-inf)

against the measured (calibrated) leg force F_i. The admissible band is stated in proportion to what
calibration leaves of the model's error:

    |F_i - F_model,i| <= floor + relative * |F_model,i| + F_seal,i

  floor     [N] noise, quantisation and sampling skew of force, angle and position readings
            (config/driver.yaml feedback.plausibility_force_tolerance);
  relative  [-] what calibration leaves of the load cell's gain and of the spring law (filling
            pressures, dead volumes) and geometry, all proportional to the force
            (feedback.plausibility_relative_tolerance);
  F_seal,i  [N] the calibrated Coulomb friction of the leg's piston (rig file calibration.seal_friction):
            the load cell in series with the cylinder carries the gas force +-F_seal while the piston
            moves or sticks, so friction widens the band by exactly +-F_seal.
A leg beyond its band for `cycles` consecutive cycles is reported (a stuck, disconnected or drifting
force or angle sensor, or a rig file that does not describe the rig). Legs whose drive is not
referenced (an incremental drive before homing) are not evaluated: their q_a is unknown.
Scalar code: runs every cycle. Units N, m, rad; legs 0..2 = thesis legs 1..3.
"""
from __future__ import annotations

import math
from typing import Sequence

from vsm_control.model import kinematics
from vsm_control.model.params import VSMParams


class SpringCrossCheck:
    """Per-leg consecutive mismatch counters of the spring-model cross-check (module docstring)."""

    def __init__(self, params: VSMParams, floor: float, relative: float, cycles: int):
        self.params = params
        self.floor = float(floor)
        self.relative = float(relative)
        self.cycles = int(cycles)
        self._laws = params.laws
        self._friction = tuple(float(f) for f in params.calibration.seal_friction)
        self._counts = [0, 0, 0]

    def reset(self) -> None:
        self._counts = [0, 0, 0]

    def band(self, leg: int, model_force: float) -> float:
        """Admissible |measured - model| [N] of `leg` at this model force."""
        return self.floor + self.relative * abs(model_force) + self._friction[leg]

    def model_forces(self, pose, actuator_positions) -> list[float]:
        """F_i(|d_i(x)| - q_a,i) [N] per leg (eq. 3.3, 3.4, 3.16); +-inf beyond the chamber range."""
        lengths, _, _ = kinematics.leg_geometry_scalar(self.params, float(pose[0]), float(pose[1]),
                                                       second_order=False)
        out = []
        for law, length, q_a in zip(self._laws, lengths, actuator_positions):
            q = length - float(q_a)
            out.append(law.force(q) if -law.d_a < q < law.d_b else math.copysign(math.inf, -q))
        return out

    def check(self, forces: Sequence[float], pose, actuator_positions,
              legs: Sequence[bool] = (True, True, True)) -> str | None:
        """Count this cycle's mismatches of the legs in `legs`; the first leg beyond its band for
        `cycles` cycles as a reason, else None."""
        model = self.model_forces(pose, actuator_positions)
        counts = self._counts
        for i in range(3):
            if not legs[i]:
                counts[i] = 0
                continue
            m = model[i]
            beyond = not math.isfinite(m) or abs(m - forces[i]) > self.band(i, m)
            counts[i] = counts[i] + 1 if beyond else 0
        for i in range(3):
            if counts[i] >= self.cycles:
                band = self.band(i, model[i]) if math.isfinite(model[i]) else math.inf
                return (f"leg {i + 1} sensors implausible: measured force {forces[i]:.1f} N, spring model "
                        f"{model[i]:.1f} N (band +-{band:.1f} N) at the measured pose and actuator position for "
                        f"{counts[i]} cycles (stuck or faulty force/angle sensor, or a rig file that does not "
                        "describe the rig?)")
        return None
