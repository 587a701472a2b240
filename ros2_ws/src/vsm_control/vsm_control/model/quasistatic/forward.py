"""The forward quasi-static problems (Table 2): Alg. 2 (q_a, f -> x, q_f) and Alg. 3 (q_a, q_f -> x, f).

solve_forward: 2-D damped Newton on the potential Pi(x) = sum_i e_i(l_i(x) - q_a,i) + fᵀx
(grad Pi = -(J†ᵀτ - f), Hessian = K), so it finds the stable equilibrium and never leaves the
chamber range; each leg with its own spring law.
"""
from __future__ import annotations

import math

import numpy as np

from ..kinematics import _pose, forward_kinematics, leg_geometry_scalar
from ..params import Limits, VSMParams
from ..stiffness import eig_sym2, stiffness_from_deflections_scalar, stiffness_sum
from .limits import limit_check, pose_violation, vec
from .results import EQUILIBRIUM_TOL, ForwardFullResult, ForwardResult, array


def _uniform_start(params, q_a):
    """Pose with equal deflection c in every leg (l_i(x) - q_a,i = c): Newton on (beta, gamma, c)."""
    beta = gamma = 0.0
    lengths, _, _ = leg_geometry_scalar(params, 0.0, 0.0, second_order=False)
    c = sum(l_i - qa for l_i, qa in zip(lengths, q_a)) / 3.0
    for _ in range(30):
        lengths, jac, _ = leg_geometry_scalar(params, beta, gamma, second_order=False)
        r = [lengths[i] - q_a[i] - c for i in range(3)]
        # rows [jb, jg, -1] (3x3) solve by Cramer
        a = [[jac[i][0], jac[i][1], -1.0] for i in range(3)]
        det = (a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
               + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]))
        if abs(det) < 1e-30:
            break
        sol = []
        for col in range(3):
            m = [row[:] for row in a]
            for i in range(3):
                m[i][col] = r[i]
            sol.append((m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
                        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])) / det)
        beta -= sol[0]
        gamma -= sol[1]
        c -= sol[2]
        if abs(sol[0]) + abs(sol[1]) < 1e-14:
            break
        if abs(beta) > 1.5 or abs(gamma) > 1.5:
            return 0.0, 0.0
    return beta, gamma


def _forward_state(params, laws, q_a, f, beta: float, gamma: float):
    """Everything the forward Newton needs at pose x, in one pass: (Pi, R_beta, R_gamma, K11, K12,
    K22) with Pi the potential [J], R = J†ᵀτ - f [Nm] and K the stiffness [Nm/rad]; None outside the
    chamber range."""
    lengths, jac, hess = leg_geometry_scalar(params, beta, gamma)
    pi = f[0] * beta + f[1] * gamma
    taus, ks = [], []
    for law, length, qa in zip(laws, lengths, q_a):
        q = length - qa
        a = law.d_a + q
        b = law.d_b - q
        if not (a > 0.0 and b > 0.0):
            return None
        fa, fb = law.chamber_forces(q)
        taus.append(fa - fb)
        ks.append(law.kappa * (fa / a + fb / b))
        pi += (fa * a + fb * b - law.c_a * law.e_a0 - law.c_b * law.e_b0) / (law.kappa - 1.0)  # e_i(q)
    rb = taus[0] * jac[0][0] + taus[1] * jac[1][0] + taus[2] * jac[2][0] - f[0]
    rg = taus[0] * jac[0][1] + taus[1] * jac[1][1] + taus[2] * jac[2][1] - f[1]
    return (pi, rb, rg) + stiffness_sum(jac, hess, taus, ks)


def solve_forward(params: VSMParams, q_a, external_torque=(0.0, 0.0), x0=None, *, tol: float = 1e-10,
                  max_iter: int = 100, limits: Limits | None = None) -> ForwardResult:
    """Pose x and spring deflections q_f for actuator coordinates q_a (3,) [m] under the load
    f = external_torque [Nm] (Alg. 2 / Table 2 'QuasiStaticForward'): J†(x)ᵀ τ(l(x) - q_a) = f.

    Damped Newton on the potential Pi(x) (module docstring): the step solves K δx = J†ᵀτ - f, with a
    shift when K is not positive definite and a backtracking line search that keeps every q_f inside
    the chamber range; converged when |J†ᵀτ - f| < tol [Nm]. x0 (warm start) [rad] defaults to the pose
    with equal deflection of all springs. Limits are checked on the result: violations make
    success False with status 'limits_exceeded' (the equilibrium itself is still reported).
    """
    q = vec(q_a, 3, "q_a", "m")
    f = vec(external_torque, 2, "external_torque", "Nm")
    lim = params.limits if limits is None else limits
    law = params.laws
    state = None
    if x0 is not None:
        beta, gamma = _pose(x0)
        state = _forward_state(params, law, q, f, beta, gamma)
    if state is None:
        beta, gamma = _uniform_start(params, q)
        state = _forward_state(params, law, q, f, beta, gamma)
    if state is None:
        beta, gamma = 0.0, 0.0
        state = _forward_state(params, law, q, f, beta, gamma)
    if state is None:
        nan3, nan22 = array((math.nan,) * 3), array((math.nan,) * 4, (2, 2))
        return ForwardResult(
            success=False, status="infeasible_actuator_lengths",
            reason="no start pose keeps every spring deflection inside its chamber range for these actuator lengths",
            pose=array((math.nan, math.nan)), external_torque=array(f), actuator_lengths=array(q),
            spring_deflections=nan3, leg_forces=nan3, leg_lengths=nan3, stiffness_matrix=nan22,
            stiffness_eigenvalues=array((math.nan, math.nan)), stiffness_eigenvectors=nan22,
            chamber_pressures=array((math.nan,) * 6, (3, 2)), spring_energy=math.nan, iterations=0,
            residual=math.inf, residuals={}, violations=())
    it = 0
    converged = False
    pi, rb, rg, k11, k12, k22 = state
    res = math.hypot(rb, rg)
    for it in range(1, max_iter + 1):
        if res < tol:
            converged = True
            break
        (lo, hi), _ = eig_sym2(k11, k12, k22)
        if lo <= 1e-9 * max(abs(hi), 1e-12):  # not convex here: shift to a descent direction
            shift = -lo + 1e-3 * max(abs(hi), 1.0)
            k11 += shift
            k22 += shift
        det = k11 * k22 - k12 * k12
        db = (k22 * rb - k12 * rg) / det
        dg = (k11 * rg - k12 * rb) / det
        slope = -(rb * db + rg * dg)  # grad Pi . delta (grad Pi = -R)
        alpha = 1.0
        trial = None
        for _ in range(60):
            nb, ng = beta + alpha * db, gamma + alpha * dg
            trial = _forward_state(params, law, q, f, nb, ng)
            # Armijo on Pi; once the predicted decrease is below Pi's rounding level only the
            # Newton step itself is meaningful (quadratic convergence near the minimum)
            if trial is not None and (trial[0] <= pi + 1e-4 * alpha * slope
                                      or -slope < 1e-12 * max(1.0, abs(pi))):
                break
            trial = None
            alpha *= 0.5
        if trial is None:
            break
        step = alpha * math.hypot(db, dg)
        beta, gamma = nb, ng
        pi, rb, rg, k11, k12, k22 = trial
        res = math.hypot(rb, rg)
        if abs(beta) > 1.5 or abs(gamma) > 1.5:
            break
        if step < 1e-15:
            converged = res < max(tol, EQUILIBRIUM_TOL)
            break
    else:
        converged = res < tol
    lengths, jac, hess = leg_geometry_scalar(params, beta, gamma)
    q_f = [l_i - qa for l_i, qa in zip(lengths, q)]
    taus, _, _, (k11, k12, k22), ((e_lo, e_hi), (v_lo, v_hi)) = \
        stiffness_from_deflections_scalar(law, jac, hess, q_f)
    pressures = [p for lw, x in zip(law, q_f) for p in lw.pressures(x)]
    violations = list(limit_check(lim, q, q_f, taus, pressures, lim.spring_strokes))
    bad_pose = pose_violation(lim, beta, gamma)
    if bad_pose:
        violations.append(bad_pose)
    if not converged:
        status, reason = "no_convergence", f"equilibrium residual {res:.3g} Nm after {it} iterations"
    elif violations:
        status, reason = "limits_exceeded", "; ".join(violations)
    else:
        status, reason = "ok", ""
    return ForwardResult(
        success=status == "ok", status=status, reason=reason, pose=array((beta, gamma)), external_torque=array(f),
        actuator_lengths=array(q), spring_deflections=array(q_f), leg_forces=array(taus), leg_lengths=array(lengths),
        stiffness_matrix=array((k11, k12, k12, k22), (2, 2)), stiffness_eigenvalues=array((e_lo, e_hi)),
        stiffness_eigenvectors=array((v_lo[0], v_hi[0], v_lo[1], v_hi[1]), (2, 2)),
        chamber_pressures=array(pressures, (3, 2)), spring_energy=sum(lw.energy(x) for lw, x in zip(law, q_f)),
        iterations=it, residual=res, residuals={"equilibrium": res, "kinematic": 0.0}, violations=tuple(violations))


def solve_forward_full(params: VSMParams, q_a, q_f, x0=None, *, tol: float = 1e-9) -> ForwardFullResult:
    """Pose x and load f from actuator coordinates and spring deflections (Alg. 3): x from the
    rigid forward kinematics of l = q_a + q_f (least squares over the 3 legs), f = J†ᵀ F(q_f).
    Fails with 'inconsistent_lengths' if no pose reproduces all three lengths within tol [m]."""
    qa = vec(q_a, 3, "q_a", "m")
    qf = vec(q_f, 3, "q_f", "m")
    laws = params.laws
    for i, law in enumerate(laws):
        if not -law.d_a < qf[i] < law.d_b:
            raise ValueError(f"q_f[{i}]: {qf[i]:.6g} m outside the chamber range")
    taus = [law.force(x) for law, x in zip(laws, qf)]
    try:
        pose, rms, it = forward_kinematics(params, [a + b for a, b in zip(qa, qf)], x0=x0)
    except ValueError as exc:
        return ForwardFullResult(success=False, status="no_convergence", reason=str(exc),
                                 pose=array((math.nan, math.nan)), external_torque=array((math.nan, math.nan)),
                                 actuator_lengths=array(qa), spring_deflections=array(qf), leg_forces=array(taus),
                                 iterations=0, residual=math.inf, residuals={})
    _, jac, _ = leg_geometry_scalar(params, pose[0], pose[1], second_order=False)
    torque = np.array(jac).T @ np.array(taus)
    ok = rms < tol
    return ForwardFullResult(
        success=ok, status="ok" if ok else "inconsistent_lengths",
        reason="" if ok else f"no pose reproduces the leg lengths q_a + q_f (rms mismatch {rms:.3g} m)",
        pose=array(pose), external_torque=array(torque), actuator_lengths=array(qa), spring_deflections=array(qf),
        leg_forces=array(taus), iterations=it, residual=rms, residuals={"kinematic": rms})
