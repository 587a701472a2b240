"""The demo's truth evaluation (`./vsm demo --truth T`): the stiffness the simulated rig really has.

At every sample, from the truth file (never read by the driver or the controller):
  true pose  x = raw angle reading - truth angle offset; the driver corrects RigState's pose with
             the rig file's calibration (an ideal/absent calibration = raw), so the raw reading is
             RigState's pose put back through that calibration;
  true q_a   RigState's actuator positions, minus the truth's encoder offset for a drive that does
             not report itself homed (RigState.homed: its counter still counts from power-up);
  true K     vsm_control.model.stiffness at (x, q_a) with the truth's parameters (eq. 3.18),
which the report compares with the controller's commanded K (ControllerState's solution).
"""
from __future__ import annotations

import numpy as np

from vsm_control.model.params import VSMParams
from vsm_control.model.stiffness import stiffness
from vsm_sim.truth import load_truth


class TruthStiffness:
    def __init__(self, truth_path, params: VSMParams):
        self.truth = load_truth(truth_path)
        self.params = params
        self.encoder_offset = np.array(self.truth.imperfections.encoder_offset[:3])
        self.angle_offset = np.array(self.truth.imperfections.angle_offset)

    def configuration(self, pose, actuator_positions, homed) -> tuple[np.ndarray, np.ndarray]:
        """(true pose, true q_a) of a RigState's pose, actuator positions and homed flags."""
        raw = self.params.calibration.sensor_pose(np.asarray(pose, dtype=float))
        homed = np.asarray(list(homed)[:3], dtype=bool) if len(homed) >= 3 else np.zeros(3, dtype=bool)
        q_a = np.asarray(actuator_positions, dtype=float) - np.where(homed, 0.0, self.encoder_offset)
        return raw - self.angle_offset, q_a

    def row(self, rs) -> dict:
        """The demo row's true_k_* columns for RigState `rs` (empty when the truth has no valid spring
        state there, e.g. during a fault)."""
        pose, q_a = self.configuration((rs.pitch, rs.roll), rs.actuator_positions, rs.homed)
        try:
            k = stiffness(self.truth.params, pose, q_a).matrix
        except ValueError:
            return {}
        return {"true_k_pitch": k[0, 0], "true_k_roll": k[1, 1], "true_k_offdiag": k[0, 1]}
