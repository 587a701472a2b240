"""The experiment's plan: for every grid point of config/stiffness_experiment.yaml the actuator
lengths that hold it and the torque steps, all checked against the rig file before anything moves.

Grid point (pitch, roll, preload s): q_a from the inverse quasi-static model at zero load with
objective 'preload' (vsm_control.model.quasistatic, thesis Alg. 2-5). Torque step per axis
t_a = clip(deflection * K_aa, min_torque, max_torque) [Nm] with the model's K (eq. 3.18). Each hold's
equilibrium under its torque t (the legs carry f = -t) is solved forward at those lengths and must
exist inside the work range and every limit: a grid the rig cannot run is refused (PlanError, the
tool's exit 2) with the point and the reason.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vsm_control.model.params import VSMParams
from vsm_control.model.quasistatic import solve_forward, solve_inverse

from .identification import step_torques
from .settings import ExperimentSettings


class PlanError(ValueError):
    """The grid (or its steps) cannot be run on this rig file: names the point and the reason."""


@dataclass(frozen=True)
class GridPoint:
    index: int
    pitch: float               # [rad] commanded pose
    roll: float                # [rad]
    preload: float             # [N]
    actuator_lengths: np.ndarray   # (3,) [m]
    model_k: np.ndarray        # (2,2) [Nm/rad] at the commanded pose
    torque_step: np.ndarray    # (2,) [Nm]
    torques: np.ndarray        # (m, 2) [Nm] the holds' torques on the end-effector
    predicted_poses: np.ndarray  # (m, 2) [rad] the model's equilibria of the holds


def _point(params: VSMParams, settings: ExperimentSettings, index: int, pitch: float, roll: float,
           preload: float) -> GridPoint:
    where = f"grid point {index} (pitch {pitch:g} rad, roll {roll:g} rad, preload {preload:g} N)"
    sol = solve_inverse(params, (pitch, roll), (0.0, 0.0), "preload", preload=preload, report_range=False)
    if not sol.success:
        raise PlanError(f"{where}: {sol.status}: {sol.reason}")
    k = np.array(sol.stiffness_matrix)
    step = np.clip(settings.deflection * np.diag(k), settings.min_torque, settings.max_torque)
    torques = step_torques(settings.pattern, step)
    predicted = []
    for t in torques:
        fwd = solve_forward(params, sol.actuator_lengths, external_torque=-t, x0=(pitch, roll))
        if not fwd.success or getattr(fwd, "violations", ()):
            reason = fwd.reason or "; ".join(getattr(fwd, "violations", ())) or fwd.status
            raise PlanError(f"{where}: the step {t.tolist()} Nm has no admissible equilibrium: {reason}")
        predicted.append(np.array(fwd.pose))
    return GridPoint(index, pitch, roll, preload, np.array(sol.actuator_lengths), k, step, torques,
                     np.array(predicted))


def make_plan(params: VSMParams, settings: ExperimentSettings) -> list[GridPoint]:
    """Every grid point's lengths and steps (PlanError on the first point the rig cannot run)."""
    return [_point(params, settings, i, *g) for i, g in enumerate(settings.grid())]
