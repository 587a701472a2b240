"""What one hold of the stiffness experiment measured (shared by the ROS and the direct runner)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class ExperimentFailed(RuntimeError):
    """The rig refused or faulted: the message says why."""


class StartupFailed(ExperimentFailed):
    """The driver did not come up (configure or activate failed): nothing has moved; a new session
    (fresh processes) may succeed."""


@dataclass
class Hold:
    torque: np.ndarray          # (2,) [Nm] commanded on the end-effector
    pose: np.ndarray            # (2,) [rad] mean measured pose
    pose_sem: np.ndarray        # (2,) [rad] standard error of that mean
    actuator_lengths: np.ndarray  # (3,) [m] mean
    measured_torque: np.ndarray  # (2,) [Nm] J_lu^T F_lu from the control unit's load cells, mean
    leg_forces: np.ndarray      # (3,) [N] mean
    homed: tuple
    samples: int
