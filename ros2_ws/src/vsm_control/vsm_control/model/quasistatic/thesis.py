"""The thesis's way (Alg. 2, 4, 5): scipy least_squares over all unknowns with numeric Jacobians.

Reference implementations for comparisons and the benchmark only; not used by the solvers. Each
leg with its own spring (eq. 3.16), bounds |q_f| < d0 of that leg.
"""
from __future__ import annotations

import numpy as np

from ..kinematics import _pose, leg_geometry_scalar
from ..params import VSMParams
from .limits import vec


def _spring_arrays(params: VSMParams):
    """Per-leg (kappa, c_a, c_b, d_a, d_b, d0 (1 - 1e-6)) as arrays (3,)."""
    sp = params.springs
    out = [np.array([getattr(s, name) for s in sp], dtype=float) for name in ("kappa", "c_a", "c_b", "d_a", "d_b")]
    return (*out, np.array([s.d0 for s in sp]) * (1.0 - 1e-6))


def thesis_inverse_stiffness(params: VSMParams, pose, pitch_stiffness: float, roll_stiffness: float, x0=None):
    """Alg. 5: unknowns (q_a, q_f) (6), residuals l - q_a - q_f (3), K_bb - k_bb, K_gg - k_gg and
    the balancing equation q_a1 - q_a2; least_squares with 2-point numeric Jacobians and bounds
    |q_f| < d0. External load is ignored (as in the thesis). Returns the scipy OptimizeResult."""
    from scipy.optimize import least_squares

    from ..stiffness import stiffness_matrix

    beta, gamma = _pose(pose)
    lengths = np.array(leg_geometry_scalar(params, beta, gamma, second_order=False)[0])
    d0 = _spring_arrays(params)[5]

    def residual(z):
        qa, qf = z[:3], z[3:]
        try:
            k = stiffness_matrix(params, (beta, gamma), qa)
        except ValueError:
            k = np.full((2, 2), 1e9)
        return np.concatenate([lengths - qa - qf, [k[0, 0] - pitch_stiffness, k[1, 1] - roll_stiffness,
                                                   qa[0] - qa[1]]])

    if x0 is None:
        qf0 = np.full(3, 0.1 * d0)  # q_f = 0 is a stationary point of K: start off it
        x0 = np.concatenate([lengths - qf0, qf0])
    lo = np.concatenate([np.zeros(3), -d0])
    hi = np.concatenate([np.full(3, np.inf), d0])
    return least_squares(residual, x0, bounds=(lo, hi), jac="2-point")


def thesis_inverse(params: VSMParams, pose, external_torque, x0=None):
    """Alg. 4: unknowns (q_a, q_f), residuals l - q_a - q_f (3), J†ᵀτ - f (2), q_a1 - q_a2;
    least_squares with numeric Jacobians and bounds |q_f| < d0. Returns the scipy OptimizeResult."""
    from scipy.optimize import least_squares

    beta, gamma = _pose(pose)
    f = np.array(vec(external_torque, 2, "external_torque", "Nm"))
    lengths, jac, _ = leg_geometry_scalar(params, beta, gamma, second_order=False)
    lengths = np.array(lengths)
    jac = np.array(jac)
    k, c_a, c_b, d_a, d_b, d0 = _spring_arrays(params)

    def residual(z):
        qa, qf = z[:3], z[3:]
        tau = c_a * (d_a + qf) ** -k - c_b * (d_b - qf) ** -k
        return np.concatenate([lengths - qa - qf, jac.T @ tau - f, [qa[0] - qa[1]]])

    if x0 is None:
        x0 = np.concatenate([lengths, np.zeros(3)])
    lo = np.concatenate([np.zeros(3), -d0])
    hi = np.concatenate([np.full(3, np.inf), d0])
    return least_squares(residual, x0, bounds=(lo, hi), jac="2-point")


def thesis_forward(params: VSMParams, q_a, external_torque=(0.0, 0.0), x0=None):
    """Alg. 2: unknowns (beta, gamma, q_f) (5), residuals l - q_a - q_f (3) and J†ᵀτ - f (2);
    least_squares with numeric Jacobians and bounds |q_f| < d0. Returns the scipy OptimizeResult."""
    from scipy.optimize import least_squares

    qa = np.array(vec(q_a, 3, "q_a", "m"))
    f = np.array(vec(external_torque, 2, "external_torque", "Nm"))
    k, c_a, c_b, d_a, d_b, d0 = _spring_arrays(params)

    def residual(z):
        lengths, jac, _ = leg_geometry_scalar(params, z[0], z[1], second_order=False)
        qf = z[2:]
        tau = c_a * (d_a + qf) ** -k - c_b * (d_b - qf) ** -k
        return np.concatenate([np.array(lengths) - qa - qf, np.array(jac).T @ tau - f])

    if x0 is None:
        x0 = np.zeros(5)
    lo = np.concatenate([[-1.5, -1.5], -d0])
    hi = np.concatenate([[1.5, 1.5], d0])
    return least_squares(residual, x0, bounds=(lo, hi), jac="2-point")
