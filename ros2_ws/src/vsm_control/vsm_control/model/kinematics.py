"""Kinematics of the VSM and of any rigid parallel mechanism on the end-effector (thesis 3.2-3.3).

Frames: base {s}, end-effector {b} at the joint centre, u from {s} to {b}; pose x = [beta, gamma]
[rad] (pitch, roll). Rotation (eq. 3.2): intrinsic R = Rx(gamma) Ry(beta) (thesis default),
extrinsic R = Ry(beta) Rx(gamma).

Leg i: d_i = u + R b_i - s_i (eq. 3.2), length l_i = |d_i| (eq. 3.3); flexible-redundant VSM:
l_i = q_a,i + q_f,i (eq. 3.4). Works for the rigid non-redundant (2 legs), rigid redundant (3)
and flexible-redundant (3, lengths split into q_a + q_f) mechanisms alike.

Differential kinematics (eq. 3.6-3.12): J† = dl/dx (n x 2) [m/rad], l' = J† x', and the
virtual-work map f = J†ᵀ τ (eq. 3.12) from leg forces τ [N] (positive = the leg pushes) to the
generalised torque on the end-effector f = [f_beta, f_gamma] [Nm]. H = dJ†/dx (n x 2 x 2),
H[i, j, k] = d²l_i / dx_j dx_k [m/rad²]: the Hessian term of eq. 3.18.

``mech`` arguments are any object with base_points (n,3), platform_points (n,3), u (3,) and
convention (VSMParams, LoadUnitParams, RigidMechanism).
"""
from __future__ import annotations

import math

import numpy as np

from .params import LoadUnitParams

#: Pose axes: x = [beta, gamma]; the index of an axis in pose, J† columns, K rows/columns.
PITCH = 0
ROLL = 1

# --------------------------------------------------------------------------------------------
# scalar core (plain floats: numpy overhead dominates 3x3 work)
# --------------------------------------------------------------------------------------------


def _pose(pose) -> tuple[float, float]:
    try:
        beta, gamma = float(pose[0]), float(pose[1])
        if len(pose) != 2:
            raise ValueError
    except (TypeError, ValueError, IndexError):
        raise ValueError(f"pose: must be [beta, gamma] in rad, got {pose!r}") from None
    if not (math.isfinite(beta) and math.isfinite(gamma)):
        raise ValueError(f"pose: must be finite, got {pose!r}")
    return beta, gamma


def leg_geometry_scalar(mech, beta: float, gamma: float, second_order: bool = True):
    """Leg lengths, J† rows and Hessians as plain floats (the solvers' hot path).

    Returns (lengths, jac, hess): lengths[i] = l_i [m]; jac[i] = (dl_i/dbeta, dl_i/dgamma) [m/rad];
    hess[i] = (d²l/dbeta², d²l/dbeta dgamma, d²l/dgamma²) [m/rad²] (empty list if not second_order).

    With p = R b, d = u - s + p, l = |d|: J_j = d·p_j / l and H_jk = (p_j·p_k + d·p_jk - J_j J_k) / l
    (p_j, p_jk: first/second derivatives of R b). The dot products are simplified with the rotation
    identities (e.g. |Rx v|² = |v|²), which the finite-difference tests verify.
    """
    intrinsic, legs = mech.kinematic_constants
    cb = math.cos(beta)
    sb = math.sin(beta)
    cg = math.cos(gamma)
    sg = math.sin(gamma)
    n = len(legs)
    lengths = [0.0] * n
    jac = [None] * n
    hess = [None] * n if second_order else []
    sqrt = math.sqrt
    i = 0
    if intrinsic:  # R = Rx(gamma) Ry(beta): v = Ry b, p = Rx v
        for cx, cy, cz, bx, by, bz in legs:
            vx = cb * bx + sb * bz
            vz = cb * bz - sb * bx
            py = cg * by - sg * vz
            pz = sg * by + cg * vz
            dx = cx + vx
            dy = cy + py
            dz = cz + pz
            length = sqrt(dx * dx + dy * dy + dz * dz)
            inv = 1.0 / length
            t = dy * sg - dz * cg
            jb = (dx * vz + vx * t) * inv          # d . Rx Ry' b,  Rx Ry' b = (vz, sg vx, -cg vx)
            jg = (dz * py - dy * pz) * inv         # d . Rx' Ry b,  Rx' Ry b = (0, -pz, py)
            lengths[i] = length
            jac[i] = (jb, jg)
            if second_order:
                hess[i] = ((vx * vx + vz * vz - dx * vx + vz * t - jb * jb) * inv,
                           (vx * (dy * cg + dz * sg - by) - jb * jg) * inv,
                           (by * by + vz * vz - dy * py - dz * pz - jg * jg) * inv)
            i += 1
    else:  # R = Ry(beta) Rx(gamma): w = Rx b, p = Ry w
        for cx, cy, cz, bx, by, bz in legs:
            wy = cg * by - sg * bz
            wz = sg * by + cg * bz
            px = cb * bx + sb * wz
            pz = cb * wz - sb * bx
            dx = cx + px
            dy = cy + wy
            dz = cz + pz
            length = sqrt(dx * dx + dy * dy + dz * dz)
            inv = 1.0 / length
            e = dx * sb + dz * cb
            jb = (dx * pz - dz * px) * inv         # d . Ry' Rx b,  = (pz, 0, -px)
            jg = (wy * e - dy * wz) * inv          # d . Ry Rx' b,  = (sb wy, -wz, cb wy)
            lengths[i] = length
            jac[i] = (jb, jg)
            if second_order:
                hess[i] = ((px * px + pz * pz - dx * px - dz * pz - jb * jb) * inv,
                           (wy * (dx * cb - dz * sb - bx) - jb * jg) * inv,
                           (wy * wy + wz * wz - wz * e - dy * wy - jg * jg) * inv)
            i += 1
    return lengths, jac, hess


# --------------------------------------------------------------------------------------------
# numpy API
# --------------------------------------------------------------------------------------------


def rotation(pose, convention: str = "intrinsic") -> np.ndarray:
    """R^{sb} (3,3) of eq. 3.2: intrinsic Rx(gamma) Ry(beta), extrinsic Ry(beta) Rx(gamma)."""
    beta, gamma = _pose(pose)
    cb, sb, cg, sg = math.cos(beta), math.sin(beta), math.cos(gamma), math.sin(gamma)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cg, -sg], [0.0, sg, cg]])
    ry = np.array([[cb, 0.0, sb], [0.0, 1.0, 0.0], [-sb, 0.0, cb]])
    if convention == "intrinsic":
        return rx @ ry
    if convention == "extrinsic":
        return ry @ rx
    raise ValueError(f"convention: must be 'intrinsic' or 'extrinsic', got {convention!r}")


def leg_vectors(mech, pose) -> np.ndarray:
    """d_i = u + R b_i - s_i in {s} (n,3) [m], eq. 3.2."""
    rot = rotation(pose, mech.convention)
    return mech.u + mech.platform_points @ rot.T - mech.base_points


def leg_lengths(mech, pose) -> np.ndarray:
    """l_i = |d_i| (n,) [m], eq. 3.3; for the VSM l_i = q_a,i + q_f,i (eq. 3.4)."""
    beta, gamma = _pose(pose)
    lengths, _, _ = leg_geometry_scalar(mech, beta, gamma, second_order=False)
    return np.array(lengths)


def jacobian_pinv(mech, pose) -> np.ndarray:
    """J† = dl/dx (n,2) [m/rad], eq. 3.6-3.9 (J†_ij = d l_i / d x_j; thesis J† = -J_q^-1 J_x)."""
    beta, gamma = _pose(pose)
    _, jac, _ = leg_geometry_scalar(mech, beta, gamma, second_order=False)
    return np.array(jac)


def jacobian_pinv_derivative(mech, pose) -> np.ndarray:
    """H = dJ†/dx (n,2,2) [m/rad²], H[i,j,k] = d²l_i/dx_j dx_k (symmetric in j,k): eq. 3.18's Hessian."""
    beta, gamma = _pose(pose)
    _, _, hess = leg_geometry_scalar(mech, beta, gamma, second_order=True)
    return np.array([[[hbb, hbg], [hbg, hgg]] for hbb, hbg, hgg in hess])


def leg_geometry(mech, pose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lengths (n,), J† (n,2), H (n,2,2)) in one pass."""
    beta, gamma = _pose(pose)
    lengths, jac, hess = leg_geometry_scalar(mech, beta, gamma, second_order=True)
    return (np.array(lengths), np.array(jac),
            np.array([[[hbb, hbg], [hbg, hgg]] for hbb, hbg, hgg in hess]))


def constraint_jacobians(mech, pose, total_lengths=None) -> tuple[np.ndarray, np.ndarray]:
    """The thesis's J_x (n,2) and J_q (n,n) of eq. 3.6 for g_i = |d_i|² - l_i² (Alg. 1):
    J_q = dg/dq = diag(-2 l_i), J_x = -dg/dx = -2 d_iᵀ dd_i/dx, so J† = J_q^-1 J_x.

    ``total_lengths`` l_i = q_a + q_f (default: the consistent |d_i| of the pose)."""
    lengths = leg_lengths(mech, pose) if total_lengths is None else np.asarray(total_lengths, dtype=float)
    jac = jacobian_pinv(mech, pose)
    norms = leg_lengths(mech, pose)
    j_x = -2.0 * norms[:, None] * jac  # d_i . dd_i/dx = |d_i| dl_i/dx
    j_q = np.diag(-2.0 * lengths)
    return j_x, j_q


def torque_from_leg_forces(mech, pose, leg_forces) -> np.ndarray:
    """f = J†ᵀ τ (2,) [Nm], eq. 3.12: the generalised torque the legs exert on the end-effector."""
    return jacobian_pinv(mech, pose).T @ np.asarray(leg_forces, dtype=float)


def leg_velocities(mech, pose, pose_rate) -> np.ndarray:
    """l' = J† x' (n,) [m/s] for pose rate [beta', gamma'] [rad/s]."""
    return jacobian_pinv(mech, pose) @ np.asarray(pose_rate, dtype=float)


def kernel_direction(mech, pose) -> np.ndarray:
    """Unit n (3,) with J†ᵀ n = 0: the internal preload direction (Fig. 3.6), oriented so that
    sum(n) >= 0 (positive preload = all legs pushing near neutral; about [1,1,1]/sqrt 3 there)."""
    jac = jacobian_pinv(mech, pose)
    if jac.shape[0] != 3:
        raise ValueError("kernel_direction: needs a 3-leg mechanism")
    n = np.cross(jac[:, 0], jac[:, 1])
    norm = np.linalg.norm(n)
    if norm == 0.0:
        raise ValueError("kernel_direction: J† has rank < 2 at this pose (singular)")
    n /= norm
    return -n if n.sum() < 0.0 else n


def manipulability(mech, pose, legs=None) -> float:
    """det(J†ᵀ J†) [m⁴] (section 4.2; the 2x2 form, since det(J Jᵀ) of the n x 2 J† is 0 for n = 3).
    Zero where the mechanism loses rank. ``legs`` selects a subset of leg indices."""
    jac = jacobian_pinv(mech, pose)
    if legs is not None:
        jac = jac[list(legs)]
    return float(np.linalg.det(jac.T @ jac))


def dexterity(mech, pose, legs=None) -> float:
    """1 / cond(J†ᵀ J†) = lambda_min / lambda_max in [0, 1] (section 4.2)."""
    jac = jacobian_pinv(mech, pose)
    if legs is not None:
        jac = jac[list(legs)]
    eig = np.linalg.eigvalsh(jac.T @ jac)
    return float(eig[0] / eig[1]) if eig[1] > 0.0 else 0.0


def forward_kinematics(mech, lengths, x0=None, tol: float = 1e-13, max_iter: int = 50):
    """Rigid forward kinematics: pose x with |d_i(x)| = lengths (eq. 3.3), Gauss-Newton
    (least squares for 3 legs, exact Newton for 2). Returns (pose (2,), rms residual [m], iterations).
    Raises ValueError if it does not converge (no pose with these lengths near x0)."""
    target = np.asarray(lengths, dtype=float)
    if target.shape != (mech.n_legs,) or not np.all(np.isfinite(target)):
        raise ValueError(f"lengths: must be {mech.n_legs} finite leg lengths [m], got {lengths!r}")
    beta, gamma = (0.0, 0.0) if x0 is None else _pose(x0)
    for it in range(1, max_iter + 1):
        ls, jac, _ = leg_geometry_scalar(mech, beta, gamma, second_order=False)
        a11 = a12 = a22 = g1 = g2 = 0.0
        for l_i, (jb, jg), t in zip(ls, jac, target):
            r = l_i - t
            a11 += jb * jb
            a12 += jb * jg
            a22 += jg * jg
            g1 += jb * r
            g2 += jg * r
        det = a11 * a22 - a12 * a12
        if not det > 1e-30:
            raise ValueError("forward_kinematics: singular configuration")
        db = (a22 * g1 - a12 * g2) / det
        dg = (a11 * g2 - a12 * g1) / det
        beta -= db
        gamma -= dg
        if abs(db) + abs(dg) < tol:
            break
        if abs(beta) > math.pi or abs(gamma) > math.pi:
            raise ValueError("forward_kinematics: diverged (no pose with these leg lengths)")
    else:
        raise ValueError("forward_kinematics: no convergence")
    res = np.array(leg_geometry_scalar(mech, beta, gamma, second_order=False)[0]) - target
    return np.array([beta, gamma]), float(np.sqrt(np.mean(res ** 2))), it


# --------------------------------------------------------------------------------------------
# load unit (rigid non-redundant 2-leg mechanism of the testbed, thesis 5)
# --------------------------------------------------------------------------------------------


def load_unit_leg_lengths(load_unit: LoadUnitParams, pose) -> np.ndarray:
    """Leg lengths (2,) [m] of the testbed's control unit at end-effector pose x."""
    return leg_lengths(load_unit, pose)


def load_unit_jacobian(load_unit: LoadUnitParams, pose) -> np.ndarray:
    """J†_lu = dl/dx (2,2) [m/rad]; its torque on the end-effector is f_lu = J†_luᵀ τ_lu."""
    return jacobian_pinv(load_unit, pose)


def load_unit_forward(load_unit: LoadUnitParams, lengths, x0=None) -> np.ndarray:
    """End-effector pose (2,) [rad] from the two load-unit leg lengths [m] (Newton, eq. 3.3)."""
    pose, _, _ = forward_kinematics(load_unit, lengths, x0=x0)
    return pose


def load_unit_leg_forces(load_unit: LoadUnitParams, pose, torque) -> np.ndarray:
    """Leg forces (2,) [N] (positive = pushes) with J†_luᵀ τ = torque [Nm] (non-redundant: unique)."""
    jac = load_unit_jacobian(load_unit, pose)
    return np.linalg.solve(jac.T, np.asarray(torque, dtype=float))
