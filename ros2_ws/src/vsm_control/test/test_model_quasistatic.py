"""Quasi-static problems (Table 2, Alg. 2-5): round trips, equilibrium residuals, objectives
against brute force, stiffness targets and branches, limits as failures with reasons.

Tolerances: equilibrium |J†ᵀτ - f| < 1e-9 Nm, kinematics |l - q_a - q_f| < 1e-12 m, spring law
< 1e-8 N, pose round trips < 1e-10 rad, stiffness targets 1e-6 relative."""
import math

import numpy as np
import pytest

from model_cases import ALL_RIGS, rig
from vsm_control.model import kinematics as Kin
from vsm_control.model import quasistatic as Q
from vsm_control.model import spring as S

REQUESTS = [((0.0, 0.0), (0.0, 0.0)), ((0.1, 0.05), (5.0, 1.0)), ((-0.3, 0.1), (-12.0, 4.0)),
            ((0.4, -0.15), (20.0, -5.0)), ((0.25, 0.0), (30.0, 0.0))]
OBJECTIVES = [("min_energy", {}), ("min_force", {}), ("preload", {"preload": 120.0}),
              ("pitch_stiffness", {"pitch_stiffness": 450.0}), ("roll_stiffness", {"roll_stiffness": 300.0}),
              ("weighted_fit", {"pitch_stiffness": 400.0, "roll_stiffness": 500.0})]


def _check_solution(p, res, pose, f):
    assert res.success, (res.status, res.reason)
    assert res.residuals["equilibrium"] < 1e-9
    assert res.residuals["kinematic"] < 1e-12
    assert res.residuals["spring"] < 1e-8
    lengths, jac, _ = Kin.leg_geometry(p, pose)
    assert np.allclose(res.actuator_lengths + res.spring_deflections, lengths, atol=1e-12)  # eq. 3.4
    tau = S.spring_force(p.spring, res.spring_deflections)
    assert np.allclose(res.leg_forces, tau, atol=1e-8)
    assert np.allclose(jac.T @ tau, f, atol=1e-9)
    lim = p.limits
    assert np.all(np.abs(res.leg_forces) <= lim.max_leg_force * (1 + 1e-9))
    assert np.all(res.chamber_pressures <= lim.max_chamber_pressure * (1 + 1e-9))
    assert np.all(np.abs(res.spring_deflections) <= lim.max_spring_stroke * (1 + 1e-9))
    assert np.all((res.actuator_lengths >= lim.actuator_min - 1e-12)
                  & (res.actuator_lengths <= lim.actuator_max + 1e-12))
    assert np.all(res.stiffness_eigenvalues > 0)
    assert res.spring_energy == pytest.approx(float(np.sum(S.spring_energy(p.spring, res.spring_deflections))),
                                              rel=1e-9, abs=1e-12)
    pa, pb = S.chamber_pressures(p.spring, res.spring_deflections)
    assert np.allclose(res.chamber_pressures, np.stack([pa, pb], axis=1), rtol=1e-12)


@pytest.mark.parametrize("convention, off_axis", ALL_RIGS)
def test_inverse_then_forward_returns_pose_and_load(convention, off_axis):
    p = rig(convention, off_axis)
    worst_x = 0.0
    for pose, f in REQUESTS:
        for obj, kw in OBJECTIVES:
            res = Q.solve_inverse(p, pose, f, obj, **kw)
            _check_solution(p, res, pose, f)
            fw = Q.solve_forward(p, res.actuator_lengths, f)  # cold start: finds the pose by itself
            assert fw.success, fw.reason
            assert fw.residual < 1e-9
            worst_x = max(worst_x, np.max(np.abs(fw.pose - np.array(pose))))
            assert np.allclose(fw.spring_deflections, res.spring_deflections, atol=1e-11)
            assert fw.spring_energy == pytest.approx(res.spring_energy, rel=1e-8, abs=1e-10)
            # forward-full (Alg. 3) from (q_a, q_f) gives back pose and load
            full = Q.solve_forward_full(p, res.actuator_lengths, res.spring_deflections)
            assert full.success and full.residual < 1e-12
            assert np.allclose(full.pose, pose, atol=1e-10)
            assert np.allclose(full.external_torque, f, atol=1e-9)
    assert worst_x < 1e-10, worst_x


def test_forward_then_forward_full_returns_load():
    p = rig("intrinsic", True)
    base = p.zero_pose_lengths
    for dq, f in (((0.0, 0.0, 0.0), (0.0, 0.0)), ((0.004, -0.003, 0.006), (3.0, -1.0)),
                  ((-0.01, -0.01, 0.012), (-8.0, 2.0)), ((0.002, 0.008, -0.002), (0.0, 5.0))):
        fw = Q.solve_forward(p, base + np.array(dq), f)
        assert fw.success, fw.reason
        full = Q.solve_forward_full(p, fw.actuator_lengths, fw.spring_deflections)
        assert full.success
        assert np.allclose(full.external_torque, f, atol=1e-9)
        assert np.allclose(full.pose, fw.pose, atol=1e-11)


def test_forward_full_detects_inconsistent_lengths():
    p = rig()
    res = Q.solve_inverse(p, (0.1, 0.0), (0.0, 0.0))
    q_f = res.spring_deflections + np.array([0.0, 0.0, 0.002])  # leg 3 no longer closes the loop
    full = Q.solve_forward_full(p, res.actuator_lengths, q_f)
    assert not full.success and full.status == "inconsistent_lengths" and full.residual > 1e-4


def test_preload_does_not_change_pose_or_load():
    p = rig("intrinsic", True)
    pose, f = (0.2, -0.08), (6.0, 2.0)
    sols = [Q.solve_inverse(p, pose, f, "preload", preload=s) for s in (-200.0, 0.0, 250.0)]
    for r in sols:
        _check_solution(p, r, pose, f)
    n = sols[0].kernel_direction
    assert np.allclose(sols[2].leg_forces - sols[0].leg_forces, 450.0 * n, atol=1e-9)
    k = [r.stiffness_matrix[0, 0] for r in sols]
    assert k[0] != pytest.approx(k[2], rel=1e-3)  # but the stiffness does change


def test_stiffness_targets_are_met():
    p = rig()
    for pose, f in REQUESTS:
        for obj, t in (("pitch_stiffness", 500.0), ("roll_stiffness", 650.0)):
            res = Q.solve_inverse(p, pose, f, obj, **{obj: t})
            _check_solution(p, res, pose, f)
            k = res.stiffness_matrix[0, 0] if obj == "pitch_stiffness" else res.stiffness_matrix[1, 1]
            assert k == pytest.approx(t, rel=1e-6)
            lo, hi = res.reachable_range[obj]
            assert lo <= t <= hi


def test_twin_solutions_and_branch_choice():
    # neutral, no load: K(s) is even in s -> two solutions +-s; default picks the compressive (s > 0)
    p = rig()
    a = Q.solve_inverse(p, (0.0, 0.0), (0.0, 0.0), "pitch_stiffness", pitch_stiffness=200.0)
    b = Q.solve_inverse(p, (0.0, 0.0), (0.0, 0.0), "pitch_stiffness", pitch_stiffness=200.0, warm_start=-50.0)
    assert a.success and b.success
    assert a.preload > 0 and b.preload == pytest.approx(-a.preload, rel=1e-9)
    assert b.stiffness_matrix[0, 0] == pytest.approx(200.0, rel=1e-9)
    # warm start from a result keeps the branch (gait continuity)
    c = Q.solve_inverse(p, (0.02, 0.0), (1.0, 0.0), "pitch_stiffness", pitch_stiffness=210.0, warm_start=b)
    assert c.success and c.preload < 0


def test_reachable_range_matches_brute_force():
    p = rig("intrinsic", True)
    pose, f = (0.15, 0.05), (10.0, 2.0)
    res = Q.solve_inverse(p, pose, f, "pitch_stiffness", pitch_stiffness=1e5)
    assert res.status == "stiffness_target_unreachable" and not res.success
    assert "outside the reachable range" in res.reason
    s_lo, s_hi = res.preload_range
    grid = np.linspace(s_lo, s_hi, 801)
    k = [Q.solve_inverse(p, pose, f, "preload", preload=s).stiffness_matrix[0, 0] for s in grid]
    lo, hi = res.reachable_range["pitch_stiffness"]
    assert lo == pytest.approx(min(k), rel=1e-4) and lo <= min(k) + 1e-9
    assert hi == pytest.approx(max(k), rel=1e-12)
    assert res.stiffness_matrix[0, 0] == pytest.approx(hi, rel=1e-9)  # nearest admissible returned
    below = Q.solve_inverse(p, pose, f, "pitch_stiffness", pitch_stiffness=0.5 * lo)
    assert below.status == "stiffness_target_unreachable"
    assert below.stiffness_matrix[0, 0] == pytest.approx(lo, rel=1e-9)


@pytest.mark.parametrize("obj, kw", [("min_energy", {}), ("min_force", {}),
                                     ("weighted_fit", {"pitch_stiffness": 300.0, "roll_stiffness": 450.0})])
def test_objectives_against_brute_force(obj, kw):
    p = rig("intrinsic", True)
    pose, f = (-0.2, 0.1), (-9.0, 3.0)
    res = Q.solve_inverse(p, pose, f, obj, **kw)
    _check_solution(p, res, pose, f)
    s_lo, s_hi = res.preload_range
    grid = [Q.solve_inverse(p, pose, f, "preload", preload=s) for s in np.linspace(s_lo, s_hi, 601)]

    def value(r):
        if obj == "min_energy":
            return r.spring_energy
        if obj == "min_force":
            return np.max(np.abs(r.leg_forces))
        w = res.targets["weights"]
        k = r.stiffness_matrix
        return w[0] * (k[0, 0] - kw["pitch_stiffness"]) ** 2 + w[1] * (k[1, 1] - kw["roll_stiffness"]) ** 2

    best = min(value(r) for r in grid)
    assert value(res) <= best + 1e-9 * max(1.0, abs(best))


def test_min_force_without_load_is_zero_preload():
    p = rig()
    res = Q.solve_inverse(p, (0.0, 0.0), (0.0, 0.0), "min_force")
    assert res.success and np.max(np.abs(res.leg_forces)) < 1e-9 and np.allclose(res.spring_deflections, 0.0)
    assert np.allclose(res.actuator_lengths, p.zero_pose_lengths)


# ----------------------------------------------------------------------------- limits
def test_pose_outside_work_range_fails():
    p = rig()
    res = Q.solve_inverse(p, (0.7, 0.0), (0.0, 0.0))
    assert not res.success and res.status == "pose_outside_workspace" and "pitch" in res.reason
    assert np.all(np.isnan(res.actuator_lengths))
    res = Q.solve_inverse(p, (0.0, -0.3), (0.0, 0.0))
    assert res.status == "pose_outside_workspace" and "roll" in res.reason


def test_load_beyond_force_and_pressure_limits_fails():
    p = rig()
    # 113 Nm (1.8 Nm/kg x 63 kg) needs > 900 N in some leg even with the min-max force distribution
    res = Q.solve_inverse(p, (0.1, 0.0), (113.4, 0.0), "min_force")
    assert not res.success and res.status == "infeasible_limits"
    assert "limit" in res.reason and np.all(np.isnan(res.actuator_lengths))
    # with only the force limit lifted the pressure limit still binds
    from dataclasses import replace
    res = Q.solve_inverse(p, (0.1, 0.0), (113.4, 0.0), "min_force", limits=replace(p.limits, max_leg_force=math.inf))
    assert res.status == "infeasible_limits" and "pressure" in res.reason
    # thesis offline conditions: solvable, but far beyond the 500 N limit
    from vsm_control.model.gait import offline_limits
    res = Q.solve_inverse(p, (0.1, 0.0), (113.4, 0.0), "min_force", limits=offline_limits(p))
    assert res.success and np.max(np.abs(res.leg_forces)) > 900.0


def test_spring_stroke_restriction():
    p = rig()
    lim3 = 0.5 * p.spring.d0
    res = Q.solve_inverse(p, (0.1, 0.0), (20.0, 0.0), "min_energy", spring_stroke_limits=(0.014, 0.014, lim3))
    _check_solution(p, res, (0.1, 0.0), (20.0, 0.0))
    assert abs(res.spring_deflections[2]) <= lim3 * (1 + 1e-12)
    tight = Q.solve_inverse(p, (0.1, 0.0), (20.0, 0.0), "min_energy", spring_stroke_limits=(1e-5, 1e-5, 1e-5))
    assert tight.status == "infeasible_limits" and "stroke" in tight.reason


def test_actuator_range_limits():
    p = rig()
    # pitch 0.5 with a large negative preload would need actuator lengths beyond 125 %? -> the
    # admissible preload interval reflects the actuator range; asking outside it fails
    res = Q.solve_inverse(p, (0.5, 0.0), (0.0, 0.0), "preload", preload=1e4)
    assert res.status == "preload_outside_range" and not res.success
    lo, hi = res.preload_range
    assert lo < hi < 1e4
    # a rig whose stroke cannot reach the pose at all
    short = p.derive({"limits": {"actuator_length_fraction": [0.99, 1.01]}})
    res = Q.solve_inverse(short, (0.4, 0.0), (0.0, 0.0))
    assert res.status == "infeasible_limits" and "actuator" in res.reason


def test_forward_reports_limit_violations():
    p = rig()
    base = p.zero_pose_lengths
    fw = Q.solve_forward(p, base - 0.0135, (0.0, 0.0))  # all springs compressed ~13 mm: ~10 bar, > 500 N
    assert fw.residual < 1e-9  # the equilibrium exists ...
    assert not fw.success and fw.status == "limits_exceeded" and fw.violations  # ... but is not allowed
    assert any("force" in v for v in fw.violations)
    far = Q.solve_forward(p, base - 0.05, (0.0, 0.0))  # 50 mm beyond the stroke in every leg
    assert not far.success and far.status == "infeasible_actuator_lengths"


def test_malformed_input_raises():
    p = rig()
    with pytest.raises(ValueError):
        Q.solve_inverse(p, (float("nan"), 0.0), (0.0, 0.0))
    with pytest.raises(ValueError):
        Q.solve_inverse(p, (0.0, 0.0), (1.0,))
    with pytest.raises(ValueError):
        Q.solve_inverse(p, (0.0, 0.0), (0.0, 0.0), "pitch_stiffness")  # target missing
    with pytest.raises(ValueError):
        Q.solve_inverse(p, (0.0, 0.0), (0.0, 0.0), "max_fun")
    with pytest.raises(ValueError):
        Q.solve_forward(p, (0.3, 0.3, float("inf")), (0.0, 0.0))


def test_thesis_alg4_balancing_equation_is_ill_posed():
    # Known (issue): with a roll torque the balancing equation q_a1 = q_a2 has no exact solution,
    # while the preload formulation solves the same request exactly.
    p = rig()
    res = Q.thesis_inverse(p, (0.0, 0.05), (0.0, 4.0))
    assert np.max(np.abs(res.fun)) > 1e-3
    ours = Q.solve_inverse(p, (0.0, 0.05), (0.0, 4.0))
    _check_solution(p, ours, (0.0, 0.05), (0.0, 4.0))


def test_weighted_fit_closed_form_at_neutral():
    # neutral pose, no load, symmetric rig: K_bb(s) = K_gg(s) for every preload, so the best fit of
    # w1 (K - 800)² + w2 (K - 900)² with w = 1/t² is the weighted mean K* = (w1 800 + w2 900)/(w1 + w2)
    from vsm_control.model.gait import offline_limits
    p = rig()
    w1, w2 = 1 / 800 ** 2, 1 / 900 ** 2
    k_star = (w1 * 800 + w2 * 900) / (w1 + w2)
    for lim in (None, offline_limits(p)):
        res = Q.solve_inverse(p, (0.0, 0.0), (0.0, 0.0), "weighted_fit", pitch_stiffness=800.0,
                              roll_stiffness=900.0, limits=lim)
        assert res.success and res.preload > 0
        assert res.stiffness_matrix[0, 0] == pytest.approx(k_star, rel=1e-9)
        assert res.stiffness_matrix[1, 1] == pytest.approx(k_star, rel=1e-9)


# ----------------------------------------------------------------------------- weighted-fit reachability
def _ranges(p, pose, f):
    """Exact reachable K_bb and K_gg ranges [Nm/rad] over the admissible preloads (single-target solver)."""
    res = Q.solve_inverse(p, pose, f, "pitch_stiffness", pitch_stiffness=1.0)
    return res.reachable_range["pitch_stiffness"], res.reachable_range["roll_stiffness"]


def test_weighted_fit_target_outside_its_range_is_reported_with_best_fit():
    p = rig("intrinsic", True)
    pose, f = (0.15, 0.05), (10.0, 2.0)
    (pb_lo, pb_hi), (rg_lo, rg_hi) = _ranges(p, pose, f)
    t_pitch, t_roll = 1.5 * pb_hi, 0.5 * (rg_lo + rg_hi)
    res = Q.solve_inverse(p, pose, f, "weighted_fit", pitch_stiffness=t_pitch, roll_stiffness=t_roll)
    assert not res.success and res.status == "stiffness_target_unreachable"
    assert "pitch stiffness target" in res.reason and "roll stiffness" not in res.reason
    assert f"{pb_hi:.6g}" in res.reason  # the range is named
    assert res.reachable_range["pitch_stiffness"] == pytest.approx((pb_lo, pb_hi), rel=1e-9)
    assert res.reachable_range["roll_stiffness"] == pytest.approx((rg_lo, rg_hi), rel=1e-9)
    # the best weighted fit is still returned, and it is a valid configuration
    assert res.configuration_valid and not res.violations
    assert res.residuals["equilibrium"] < 1e-9 and np.all(res.stiffness_eigenvalues > 0)
    w = res.targets["weights"]
    s_lo, s_hi = res.preload_range
    grid = [Q.solve_inverse(p, pose, f, "preload", preload=s) for s in np.linspace(s_lo, s_hi, 401)]

    def fit(r):
        k = r.stiffness_matrix
        return w[0] * (k[0, 0] - t_pitch) ** 2 + w[1] * (k[1, 1] - t_roll) ** 2

    best = min(fit(r) for r in grid)
    assert fit(res) <= best + 1e-9 * best


def test_weighted_fit_below_the_roll_range_and_both_out_of_range():
    p = rig()
    pose, f = (-0.2, 0.1), (-9.0, 3.0)
    (pb_lo, pb_hi), (rg_lo, rg_hi) = _ranges(p, pose, f)
    res = Q.solve_inverse(p, pose, f, "weighted_fit", pitch_stiffness=0.5 * (pb_lo + pb_hi),
                          roll_stiffness=0.5 * rg_lo)
    assert res.status == "stiffness_target_unreachable"
    assert "roll stiffness target" in res.reason and "pitch stiffness" not in res.reason
    both = Q.solve_inverse(p, pose, f, "weighted_fit", pitch_stiffness=2.0 * pb_hi, roll_stiffness=0.5 * rg_lo)
    assert both.status == "stiffness_target_unreachable"
    assert "pitch stiffness target" in both.reason and "roll stiffness target" in both.reason


def test_weighted_fit_of_individually_reachable_targets_succeeds_as_a_compromise():
    # one free preload: both targets inside their own ranges but not met at once -> success (rule)
    p = rig()
    pose, f = (0.1, 0.05), (10.0, 2.0)
    (pb_lo, pb_hi), (rg_lo, rg_hi) = _ranges(p, pose, f)
    t_pitch, t_roll = pb_lo + 0.9 * (pb_hi - pb_lo), rg_lo + 0.1 * (rg_hi - rg_lo)
    res = Q.solve_inverse(p, pose, f, "weighted_fit", pitch_stiffness=t_pitch, roll_stiffness=t_roll)
    _check_solution(p, res, pose, f)
    assert res.residuals["target"] > 10.0  # not met jointly [Nm/rad] ...
    assert res.reason == ""                 # ... and that is no failure
    # a zero weight drops that target from the check (and from the fit)
    res = Q.solve_inverse(p, pose, f, "weighted_fit", pitch_stiffness=t_pitch, roll_stiffness=0.1 * rg_lo,
                          weights=(1.0, 0.0))
    assert res.success and res.stiffness_matrix[0, 0] == pytest.approx(t_pitch, rel=1e-6)


def test_weighted_fit_reachability_matches_the_exact_ranges():
    # the cheap convexity decision against the exact ranges, on random requests and targets
    # (targets within 1e-4 of a range end are skipped: there the 1e-6 tolerance decides)
    p = rig("extrinsic", True)
    rng = np.random.default_rng(7)
    decided = {True: 0, False: 0}
    for _ in range(60):
        pose = (rng.uniform(-0.4, 0.4), rng.uniform(-0.15, 0.15))
        f = (rng.uniform(-20.0, 20.0), rng.uniform(-5.0, 5.0))
        ranges = _ranges(p, pose, f)
        targets = [lo + rng.uniform(-0.3, 1.3) * (hi - lo) for lo, hi in ranges]
        targets = [max(t, 1.0) for t in targets]
        inside = [lo <= t <= hi for t, (lo, hi) in zip(targets, ranges)]
        if any(min(abs(t - lo), abs(t - hi)) < 1e-4 * hi for t, (lo, hi) in zip(targets, ranges)):
            continue
        warm = Q.solve_inverse(p, pose, f, "min_energy")
        for ws in (None, warm):
            res = Q.solve_inverse(p, pose, f, "weighted_fit", pitch_stiffness=targets[0], roll_stiffness=targets[1],
                                  warm_start=ws)
            assert res.configuration_valid
            assert res.success == all(inside), (pose, f, targets, ranges, res.reason)
            if not res.success:
                assert res.status == "stiffness_target_unreachable"
                assert ("pitch stiffness target" in res.reason) == (not inside[0])
                assert ("roll stiffness target" in res.reason) == (not inside[1])
            decided[res.success] += 1
    assert decided[True] >= 20 and decided[False] >= 20  # both outcomes exercised (both warm and cold)
