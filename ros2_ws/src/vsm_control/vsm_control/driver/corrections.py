"""The sensor corrections of the rig file's `calibration:` section, applied to every cycle's feedback
before any check and before RigState (vsm_control.model.calibration.SensorCalibration).

  forces   corrected = (raw - offset) / gain [N], channels 0..2 the VSM leg load cells, 3..4 the two
           control-unit legs (sign of eq. 3.17: positive = the leg pushes);
  angles   pose = raw - angle_offset [rad], [pitch beta, roll gamma] of {b} against {s}.
Positions are not corrected here: an incremental drive's counter is referenced by homing
(vsm_control.driver.homing). Scalar code (runs every cycle); the ideal calibration is the identity
and costs nothing. The Tare service (driver.tare) reads the raw measurement, never the corrected one.
"""
from __future__ import annotations

import numpy as np

from vsm_control.model.calibration import SensorCalibration

from .safety import Measurement


class SensorCorrection:
    """`apply(raw) -> corrected` Measurement for one SensorCalibration."""

    def __init__(self, calibration: SensorCalibration):
        self.calibration = calibration
        self.identity = calibration.is_ideal
        self._vsm = tuple(zip(calibration.force_offset[:3], calibration.force_gain[:3]))
        self._load = tuple(zip(calibration.force_offset[3:], calibration.force_gain[3:]))
        self._angle = tuple(calibration.angle_offset)

    def apply(self, raw: Measurement) -> Measurement:
        if self.identity:
            return raw
        forces = [(float(f) - o) / g for f, (o, g) in zip(raw.leg_forces, self._vsm)]
        load = [(float(f) - o) / g for f, (o, g) in zip(raw.load_forces, self._load)]
        pose = [float(x) - o for x, o in zip(raw.pose, self._angle)]
        return Measurement(actuator_positions=raw.actuator_positions, leg_forces=np.array(forces),
                           pose=np.array(pose), load_positions=raw.load_positions, load_forces=np.array(load))
