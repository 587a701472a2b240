"""Stiffness (eq. 3.18). Sign convention tested here: K = -df/dx at fixed q_a with f = J†ᵀτ;
equivalently the forward equilibrium x(f) at fixed q_a has dx/df = -K⁻¹, and an environment torque
t_ext = -f deflects the ankle by dx = K⁻¹ dt_ext. K is positive definite at stable poses."""
import numpy as np
import pytest

from model_cases import ALL_RIGS, rig
from vsm_control.model import kinematics as Kin
from vsm_control.model import quasistatic as Q
from vsm_control.model import spring as S
from vsm_control.model import stiffness as St

CASES = [((0.0, 0.0), (0.0, 0.0), 0.0), ((0.2, 0.05), (8.0, -2.0), 150.0), ((-0.35, -0.12), (-15.0, 3.0), -80.0),
         ((0.1, 0.15), (4.0, 6.0), 300.0), ((0.45, -0.05), (12.0, 0.0), 40.0)]


def _configs(p):
    """(pose, q_a) pairs from preload solves: equilibria under a load with an internal preload."""
    out = []
    for pose, f, s in CASES:
        res = Q.solve_inverse(p, pose, f, "preload", preload=s)
        assert res.success, res.reason
        out.append((np.array(pose), res.actuator_lengths.copy(), np.array(f)))
    return out


def _torque(p, pose, q_a):
    lengths, jac, _ = Kin.leg_geometry(p, pose)
    return jac.T @ S.spring_force(p.spring, lengths - q_a)


@pytest.mark.parametrize("convention, off_axis", ALL_RIGS)
def test_k_is_minus_df_dx_at_fixed_actuators(convention, off_axis):
    p = rig(convention, off_axis)
    h = 1e-6
    worst = 0.0
    for pose, q_a, _ in _configs(p):
        k = St.stiffness_matrix(p, pose, q_a)
        fd = -np.stack([(_torque(p, pose + h * e, q_a) - _torque(p, pose - h * e, q_a)) / (2 * h)
                        for e in np.eye(2)], axis=1)
        worst = max(worst, np.max(np.abs(k - fd)) / np.max(np.abs(k)))
        assert np.allclose(k, k.T, atol=1e-9 * np.max(np.abs(k)))
        assert np.all(np.linalg.eigvalsh(k) > 0)  # stable
    assert worst < 1e-6, worst


@pytest.mark.parametrize("convention, off_axis", ALL_RIGS)
def test_k_matches_tangent_of_forward_equilibrium(convention, off_axis):
    p = rig(convention, off_axis)
    delta = 1e-2  # [Nm]
    worst = 0.0
    for pose, q_a, f in _configs(p):
        k = St.stiffness_matrix(p, pose, q_a)
        cols = []
        for e in np.eye(2):
            xp = Q.solve_forward(p, q_a, f + delta * e, x0=pose)
            xm = Q.solve_forward(p, q_a, f - delta * e, x0=pose)
            assert xp.residual < 1e-9 and xm.residual < 1e-9
            cols.append((xp.pose - xm.pose) / (2 * delta))
        dx_df = np.stack(cols, axis=1)
        expected = -np.linalg.inv(k)          # carried load up -> pose moves against it
        worst = max(worst, np.max(np.abs(dx_df - expected)) / np.max(np.abs(expected)))
        # environment torque t_ext = -f: deflection dx = K^-1 dt_ext (the stiffness users expect)
        t_ext_response = -dx_df
        assert np.allclose(t_ext_response @ k, np.eye(2), atol=1e-4)
    assert worst < 1e-5, worst


def test_thesis_expression_has_the_opposite_sign():
    # H^T tau + J†ᵀ diag(dtau/dq) J† (eq. 3.18 with the spring law 3.17) = +df/dx = -K
    p = rig("intrinsic", True)
    for pose, q_a, _ in _configs(p):
        lengths, jac, hess = Kin.leg_geometry(p, pose)
        q_f = lengths - q_a
        tau = S.spring_force(p.spring, q_f)
        thesis = np.einsum("ijk,i->jk", hess, tau) + jac.T @ np.diag(S.spring_rate(p.spring, q_f)) @ jac
        res = St.stiffness(p, pose, q_a)
        assert np.allclose(thesis, -res.matrix, rtol=1e-12, atol=1e-9)
        assert np.all(np.linalg.eigvalsh(thesis) < 0)
        assert np.allclose(res.active + res.passive, res.matrix)
        assert np.allclose(res.active, -np.einsum("ijk,i->jk", hess, tau), atol=1e-12)


def test_pure_pitch_has_zero_cross_stiffness():
    p = rig()
    for beta in (-0.4, -0.1, 0.0, 0.25, 0.5):
        for obj, kw in (("min_energy", {}), ("preload", {"preload": 200.0}),
                        ("pitch_stiffness", {"pitch_stiffness": 400.0})):
            res = Q.solve_inverse(p, (beta, 0.0), (10.0, 0.0), obj, **kw)
            assert res.success, res.reason
            k = res.stiffness_matrix
            assert abs(k[0, 1]) < 1e-9 * np.max(np.abs(k))
            assert abs(res.actuator_lengths[0] - res.actuator_lengths[1]) < 1e-14  # mirror symmetry


@pytest.mark.parametrize("d0, expected", [(0.15, 7.2195), (0.015, 72.195)])
def test_minimum_stiffness_at_neutral(d0, expected):
    # r_s = r_b, neutral: the Hessian term vanishes; K = J†ᵀ diag(k) J†, minimal at zero preload:
    # k_min = 1.5 r² * 2 kappa p0 A / d0 for both pitch and roll (r = 0.06 m)
    p = rig(d0=d0)
    sp = p.spring
    k_formula = 1.5 * 0.06 ** 2 * 2 * sp.kappa * sp.p0 * sp.area / d0
    assert k_formula == pytest.approx(expected, rel=1e-4)
    for obj in ("pitch_stiffness", "roll_stiffness"):
        res = Q.solve_inverse(p, (0.0, 0.0), (0.0, 0.0), obj, **{obj: 1.0})
        assert res.status == "stiffness_target_unreachable"
        assert res.reachable_range[obj][0] == pytest.approx(k_formula, rel=1e-9)
    res = Q.solve_inverse(p, (0.0, 0.0), (0.0, 0.0), "preload", preload=150.0)
    assert np.max(np.abs(res.stiffness_active)) < 1e-12  # geometric term vanishes at neutral


def test_stiffness_from_leg_forces_round_trip():
    p = rig("intrinsic", True)
    for pose, q_a, _ in _configs(p):
        direct = St.stiffness(p, pose, q_a)
        from_forces = St.stiffness_from_leg_forces(p, pose, direct.leg_forces)
        assert np.allclose(from_forces.actuator_lengths, q_a, atol=1e-12)
        assert np.allclose(from_forces.matrix, direct.matrix, rtol=1e-9)
    vals, vecs = St.stiffness_eigen(p, pose, q_a)
    assert np.allclose(direct.matrix @ vecs, vecs * vals, atol=1e-9 * vals.max())


def test_stiffness_rejects_impossible_configuration():
    p = rig()
    with pytest.raises(ValueError):
        St.stiffness_matrix(p, (0.0, 0.0), (0.2, 0.3, 0.3))  # leg 1 would need q_f = 0.1 m > d0
    with pytest.raises(ValueError):
        St.stiffness_matrix(p, (0.0, 0.0), (0.3, float("nan"), 0.3))
