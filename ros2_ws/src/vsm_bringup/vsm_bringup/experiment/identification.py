"""Stiffness identification from torque steps at fixed actuator lengths (issue #15, thesis 4.7).

At fixed actuator lengths q_a the control unit applies torques t_j [Nm] ON the end-effector (frame
{b}, LoadCommand.torque; measured by its load cells, t = J_lu^T F_lu); the VSM legs then carry
f_j = -t_j (eq. 3.12), and with K = -df/dx the settled pose of hold j is, to first order about the
unloaded pose x0,

    x_j = x0 + C t_j,        C = K^-1 (compliance [rad/Nm], symmetric),

since t = -f and -df = K dx gives dt = K dx. The holds' mean poses x_j [rad] (each with the
standard error of its mean, s_j) are fitted by weighted linear least squares for the five unknowns
p = [x0_pitch, x0_roll, C_pp, C_pr, C_rr] (C symmetric: K is a Hessian of the potential at fixed
q_a). The covariance is (A^T W A)^-1, scaled by the reduced chi^2 when that exceeds 1 (the scatter
between holds is then larger than the within-hold noise says: e.g. slow drift or friction). K = C^-1
and its standard deviations follow by first-order propagation, dK = -K dC K.

Symmetric steps (+t and -t about the same pose) cancel the first-order nonlinearity of K(x): the
fitted C is the secant compliance, equal to the tangent one up to O(dx^2).
Plain numpy, no ROS.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

N_PARAMS = 5     # x0_pitch, x0_roll, C_pp, C_pr, C_rr


@dataclass(frozen=True)
class Identified:
    """K [Nm/rad] (2,2) with the standard deviations of its entries (2,2), the unloaded pose x0 [rad]
    (2,) with its std, the compliance C [rad/Nm], the residuals' rms [rad] and the reduced chi^2."""

    k: np.ndarray
    k_std: np.ndarray
    x0: np.ndarray
    x0_std: np.ndarray
    compliance: np.ndarray
    residual_rms: float
    reduced_chi2: float
    holds: int

    @property
    def entries(self) -> dict:
        """k_identified_{pitch, roll, offdiag} and their *_std [Nm/rad]."""
        k, s = self.k, self.k_std
        return {"k_identified_pitch": float(k[0, 0]), "k_identified_roll": float(k[1, 1]),
                "k_identified_offdiag": float(k[0, 1]), "k_identified_pitch_std": float(s[0, 0]),
                "k_identified_roll_std": float(s[1, 1]), "k_identified_offdiag_std": float(s[0, 1])}


def _design(torques: np.ndarray) -> np.ndarray:
    """Rows [pitch eq. of hold j, roll eq. of hold j] of x = x0 + C t for p (module docstring)."""
    m = len(torques)
    a = np.zeros((2 * m, N_PARAMS))
    tp, tr = torques[:, 0], torques[:, 1]
    a[0::2, 0] = 1.0
    a[0::2, 2] = tp
    a[0::2, 3] = tr
    a[1::2, 1] = 1.0
    a[1::2, 3] = tp
    a[1::2, 4] = tr
    return a


def identify(torques, poses, pose_std=None) -> Identified:
    """K from holds: `torques` (m,2) [Nm] applied on the end-effector, `poses` (m,2) [rad] the holds'
    mean measured poses, `pose_std` (m,2) [rad] the standard errors of those means (None: equal
    weights, the covariance from the residuals alone). ValueError when the steps do not excite both
    axes (at least 3 distinct torques spanning the plane are needed) or K is not invertible."""
    t = np.asarray(torques, dtype=float)
    x = np.asarray(poses, dtype=float)
    if t.ndim != 2 or t.shape[1] != 2 or x.shape != t.shape:
        raise ValueError(f"torques and poses must both be (m, 2), got {t.shape} and {x.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x))):
        raise ValueError("torques and poses must be finite")
    m = len(t)
    if m < 3 or np.linalg.matrix_rank(t - t.mean(axis=0), tol=1e-9 * max(1.0, np.max(np.abs(t)))) < 2:
        raise ValueError(f"{m} holds do not span both torque axes: K is not identifiable")
    if pose_std is None:
        w = np.ones(2 * m)
    else:
        s = np.asarray(pose_std, dtype=float).reshape(-1)
        if s.shape != (2 * m,) or not np.all(np.isfinite(s)) or np.any(s <= 0.0):
            raise ValueError("pose_std must be (m, 2), finite and > 0")
        w = 1.0 / s ** 2
    a = _design(t)
    y = x.reshape(-1)
    sw = np.sqrt(w)
    p, *_ = np.linalg.lstsq(a * sw[:, None], y * sw, rcond=None)
    r = y - a @ p
    dof = 2 * m - N_PARAMS
    chi2 = float(np.sum(w * r ** 2) / dof) if dof > 0 else math.nan
    cov = np.linalg.inv(a.T @ (a * w[:, None]))
    if pose_std is None:
        cov *= chi2 if dof > 0 else math.nan
    elif dof > 0 and chi2 > 1.0:
        cov *= chi2
    c = np.array([[p[2], p[3]], [p[3], p[4]]])
    if abs(np.linalg.det(c)) < 1e-300:
        raise ValueError("identified compliance is singular")
    k = np.linalg.inv(c)
    # dK/dp_c = -K E K for E = d C / d p_c (p_c = C_pp, C_pr, C_rr)
    basis = [np.array([[1.0, 0.0], [0.0, 0.0]]), np.array([[0.0, 1.0], [1.0, 0.0]]),
             np.array([[0.0, 0.0], [0.0, 1.0]])]
    grads = np.stack([-k @ e @ k for e in basis], axis=-1)        # (2,2,3)
    cov_c = cov[2:, 2:]
    k_var = np.einsum("ija,ab,ijb->ij", grads, cov_c, grads)
    return Identified(k=k, k_std=np.sqrt(np.maximum(k_var, 0.0)), x0=p[:2].copy(),
                      x0_std=np.sqrt(np.diag(cov)[:2]), compliance=c,
                      residual_rms=float(np.sqrt(np.mean(r ** 2))), reduced_chi2=chi2, holds=m)


def step_torques(pattern, torque_step) -> np.ndarray:
    """The holds' torques (m,2) [Nm]: pattern (m,2) of multipliers times torque_step (2,) per axis."""
    return np.asarray(pattern, dtype=float) * np.asarray(torque_step, dtype=float)[None, :]
