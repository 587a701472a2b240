"""Offline gait study (thesis 4.6, Appendix D): the stance profile and its point-by-point solution,
back-computed through Alg. 3 and the forward model."""
import numpy as np
import pytest

from model_cases import rig
from vsm_control.model import gait as G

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


def test_rig_scaled_study_respects_all_limits(profile, study_params):
    p = study_params
    scale = G.rig_torque_scale(p, profile, n_points=11, margin=0.9)
    assert 0.2 < scale < 1.0  # the rig carries well under half of the 63 kg torque profile
    run = G.solve_stance(p, profile, "energy_optimal", {"objective": "min_energy"}, torque_scale=scale,
                         limits=p.limits, n_points=11)
    assert run.success.all() and run.rig_ok.all()
    assert np.max(np.abs(run.column("leg_forces"))) <= 500.0 * (1 + 1e-9)
    assert np.max(run.column("chamber_pressures")) <= 1e6 * (1 + 1e-9)
    unscaled = G.solve_stance(p, profile, "energy_optimal", {"objective": "min_energy"}, limits=p.limits,
                              n_points=11, back_compute=False)
    assert not unscaled.success.all()
    assert {r.status for r in unscaled.results if not r.success} == {"infeasible_limits"}
