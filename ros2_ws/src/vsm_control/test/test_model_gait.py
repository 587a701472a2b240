"""Offline gait study (thesis 4.6, Appendix D): the stance profile and its point-by-point solution,
back-computed through Alg. 3 and the forward model."""
import numpy as np
import pytest

from model_cases import rig
from vsm_control.model import gait as G
from vsm_control.model import kinematics as Kin

N_POINTS = 26  # 4 % steps keep the test fast; the study default is 51


@pytest.fixture(scope="module")
def profile():
    return G.load_stance_profile()


@pytest.fixture(scope="module")
def study_params(profile):
    return G.study_params(rig(), profile)


def test_profile_shape_and_source(profile):
    assert "thesis" in profile.source and "not" in profile.source  # source stated, not measured data
    assert profile.body_mass == 63.0
    pct, pitch, tq = profile.sample(201)
    early = pct < 20.0
    # heel-strike bump before 20 %: a dorsiflexing torque extremum and a plantarflexion angle peak
    i_t = np.argmin(tq[early])
    i_a = np.argmax(pitch[early])
    assert tq[early][i_t] < -0.1 and 0.0 < pct[early][i_t] < 20.0
    assert pitch[early][i_a] > np.radians(3.0) and 0.0 < pct[early][i_a] < 20.0
    # peak torque ~1.8 Nm/kg at ~80 % stance, maximum dorsiflexion there too
    i_peak = np.argmax(tq)
    assert tq[i_peak] == pytest.approx(1.8, abs=0.01) and 75.0 <= pct[i_peak] <= 85.0
    assert 70.0 <= pct[np.argmin(pitch)] <= 85.0
    assert tq[0] == pytest.approx(0.0, abs=1e-12) and tq[-1] == pytest.approx(0.0, abs=1e-12)
    assert tq[i_peak] * profile.body_mass == pytest.approx(113.4, abs=0.7)


@pytest.mark.parametrize("mode", ["predefined_stiffness", "energy_optimal", "front_spring_50pct"])
def test_offline_study_and_back_computation(profile, study_params, mode):
    p = study_params
    assert p.spring.d0 == 0.015
    cfg = profile.study["modes"][mode]
    run = G.solve_stance(p, profile, mode, cfg, n_points=N_POINTS)
    if mode == "predefined_stiffness":
        # the 63 kg load stiffens pitch beyond 800 Nm/rad at mid stance: those points say so, with the
        # range, and still return the (valid) best fit; the other points meet both targets' ranges
        assert run.valid.all(), {r.status for r in run.results}
        unreachable = [r for r in run.results if not r.success]
        assert unreachable and {r.status for r in unreachable} == {"stiffness_target_unreachable"}
        for r in unreachable:
            lo, hi = r.reachable_range["pitch_stiffness"]
            assert not lo <= 800.0 <= hi and "pitch stiffness target 800" in r.reason
        for r in run.results:
            if r.success:
                for name, t in (("pitch_stiffness", 800.0), ("roll_stiffness", 900.0)):
                    lo, hi = r.reachable_range[name]
                    assert lo * (1 - 1e-6) <= t <= hi * (1 + 1e-6)
    else:
        assert run.success.all(), {r.status for r in run.results}
    # Appendix D: Alg. 3 from (q_a, q_f) returns angle and torque; Alg. 2 from (q_a, f) the angle
    assert np.nanmax(run.back_pose_error) < 1e-10
    assert np.nanmax(run.back_torque_error) < 1e-8
    assert np.nanmax(run.forward_pose_error) < 1e-10
    for r in run.results:
        assert r.residuals["equilibrium"] < 1e-9
    forces = run.column("leg_forces")
    # the 63 kg peak load is far beyond the rig's 500 N: reported, not hidden
    assert np.max(np.abs(forces)) > 1000.0
    assert not run.rig_ok.all() and run.rig_ok[0]
    qf = run.column("spring_deflections")
    assert np.all(np.abs(qf) <= p.limits.max_spring_stroke * (1 + 1e-12))
    if mode == "front_spring_50pct":
        assert np.all(np.abs(qf[:, 2]) <= 0.5 * p.spring.d0 * (1 + 1e-12))
        assert np.max(np.abs(qf[:, 2])) == pytest.approx(0.5 * p.spring.d0, rel=1e-9)  # it does bind
    if mode == "energy_optimal":
        k = run.column("stiffness_matrix")
        assert np.all(np.abs(k[:, 0, 1]) < 1e-9 * np.abs(k[:, 0, 0]))  # sagittal gait: no cross term


def test_energy_optimal_is_not_beaten_by_other_modes(profile, study_params):
    p = study_params
    e_opt = G.solve_stance(p, profile, "e", {"objective": "min_energy"}, n_points=11, back_compute=False)
    fit = G.solve_stance(p, profile, "k", profile.study["modes"]["predefined_stiffness"], n_points=11,
                         back_compute=False)
    e1 = e_opt.column("spring_energy")
    e2 = fit.column("spring_energy")
    assert np.all(e1 <= e2 + 1e-9)


def _load_unit_jacobian_fd(lu, pose, h=1e-6):
    """dl_lu/dx (2,2) [m/rad] by central differences of the control unit's leg lengths."""
    cols = []
    for j in range(2):
        dp = np.zeros(2)
        dp[j] = h
        cols.append((Kin.load_unit_leg_lengths(lu, np.asarray(pose) + dp)
                     - Kin.load_unit_leg_lengths(lu, np.asarray(pose) - dp)) / (2 * h))
    return np.array(cols).T


def test_rig_scaled_study_respects_all_limits(profile, study_params):
    # the rig = the VSM + the control unit, which applies -f so that the VSM legs carry the ankle load f
    p = study_params
    lu = p.load_unit
    scale = G.rig_torque_scale(p, profile, n_points=11, margin=0.9)
    assert 0.1 < scale < 0.5  # the rig carries well under half of the 63 kg torque profile
    run = G.solve_stance(p, profile, "energy_optimal", {"objective": "min_energy"}, torque_scale=scale,
                         limits=p.limits, n_points=11)
    assert run.success.all() and run.rig_ok.all()
    # VSM legs and springs within limits at every stance point
    assert np.max(np.abs(run.column("leg_forces"))) <= 500.0 * (1 + 1e-9)
    assert np.max(run.column("chamber_pressures")) <= 1e6 * (1 + 1e-9)
    # control-unit legs: F_lu from J_luᵀ F_lu = -f with a finite-difference J_lu, within 500 N everywhere
    peak = 0.0
    for i, r in enumerate(run.results):
        jac = _load_unit_jacobian_fd(lu, r.pose)
        f_lu = np.linalg.solve(jac.T, -r.external_torque)
        assert np.allclose(run.load_unit_forces[i], f_lu, rtol=1e-6, atol=1e-6)
        assert np.allclose(jac.T @ run.load_unit_forces[i] + r.external_torque, 0.0, atol=1e-6)
        peak = max(peak, np.max(np.abs(f_lu)))
    assert peak <= 0.9 * 500.0 * (1 + 1e-6)  # the same margin as the VSM
    # with this geometry the control unit binds: without the margin its peak leg force is the 500 N limit
    assert peak / 0.9 == pytest.approx(500.0, rel=1e-6)
    # and the VSM alone would carry more: its own limit lies above the control unit's
    vsm_only = G.solve_stance(p, profile, "f", {"objective": "min_force"}, torque_scale=scale / 0.9 * 1.05,
                              limits=p.limits, n_points=11, back_compute=False)
    assert vsm_only.success.all() and not vsm_only.rig_ok.all()
    unscaled = G.solve_stance(p, profile, "energy_optimal", {"objective": "min_energy"}, limits=p.limits,
                              n_points=11, back_compute=False)
    assert not unscaled.success.all()
    assert {r.status for r in unscaled.results if not r.success} == {"infeasible_limits"}
