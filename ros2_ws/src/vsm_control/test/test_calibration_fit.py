"""The least-squares identification on synthetic data of known rigs (model-generated, seeded noise):
the parameters come back within their reported standard deviations, the fit explains the data to
the sensors' noise, the identifiability analysis finds the physics' degeneracies (the common force
scale, each leg's attachment along the leg against its chamber volumes), the optimiser agrees with
scipy's, and the result writes a rig file that loads back exactly."""
import numpy as np
import pytest
from scipy.optimize import least_squares

from calibration_cases import nominal, synthetic, true_theta
from vsm_control.calibration.fit import fit, levenberg_marquardt
from vsm_control.calibration.measurement import MeasurementModel
from vsm_control.calibration.parameters import NAMES, SLICES, TareResult, make_prior
from vsm_control.calibration.report import calibration_metadata, write_rig_file
from vsm_control.calibration.settings import load_settings
from vsm_control.model.params import load_params, params_to_dict

SETTINGS = load_settings()
SEEDS = (101, 202)


def _problem(seed: int):
    nom = nominal()
    tare0 = TareResult(np.zeros(5), np.full(5, 0.5), np.zeros(2), np.full(2, 2e-4), 400)
    prior0 = make_prior(nom, SETTINGS.tolerances, tare0)
    rng = np.random.default_rng(seed)
    print(f"synthetic rig seed {seed}")
    theta = true_theta(prior0, rng)
    samples, tare = synthetic(theta, nom, rng=rng)
    return nom, theta, samples, tare


@pytest.fixture(scope="module", params=SEEDS)
def solved(request):
    nom, theta, samples, tare = _problem(request.param)
    return nom, theta, tare, fit(samples, tare, nom, SETTINGS)


def test_parameters_within_their_reported_std(solved):
    """|error| / std <= 4 for all 45 parameters and mean (error/std)^2 within [0.2, 2] (with 45
    parameters 3 sigma is passed by chance in ~12 % of rigs; 4 sigma in 0.3 %)."""
    _, theta, _, res = solved
    z = (res.theta - theta) / res.std
    worst = int(np.argmax(np.abs(z)))
    assert np.max(np.abs(z)) <= 4.0, (f"{NAMES[worst]}: error {res.theta[worst] - theta[worst]:.3g}, "
                                      f"std {res.std[worst]:.3g}")
    assert 0.2 <= float(np.mean(z ** 2)) <= 2.0


def test_fit_explains_the_data_to_the_sensor_noise(solved):
    _, _, _, res = solved
    assert 0.9 <= res.after.whitened_rms <= 1.1
    assert np.all(res.after.spring_law_rms < 0.8)           # [N] noise 0.5 N plus the pose's through the spring
    assert np.all(res.before.spring_law_rms > 5.0)          # the nominal rig is far off
    # the well-determined parameters are far better than the prior
    for name in ("b1.x", "b2.y", "b3.x", "friction1", "friction2", "friction3"):
        k = NAMES.index(name)
        assert res.std[k] < 0.1 * res.prior.std[k], name


def test_identifiability_finds_the_physics_degeneracies(solved):
    _, _, _, res = solved
    ident = res.identifiability
    # the common force scale: all five gains together (with the p0), exactly unseen by the data
    assert ident.singular_values[-1] < 1e-6 * ident.singular_values[0]
    weakest = ident.weak[0]
    gains = sum(w * w for n, w in weakest.components if n.startswith("gain"))
    assert gains > 0.7, weakest.describe(8)
    # per leg: the attachment along the leg against the chamber volumes and pressures
    for leg in (1, 2, 3):
        names = {f"p0_a{leg}", f"p0_b{leg}", f"dead_a{leg}", f"dead_b{leg}", f"s{leg}.z"}
        found = [d for d in ident.weak if sum(w * w for n, w in d.components if n in names) > 0.8]
        assert found, f"leg {leg}: no weak along-leg direction in {[d.describe(6) for d in ident.weak]}"
        assert found[0].singular_value < 0.1
    # data fractions: the tare decides the angle offsets, the data the seal friction
    frac = dict(zip(NAMES, ident.data_fraction))
    assert frac["angle_pitch"] < 0.1 and frac["angle_roll"] < 0.1
    assert min(frac[f"friction{i}"] for i in (1, 2, 3)) > 0.99
    assert "angle_pitch" in ident.not_identified and "friction1" not in ident.not_identified


def test_levenberg_marquardt_agrees_with_scipy():
    """The optimiser of fit() and scipy's trust-region reflective least_squares reach the same
    minimum of the same problem (prior rows included): fit()'s cost is not above scipy's by more
    than 1e-9 of it, and the two minimisers agree within 1e-3 of each parameter's posterior std
    (along the weakly determined directions the cost is flat: the posterior std there is ~0.6 prior
    std, and where scipy stops on xtol the two differ by ~1e-5 prior std at the same cost)."""
    nom, _, samples, tare = _problem(303)
    prior = make_prior(nom, SETTINGS.tolerances, tare)
    model = MeasurementModel(samples, nom, tare, SETTINGS.experiment.min_piston_speed)
    model.set_whitening(prior.mean)
    lo = (prior.lower - prior.mean) / prior.std
    hi = (prior.upper - prior.mean) / prior.std

    def fun(z):
        return model.residuals(prior.mean + prior.std * z)

    def jac(z):
        return model.jacobian(prior.mean + prior.std * z) * prior.std

    z_lm, _, _ = levenberg_marquardt(fun, jac, np.zeros(prior.mean.size), lo, hi, 60)
    ref = least_squares(lambda z: np.concatenate([fun(z), z]), np.zeros(prior.mean.size),
                        jac=lambda z: np.vstack([jac(z), np.eye(z.size)]), bounds=(lo, hi), method="trf",
                        xtol=1e-12, ftol=1e-12, gtol=1e-12)
    def cost(z):
        return 0.5 * float(np.sum(np.concatenate([fun(z), z]) ** 2))

    assert cost(z_lm) <= cost(ref.x) * (1.0 + 1e-9)
    jac_full = np.vstack([jac(ref.x), np.eye(ref.x.size)])
    posterior_std = np.sqrt(np.diag(np.linalg.inv(jac_full.T @ jac_full)))
    assert np.max(np.abs(z_lm - ref.x) / posterior_std) < 1e-3


def test_written_file_loads_and_round_trips(solved, tmp_path):
    nom, _, tare, res = solved
    meta = calibration_metadata(res, tare, "test")
    params = res.params(nom, meta)
    path = write_rig_file(params, tmp_path / "calibrated.yaml", "test header\nsecond line")
    assert path.read_text().startswith("# test header\n# second line\n")
    back = load_params(path)
    assert params_to_dict(back) == params_to_dict(params)
    np.testing.assert_allclose(back.calibration.force_gain, res.theta[SLICES["force_gain"]])
    std = back.calibration.metadata["std"]
    assert set(std) == set(NAMES) and all(s > 0 for s in std.values())
    assert back.calibration.metadata["residuals"]["after"]["whitened_rms"] == res.after.whitened_rms
    assert back.calibration.metadata["not_identified"] == res.identifiability.not_identified


def test_data_noisier_than_the_tare_says_widen_the_reported_std():
    """The tare states a third of the sensors' true noise (what a noise model that lacks an error
    source does): the fit sees whitened residuals of ~2.5-3 and reports the std the data support
    (Birge ratio): the errors stay within 5 std, mean (error/std)^2 <= 3 (the fit weighs the data
    9x too heavily against the prior, so the weak directions carry a little more error than with
    the right noise); at the tare's std the data-determined parameters' (error/std)^2 would be
    s^2 ~ 9 times larger."""
    nom, theta, samples, tare = _problem(303)
    optimistic = TareResult(tare.force_offsets, tare.force_std / 3.0, tare.angle_offsets, tare.angle_std / 3.0,
                            tare.samples)
    res = fit(samples, optimistic, nom, SETTINGS)
    assert 2.0 <= res.after.whitened_rms <= 3.5
    z = (res.theta - theta) / res.std
    assert np.max(np.abs(z)) <= 5.0 and 0.2 <= float(np.mean(z ** 2)) <= 3.0, float(np.mean(z ** 2))
