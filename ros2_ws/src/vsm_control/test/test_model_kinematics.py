"""Kinematics (eq. 3.2-3.12): J† and its x-derivative against central finite differences, the
kernel, the thesis's J_x/J_q form, forward kinematics round trips, load unit, manipulability."""
import math

import numpy as np
import pytest

from model_cases import ALL_RIGS, POSES, rig
from vsm_control.model import analysis
from vsm_control.model import kinematics as K

FD_STEP = 1e-6   # [rad]
FD_RTOL = 1e-6   # required relative error of the analytic derivatives


def _fd_jacobian(mech, pose, h=FD_STEP):
    cols = [(K.leg_lengths(mech, pose + h * e) - K.leg_lengths(mech, pose - h * e)) / (2 * h) for e in np.eye(2)]
    return np.stack(cols, axis=1)


def _fd_hessian(mech, pose, h=FD_STEP):
    cols = [(K.jacobian_pinv(mech, pose + h * e) - K.jacobian_pinv(mech, pose - h * e)) / (2 * h) for e in np.eye(2)]
    return np.stack(cols, axis=2)


def test_rotation_matches_thesis_matrix():
    b, g = 0.3, -0.2
    cb, sb, cg, sg = math.cos(b), math.sin(b), math.cos(g), math.sin(g)
    thesis = np.array([[cb, 0, sb], [sb * sg, cg, -sg * cb], [-sb * cg, sg, cb * cg]])  # R_xy of eq. 3.2
    assert np.allclose(K.rotation([b, g], "intrinsic"), thesis, atol=1e-15)
    rx = np.array([[1, 0, 0], [0, cg, -sg], [0, sg, cg]])
    ry = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    assert np.allclose(K.rotation([b, g], "extrinsic"), ry @ rx, atol=1e-15)
    for conv in ("intrinsic", "extrinsic"):
        r = K.rotation([b, g], conv)
        assert np.allclose(r @ r.T, np.eye(3), atol=1e-15) and np.linalg.det(r) == pytest.approx(1.0)


@pytest.mark.parametrize("convention, off_axis", ALL_RIGS)
def test_leg_vectors_eq_3_2(convention, off_axis):
    p = rig(convention, off_axis)
    for pose in POSES:
        r = K.rotation(pose, convention)
        d = p.u + (r @ p.platform_points.T).T - p.base_points
        assert np.allclose(K.leg_vectors(p, pose), d, atol=1e-15)
        assert np.allclose(K.leg_lengths(p, pose), np.linalg.norm(d, axis=1), atol=1e-15)


@pytest.mark.parametrize("convention, off_axis", ALL_RIGS)
def test_jacobian_and_derivative_against_finite_differences(convention, off_axis):
    p = rig(convention, off_axis)
    err_j = err_h = scale_j = scale_h = 0.0
    for pose in POSES:
        lengths, jac, hess = K.leg_geometry(p, pose)
        err_j = max(err_j, np.max(np.abs(jac - _fd_jacobian(p, pose))))
        err_h = max(err_h, np.max(np.abs(hess - _fd_hessian(p, pose))))
        scale_j = max(scale_j, np.max(np.abs(jac)))
        scale_h = max(scale_h, np.max(np.abs(hess)))
        assert np.allclose(hess, np.swapaxes(hess, 1, 2), atol=1e-15)  # d²l/dx_j dx_k symmetric
    # relative to the largest entry over the grid (H vanishes at neutral for the default geometry)
    assert err_j / scale_j < FD_RTOL, err_j / scale_j
    assert err_h / scale_h < FD_RTOL, err_h / scale_h


def test_thesis_constraint_jacobians():
    p = rig("intrinsic", True)
    for pose in POSES[::3]:
        j_x, j_q = K.constraint_jacobians(p, pose)
        assert np.allclose(np.linalg.solve(j_q, j_x), K.jacobian_pinv(p, pose), atol=1e-15)


@pytest.mark.parametrize("convention, off_axis", ALL_RIGS)
def test_kernel_direction(convention, off_axis):
    p = rig(convention, off_axis)
    for pose in POSES:
        n = K.kernel_direction(p, pose)
        jac = K.jacobian_pinv(p, pose)
        assert np.linalg.norm(n) == pytest.approx(1.0, abs=1e-14)
        assert np.max(np.abs(jac.T @ n)) < 1e-15
        assert n.sum() > 0
    if not off_axis:
        assert np.allclose(K.kernel_direction(p, [0.0, 0.0]), np.ones(3) / math.sqrt(3), atol=1e-15)


def test_virtual_work_f_equals_jt_tau():
    # f = J†ᵀτ: the work of the leg forces over a small motion equals f · δx
    p = rig("intrinsic", True)
    tau = np.array([120.0, -40.0, 75.0])
    for pose in POSES[::2]:
        dx = np.array([2e-7, -1e-7])
        dl = K.leg_lengths(p, pose + dx) - K.leg_lengths(p, pose - dx)
        f = K.torque_from_leg_forces(p, pose, tau)
        assert f @ (2 * dx) == pytest.approx(tau @ dl, rel=1e-6)


@pytest.mark.parametrize("convention, off_axis", ALL_RIGS)
def test_forward_kinematics_round_trip(convention, off_axis):
    p = rig(convention, off_axis)
    for pose in POSES:
        found, rms, _ = K.forward_kinematics(p, K.leg_lengths(p, pose))
        assert np.max(np.abs(found - pose)) < 1e-12 and rms < 1e-14


def test_forward_kinematics_rejects_bad_lengths():
    p = rig()
    with pytest.raises(ValueError):
        K.forward_kinematics(p, [0.3, float("nan"), 0.3])
    with pytest.raises(ValueError):
        K.forward_kinematics(p, [0.3, 0.3])


def test_load_unit_kinematics():
    lu = rig().load_unit
    worst = 0.0
    for pose in POSES:
        jac = K.load_unit_jacobian(lu, pose)
        assert jac.shape == (2, 2)
        worst = max(worst, np.max(np.abs(jac - _fd_jacobian(lu, pose))) / np.max(np.abs(jac)))
        lengths = K.load_unit_leg_lengths(lu, pose)
        assert np.max(np.abs(K.load_unit_forward(lu, lengths) - pose)) < 1e-12
        torque = np.array([30.0, -8.0])
        forces = K.load_unit_leg_forces(lu, pose, torque)
        assert np.allclose(jac.T @ forces, torque, atol=1e-10)
    assert worst < FD_RTOL


def test_bad_pose_raises():
    p = rig()
    for bad in ([float("nan"), 0.0], [0.0, float("inf")], [0.1], "ab"):
        with pytest.raises(ValueError):
            K.leg_lengths(p, bad)


def test_redundant_manipulability_never_below_non_redundant():
    # M_r = M_nr + j3 j3ᵀ (rank-one update): det M_r >= det M_nr everywhere, both geometries
    pitch = np.linspace(-1.2, 1.2, 49)
    roll = np.linspace(-0.8, 0.8, 33)
    for off_axis in (False, True):
        maps = analysis.manipulability_maps(rig("intrinsic", off_axis), pitch, roll, (0, 1))
        assert np.all(maps["manip_r"] >= maps["manip_nr"] * (1 - 1e-12))
        assert np.all((maps["dext_r"] >= 0) & (maps["dext_r"] <= 1)) and np.all(maps["dext_nr"] <= 1)
    # spot check against the direct definition
    p = rig()
    pose = [0.2, -0.1]
    jac = K.jacobian_pinv(p, pose)
    assert K.manipulability(p, pose) == pytest.approx(np.linalg.det(jac.T @ jac), rel=1e-12)
    assert K.manipulability(p, pose, legs=(0, 1)) == pytest.approx(np.linalg.det(jac[:2]) ** 2, rel=1e-12)


def test_non_redundant_singularities():
    # Default geometry: the non-redundant 2-leg design (legs 1, 2) has no singular pose in the work
    # range nor in the Table 3 design range (pitch -60..+20 deg, roll +-10 deg); it only loses rank
    # at roll ~ +-86 deg. Unlike the thesis's Fig. 4.3 geometry.
    p = rig()
    design = analysis.load_design()
    (p0, p1), (r0, r1) = analysis.design_range(design)
    maps = analysis.manipulability_maps(p, np.linspace(p0, p1, 41), np.linspace(r0, r1, 21))
    assert not analysis.singular_poses(maps, (p0, p1), (r0, r1))["in_range"]
    assert np.min(np.abs(maps["det_jnr"])) > 1e-4
    # With platform points 0.1 m below the joint centre the non-redundant design does lose rank
    # inside +-40 deg; there the redundant design keeps a well-conditioned J†.
    off = p.derive({"geometry": {"platform_points": (p.platform_points + [0.0, 0.0, -0.1]).tolist()}})
    pitch = np.radians(np.linspace(-60, 60, 121))
    roll = np.radians(np.linspace(-40, 40, 81))
    maps = analysis.manipulability_maps(off, pitch, roll)
    sing = analysis.singular_poses(maps, (pitch[0], pitch[-1]), (roll[0], roll[-1]))
    assert sing["in_range"]

    def det_nr(b, g):
        jac = K.jacobian_pinv(off, [b, g])
        return jac[0, 0] * jac[1, 1] - jac[0, 1] * jac[1, 0]

    found = 0
    det = maps["det_jnr"]
    for r in range(0, roll.size, 10):
        for c in range(pitch.size - 1):
            if np.sign(det[r, c]) != np.sign(det[r, c + 1]):
                lo, hi = pitch[c], pitch[c + 1]  # bisection to the exact singular pitch at this roll
                for _ in range(60):
                    mid = 0.5 * (lo + hi)
                    if np.sign(det_nr(mid, roll[r])) == np.sign(det_nr(lo, roll[r])):
                        lo = mid
                    else:
                        hi = mid
                jac = K.jacobian_pinv(off, [lo, roll[r]])
                s_nr = np.linalg.svd(jac[:2], compute_uv=False)
                s_r = np.linalg.svd(jac, compute_uv=False)
                assert s_nr[1] / s_nr[0] < 1e-9        # the 2-leg J† has lost rank
                assert s_r[1] / s_r[0] > 0.05          # the 3-leg J† has not
                found += 1
    assert found >= 3
