"""End-effector stiffness of the VSM (thesis 3.5, eq. 3.18, Alg. 1).

Sign convention (reported K): K = -df/dx at fixed actuator coordinates q_a, where f = J†ᵀ τ
(eq. 3.12) is the generalised torque [Nm] the legs exert on the end-effector and τ the leg forces of
eq. 3.17 (positive = pushes). K is the Hessian of the stored spring energy sum e(q_f,i), q_f = l(x) -
q_a, so it is symmetric and positive definite at a stable pose [Nm/rad]. The thesis's expression
Hᵀτ + J†ᵀ (dτ/dq) J† equals +df/dx = -K (negative definite when stable).

    K = K_active + K_passive,
    K_active  = -sum_i τ_i H_i          (geometric/"active" term, H_i = d²l_i/dx², eq. 3.18 first term)
    K_passive = J†ᵀ diag(k_i) J†        (k_i = -dF/dq_f > 0: spring stiffness, eq. 3.18 second term)

Perturbation meaning: at fixed q_a a change δf of the carried torque moves the pose by
δx = -K⁻¹ δf; an external torque t_ext applied by the environment (t_ext = -f at equilibrium)
deflects the ankle by δx = K⁻¹ δt_ext.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .kinematics import _pose, leg_geometry_scalar
from .params import VSMParams
from .spring import leg_deflections


def eig_sym2(k11: float, k12: float,
             k22: float) -> tuple[tuple[float, float], tuple[tuple[float, float], tuple[float, float]]]:
    """Closed-form eigen decomposition of a symmetric 2x2 matrix: ((lam_min, lam_max), (v_min, v_max))."""
    mean = 0.5 * (k11 + k22)
    half = 0.5 * (k11 - k22)
    rad = math.hypot(half, k12)
    lo, hi = mean - rad, mean + rad
    if rad == 0.0:
        return (lo, hi), ((1.0, 0.0), (0.0, 1.0))
    # eigenvector of hi: angle theta with tan(2 theta) = 2 k12 / (k11 - k22)
    theta = 0.5 * math.atan2(k12, half)
    c, s = math.cos(theta), math.sin(theta)
    return (lo, hi), ((-s, c), (c, s))


@dataclass(frozen=True, eq=False)
class StiffnessResult:
    """K and its parts [Nm/rad] at (pose, q_a); eigenvalues ascending, eigenvectors as columns."""

    matrix: np.ndarray
    active: np.ndarray
    passive: np.ndarray
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    pose: np.ndarray
    actuator_lengths: np.ndarray
    spring_deflections: np.ndarray
    leg_forces: np.ndarray
    torque: np.ndarray  # f = J†ᵀ τ [Nm] at this configuration

    @property
    def positive_definite(self) -> bool:
        return bool(self.eigenvalues[0] > 0.0)


def _check_qa(q_a) -> np.ndarray:
    q = np.asarray(q_a, dtype=float)
    if q.shape != (3,) or not np.all(np.isfinite(q)):
        raise ValueError(f"q_a: must be 3 finite actuator lengths [m], got {q_a!r}")
    return q


def stiffness_parts_scalar(jac, hess, taus, ks):
    """(K_active, K_passive) as ((a11, a12, a22), (p11, p12, p22)) [Nm/rad] from per-leg J† rows,
    Hessians (hbb, hbg, hgg), leg forces τ_i [N] and spring stiffnesses k_i = -dF/dq [N/m] (eq. 3.18:
    K_active = -sum τ_i H_i, K_passive = sum k_i J†_iᵀ J†_i)."""
    a11 = a12 = a22 = p11 = p12 = p22 = 0.0
    for (jb, jg), (hbb, hbg, hgg), tau, k in zip(jac, hess, taus, ks):
        a11 -= tau * hbb
        a12 -= tau * hbg
        a22 -= tau * hgg
        p11 += k * jb * jb
        p12 += k * jb * jg
        p22 += k * jg * jg
    return (a11, a12, a22), (p11, p12, p22)


def stiffness_sum(jac, hess, taus, ks) -> tuple[float, float, float]:
    """K = K_active + K_passive as (k11, k12, k22) [Nm/rad] (eq. 3.18, user sign), see
    stiffness_parts_scalar."""
    (a11, a12, a22), (p11, p12, p22) = stiffness_parts_scalar(jac, hess, taus, ks)
    return a11 + p11, a12 + p12, a22 + p22


def leg_deflections_from_pose(params: VSMParams, lengths, q_a) -> list:
    """q_f,i = l_i - q_a,i (eq. 3.4) [m], checked against each leg's chamber range (ValueError)."""
    out = []
    for i, (length, qa, law) in enumerate(zip(lengths, q_a, params.laws)):
        qf = length - qa
        if not -law.d_a < qf < law.d_b:  # also rejects NaN
            raise ValueError(f"q_a: spring deflection of leg {i + 1} is {qf:.6g} m, outside the chamber range "
                             f"(-{law.d_a:.6g}, {law.d_b:.6g}) m")
        out.append(qf)
    return out


def leg_forces_and_stiffnesses(laws, q_f) -> tuple[list, list]:
    """(τ_i = F_i(q_f,i) [N], k_i = -dF_i/dq [N/m]) per leg, each leg's spring law."""
    taus, ks = [], []
    for law, qf in zip(laws, q_f):
        f, r = law.force_and_rate(qf)
        taus.append(f)
        ks.append(-r)
    return taus, ks


def stiffness_from_deflections_scalar(laws, jac, hess, q_f):
    """Leg forces τ_i = F_i(q_f,i) (eq. 3.17, each leg's law) and K = K_active + K_passive (eq. 3.18,
    user sign) from the spring deflections q_f and the leg geometry (jac, hess from
    leg_geometry_scalar), plain floats: (taus, (a11, a12, a22), (p11, p12, p22), (k11, k12, k22),
    eig_sym2 of K)."""
    taus, ks = leg_forces_and_stiffnesses(laws, q_f)
    active, passive = stiffness_parts_scalar(jac, hess, taus, ks)
    k = (active[0] + passive[0], active[1] + passive[1], active[2] + passive[2])
    return taus, active, passive, k, eig_sym2(*k)


def stiffness(params: VSMParams, pose, q_a) -> StiffnessResult:
    """Full stiffness evaluation at pose x [rad] and actuator coordinates q_a (3,) [m] (eq. 3.18).

    q_f = l(x) - q_a (eq. 3.4) must lie inside the chamber range (ValueError otherwise). The pose
    need not be an equilibrium for the given load: ``torque`` reports the f = J†ᵀ τ it carries.
    """
    beta, gamma = _pose(pose)
    q = _check_qa(q_a).tolist()
    lengths, jac, hess = leg_geometry_scalar(params, beta, gamma)
    q_f = leg_deflections_from_pose(params, lengths, q)
    taus, (a11, a12, a22), (p11, p12, p22), (k11, k12, k22), ((lo, hi), (v_lo, v_hi)) = \
        stiffness_from_deflections_scalar(params.laws, jac, hess, q_f)
    torque = (sum(t * j[0] for t, j in zip(taus, jac)), sum(t * j[1] for t, j in zip(taus, jac)))
    return StiffnessResult(
        matrix=np.array([[k11, k12], [k12, k22]]),
        active=np.array([[a11, a12], [a12, a22]]),
        passive=np.array([[p11, p12], [p12, p22]]),
        eigenvalues=np.array([lo, hi]),
        eigenvectors=np.array([v_lo, v_hi]).T,
        pose=np.array([beta, gamma]),
        actuator_lengths=np.array(q),
        spring_deflections=np.array(q_f),
        leg_forces=np.array(taus),
        torque=np.array(torque),
    )


def stiffness_matrix(params: VSMParams, pose, q_a) -> np.ndarray:
    """K (2,2) [Nm/rad] = -d(J†ᵀτ)/dx at fixed q_a (eq. 3.18 with the user sign); positive
    definite at a stable pose. Rows/columns ordered [beta, gamma]. Lean path of stiffness()."""
    beta, gamma = _pose(pose)
    try:
        qa0, qa1, qa2 = q_a
        qa = (float(qa0), float(qa1), float(qa2))
    except (TypeError, ValueError):
        raise ValueError(f"q_a: must be 3 finite actuator lengths [m], got {q_a!r}") from None
    lengths, jac, hess = leg_geometry_scalar(params, beta, gamma)
    q_f = leg_deflections_from_pose(params, lengths, qa)
    taus, ks = leg_forces_and_stiffnesses(params.laws, q_f)
    k11, k12, k22 = stiffness_sum(jac, hess, taus, ks)
    return np.array([[k11, k12], [k12, k22]])


def stiffness_from_leg_forces(params: VSMParams, pose, leg_forces) -> StiffnessResult:
    """K from measured leg forces τ (3,) [N] at pose x: q_f from each leg's inverse spring law, then
    q_a = l(x) - q_f (thesis 5.1: force sensors + the analytic spring law)."""
    beta, gamma = _pose(pose)
    tau = np.asarray(leg_forces, dtype=float)
    if tau.shape != (3,) or not np.all(np.isfinite(tau)):
        raise ValueError(f"leg_forces: must be 3 finite forces [N], got {leg_forces!r}")
    q_f = leg_deflections(params.springs, tau)
    lengths, _, _ = leg_geometry_scalar(params, beta, gamma, second_order=False)
    return stiffness(params, (beta, gamma), np.array(lengths) - q_f)


def stiffness_eigen(params: VSMParams, pose, q_a) -> tuple[np.ndarray, np.ndarray]:
    """(eigenvalues ascending (2,), eigenvectors as columns (2,2)) of K."""
    res = stiffness(params, pose, q_a)
    return res.eigenvalues, res.eigenvectors
