"""The identification's measurement model (vsm_control.calibration): vectorised geometry and spring
law against the model library's scalar code, the residuals at the true parameters on synthetic data
(zero to round-off), the analytic Jacobian against central differences, the parameter layout, the
prior, the settings and the samples' file round trip."""
import math

import numpy as np
import pytest

from calibration_cases import POSES as POSES_SYN, nominal, synthetic, true_theta
from model_cases import ALL_RIGS, POSES, rig
from vsm_control.calibration.measurement import (MeasurementModel, leg_lengths_and_jacobians, piston_velocities,
                                                 spring_terms)
from vsm_control.calibration.parameters import (N_PARAMS, NAMES, SLICES, TareResult, make_prior, nominal_theta,
                                                params_of, theta_of, unpack)
from vsm_control.calibration.samples import Samples
from vsm_control.calibration.settings import load_settings, settings_from_dict
from vsm_control.config import ConfigError, config_path, load_yaml
from vsm_control.model import kinematics
from vsm_control.model.calibration import SensorCalibration
from vsm_control.model.params import load_params, params_from_dict, params_to_dict
from vsm_control.model.spring import SpringParams

SETTINGS = load_settings()


def _prior():
    nom = nominal()
    tare = TareResult(np.array([1.0, -2.0, 0.5, 3.0, -1.0]), np.full(5, 0.5), np.array([0.004, -0.003]),
                      np.full(2, 2e-4), 250)
    return nom, tare, make_prior(nom, SETTINGS.tolerances, tare)


@pytest.mark.parametrize("convention,off_axis", ALL_RIGS)
def test_vectorised_geometry_matches_the_model(convention, off_axis):
    p = rig(convention, off_axis)
    poses = np.array(POSES)
    lengths, jac = leg_lengths_and_jacobians(p.u - p.base_points, p.platform_points, poses, convention == "intrinsic")
    for k, pose in enumerate(poses):
        np.testing.assert_allclose(lengths[k], kinematics.leg_lengths(p, pose), rtol=0, atol=1e-15)
        np.testing.assert_allclose(jac[k], kinematics.jacobian_pinv(p, pose), rtol=0, atol=1e-15)
    lu = p.load_unit
    lengths, jac = leg_lengths_and_jacobians(lu.u - lu.base_points, lu.platform_points, poses,
                                             convention == "intrinsic")
    for k, pose in enumerate(poses):
        np.testing.assert_allclose(jac[k], kinematics.load_unit_jacobian(lu, pose), rtol=0, atol=1e-15)


def test_spring_terms_match_the_spring_law_and_their_derivatives():
    area, d0, kappa = 7.0685834705770345e-4, 0.015, 1.4
    p0 = np.array([1.04e5, 0.97e5])
    dead = np.array([0.12, 0.03])
    sp = SpringParams(kappa=kappa, area=area, p0_a=p0[0], p0_b=p0[1], V0_a=area * d0 * (1 + dead[0]),
                      V0_b=area * d0 * (1 + dead[1]), d0=d0)
    q = np.linspace(-0.012, 0.012, 41)
    terms = spring_terms(q, p0, dead, area, d0, kappa)
    law = sp.law
    np.testing.assert_allclose(terms.force, [law.force(v) for v in q], rtol=1e-13, atol=1e-11)
    np.testing.assert_allclose(terms.rate, [-law.rate(v) for v in q], rtol=1e-13)
    for k in range(2):   # central differences of the parameter derivatives
        h_p, h_d = 1.0, 1e-6
        e = np.eye(2)[k]
        fd_p = (spring_terms(q, p0 + h_p * e, dead, area, d0, kappa).force
                - spring_terms(q, p0 - h_p * e, dead, area, d0, kappa).force) / (2 * h_p)
        fd_d = (spring_terms(q, p0, dead + h_d * e, area, d0, kappa).force
                - spring_terms(q, p0, dead - h_d * e, area, d0, kappa).force) / (2 * h_d)
        np.testing.assert_allclose(terms.d_p0[:, k], fd_p, rtol=1e-7, atol=1e-12)
        np.testing.assert_allclose(terms.d_dead[:, k], fd_d, rtol=1e-6, atol=1e-6)
    assert np.isnan(spring_terms(np.array([d0 * 1.2]), p0, np.zeros(2), area, d0, kappa).force[0])


def test_residuals_vanish_at_the_true_parameters():
    """Noise-free data of a known rig: every residual is round-off (< 1e-8 N); a 1 mm shift of a
    platform point gives tens of newtons."""
    nom, _, prior = _prior()
    theta = true_theta(prior, np.random.default_rng(4))
    samples, tare = synthetic(theta, nom)
    model = MeasurementModel(samples, nom, tare, SETTINGS.experiment.min_piston_speed)
    assert model.n >= len(samples) - 4 * 3 * len(POSES_SYN)   # all but the turning points
    res_a, res_b = model.raw_residuals(theta)
    assert np.max(np.abs(res_a)) < 1e-8 and np.max(np.abs(res_b)) < 1e-8
    moved = theta.copy()
    moved[SLICES["platform"].start] += 1e-3
    res_a, _ = model.raw_residuals(moved)
    assert np.max(np.abs(res_a)) > 10.0


def test_piston_velocity_and_sample_selection():
    """dq_f/dt = J x' - q_a' from the positions: at a held pose the sweep's speed with the sweep's
    sign, except at the turning points, whose samples (slower than min_piston_speed) are not used;
    a sweep ten times too slow leaves no sample."""
    nom, _, prior = _prior()
    samples, tare = synthetic(prior.mean, nom, poses=[(0.1, 0.0)], points=15)
    v = piston_velocities(samples, nom)[np.arange(len(samples)), samples.sweep_leg]
    expected = -samples.actuator_velocities[np.arange(len(samples)), samples.sweep_leg]
    fast = np.abs(v) >= SETTINGS.experiment.min_piston_speed
    assert np.all(np.sign(v[fast]) == np.sign(expected[fast]))
    np.testing.assert_allclose(np.median(np.abs(v[fast])), 0.025, rtol=1e-9)
    model = MeasurementModel(samples, nom, tare, SETTINGS.experiment.min_piston_speed)
    assert 0 < len(samples) - model.n <= 2 * 3 * 2            # about the turning point of each sweep
    slow = Samples(samples.time * 10.0, samples.actuator_positions, samples.actuator_velocities * 0.1, samples.pose,
                   samples.forces, samples.segment, samples.sweep_leg)
    with pytest.raises(ValueError, match="no sample"):
        MeasurementModel(slow, nom, tare, SETTINGS.experiment.min_piston_speed)


def test_jacobian_matches_central_differences():
    """Analytic columns within 2e-5 of central differences; the two angle-offset columns are forward
    differences in the model itself (step 1e-6 rad), within 1e-4."""
    nom, _, prior = _prior()
    rng = np.random.default_rng(11)
    theta = true_theta(prior, rng)
    samples, tare = synthetic(theta, nom, rng=rng, points=6)
    model = MeasurementModel(samples, nom, tare, SETTINGS.experiment.min_piston_speed)
    at = true_theta(prior, np.random.default_rng(12), spread=0.5)
    model.set_whitening(at)
    jac = model.jacobian(at)
    assert jac.shape == (3 * model.n, N_PARAMS)
    for k in range(N_PARAMS):
        h = prior.std[k] * 1e-4
        e = np.zeros(N_PARAMS)
        e[k] = h
        fd = (model.residuals(at + e) - model.residuals(at - e)) / (2 * h)
        scale = max(float(np.max(np.abs(fd))), 1e-9)
        tol = 1e-4 if k in range(SLICES["angle_offset"].start, SLICES["angle_offset"].stop) else 2e-5
        assert np.max(np.abs(jac[:, k] - fd)) <= tol * scale, NAMES[k]


def test_parameter_round_trip_and_written_params():
    nom, tare, prior = _prior()
    theta = true_theta(prior, np.random.default_rng(3))
    params = params_of(theta, nom, {"source": "test"})
    back = theta_of(params, params.calibration)
    np.testing.assert_allclose(back, theta, rtol=1e-12, atol=1e-15)
    assert params.calibration.metadata["source"] == "test"
    assert not params.has_common_spring
    np.testing.assert_array_equal(params.u, nom.u)            # u is kept nominal
    data = params_to_dict(params)
    assert params_to_dict(params_from_dict(data)) == data      # the rig.yaml mapping round-trips exactly
    # the prior's mean is the nominal rig with the tolerance bands' centres and the tare
    p = unpack(prior.mean)
    np.testing.assert_allclose(p.offset, tare.force_offsets)
    np.testing.assert_allclose(p.dead, 0.075)
    assert math.isclose(prior.std[SLICES["base"].start], math.hypot(0.002, 0.002) / math.sqrt(3))
    assert math.isclose(prior.std[SLICES["force_gain"].start], 0.02 / math.sqrt(3))
    np.testing.assert_allclose(prior.std[SLICES["force_offset"]], 0.5 / math.sqrt(250))
    nt = unpack(nominal_theta(nom, tare))
    np.testing.assert_allclose(nt.dead, 0.0, atol=1e-12)
    np.testing.assert_allclose(nt.gain, 1.0)
    np.testing.assert_allclose(nt.friction, 0.0)


def test_theta_of_a_truth_is_relative_to_the_reference_u():
    p = load_params()
    shifted = p.derive({"geometry": {"u": (p.u + [0.001, 0.0, -0.002]).tolist(),
                                     "base_points": (p.base_points + [0.001, 0.0, -0.002]).tolist()}})
    a = theta_of(shifted, SensorCalibration(), u_reference=p.u)
    b = theta_of(p, SensorCalibration())
    np.testing.assert_allclose(a, b, atol=1e-15)              # the same legs: the same theta


def test_tare_result_and_samples_validate_and_round_trip(tmp_path):
    with pytest.raises(ValueError, match="force_offsets"):
        TareResult(np.zeros(4), np.ones(5), np.zeros(2), np.ones(2), 10)
    with pytest.raises(ValueError, match="samples"):
        TareResult(np.zeros(5), np.ones(5), np.zeros(2), np.ones(2), 1)
    nom, _, prior = _prior()
    samples, _ = synthetic(prior.mean, nom, poses=[(0.0, 0.0)], points=3)
    path = samples.save(tmp_path / "s.npz")
    back = Samples.load(path)
    for name in ("time", "actuator_positions", "pose", "forces", "segment", "sweep_leg"):
        np.testing.assert_array_equal(getattr(back, name), getattr(samples, name))
    bad = samples.forces.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="forces"):
        Samples(samples.time, samples.actuator_positions, samples.actuator_velocities, samples.pose, bad,
                samples.segment, samples.sweep_leg)


def test_settings_load_and_name_bad_fields():
    s = load_settings()
    assert s.experiment.min_piston_speed < s.experiment.sweep_speed
    data = load_yaml(config_path("calibration.yaml"))
    data["experiment"]["sweep_speed"] = 0.0
    with pytest.raises(ConfigError, match="experiment.sweep_speed"):
        settings_from_dict(data)
    data = load_yaml(config_path("calibration.yaml"))
    data["tolerances"]["dead_volume"] = [-0.1, 0.1]
    with pytest.raises(ConfigError, match="tolerances.dead_volume"):
        settings_from_dict(data)
    data = load_yaml(config_path("calibration.yaml"))
    data["experiment"]["max_deflection"] = 1.0
    with pytest.raises(ConfigError, match="max_deflection"):
        settings_from_dict(data)
