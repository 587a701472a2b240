"""The contract between the simulated CAN devices and whatever rig model feeds them.

The simulated devices (`vsm_sim.devices`) only know this interface; the rig behind it is
either the quasi-static stand-in (`vsm_sim.quasistatic_rig`) or the dynamic model
(`vsm_sim.physics`). Everything is SI: m, m/s, N, rad.

Frames: pose = [beta, gamma] = [pitch about y_b, roll about x_b] of the end-effector
(ring = pitch, plate = roll), rotation convention from the rig parameters (thesis eq. 3.2,
intrinsic R = Rx(gamma) Ry(beta) by default).

Leg indices: VSM legs 0..2 (thesis legs 1..3, leg 3 = front, on the x axis);
load-unit legs 0..1 (the control unit's rigid non-redundant 2-leg mechanism under the
end-effector).
"""
from __future__ import annotations

from typing import Protocol

import numpy as np


class RigModel(Protocol):
    """What a rig model offers the simulated devices. Called from one thread only."""

    # --- inputs -----------------------------------------------------------------------
    def set_actuator_targets(self, q_a_target: np.ndarray) -> None:
        """Position setpoints of the 3 VSM spindle drives (CSP) [m], actuator coordinate q_a."""

    def set_load_unit_targets(self, target: np.ndarray, mode: str) -> None:
        """Setpoints of the 2 load-unit drives: mode 'position' -> leg lengths [m],
        mode 'force' -> leg forces [N] (positive = the leg pushes)."""

    def set_external_torque(self, torque: np.ndarray) -> None:
        """Extra torque t = [t_beta, t_gamma] [Nm] (frame {b}) applied ON the end-effector by the
        environment: +t turns the pose by +K^-1 t. In the model's (thesis eq. 3.12) sense the legs
        then carry the load f = -t (quasistatic.solve_forward(external_torque=f))."""

    def set_drives_enabled(self, enabled: np.ndarray) -> None:
        """Per drive (3 VSM + 2 load unit) whether its power stage holds/follows its target;
        a disabled or quick-stopped drive brakes and holds its position."""

    def step(self, dt: float) -> None:
        """Advance the rig by dt seconds."""

    # --- true state (sensor models add noise/offset/quantisation on top) -------------
    @property
    def time(self) -> float: ...           # [s] simulated time
    @property
    def actuator_positions(self) -> np.ndarray: ...   # (3,) q_a [m]
    @property
    def actuator_velocities(self) -> np.ndarray: ...  # (3,) [m/s]
    @property
    def leg_forces(self) -> np.ndarray: ...           # (3,) spring force, sign of eq. 3.17 [N]
    @property
    def pose(self) -> np.ndarray: ...                 # (2,) [beta, gamma] [rad]
    @property
    def load_unit_positions(self) -> np.ndarray: ...  # (2,) load-unit leg lengths [m]
    @property
    def load_unit_forces(self) -> np.ndarray: ...     # (2,) load-unit leg forces [N]
