"""The stiffness identification (vsm_bringup.experiment.identification) on synthetic holds with a
known K: exact without noise, within its own standard deviations with noise (a seeded Monte Carlo,
the seed printed), and refused when the steps cannot identify K."""
import numpy as np
import pytest

from vsm_bringup.experiment.identification import identify, step_torques
from vsm_bringup.experiment.settings import load_settings

K_TRUE = np.array([[120.0, 3.5], [3.5, 95.0]])        # [Nm/rad], symmetric positive definite
X0 = np.array([0.1, -0.05])                             # [rad]
PATTERN = load_settings().pattern                       # the configured holds
STEP = np.array([0.30, 0.24])                           # [Nm] = 2.5 mrad at K_TRUE's diagonal
SEED = 20261222


def _holds(k, noise_std, rng, quadratic=0.0):
    torques = step_torques(PATTERN, STEP)
    c = np.linalg.inv(k)
    dx = torques @ c.T
    poses = X0 + dx + quadratic * dx ** 2
    if noise_std:
        poses = poses + rng.normal(0.0, noise_std, poses.shape)
    return torques, poses


def test_noise_free_holds_give_k_exactly():
    torques, poses = _holds(K_TRUE, 0.0, None)
    ident = identify(torques, poses)
    np.testing.assert_allclose(ident.k, K_TRUE, rtol=1e-10)
    np.testing.assert_allclose(ident.x0, X0, atol=1e-14)
    assert ident.residual_rms < 1e-14


def test_symmetric_steps_cancel_a_quadratic_nonlinearity_to_first_order():
    """x = x0 + C t + a (C t)^2 with a = 10 /rad (2.5 % of the 2.5 mrad deflection): the even term is
    orthogonal to the symmetric steps, so the slopes (K) stay exact; it moves x0 only."""
    torques, poses = _holds(K_TRUE, 0.0, None, quadratic=10.0)
    ident = identify(torques, poses)
    np.testing.assert_allclose(ident.k, K_TRUE, rtol=1e-9)


def test_noisy_holds_agree_within_their_standard_deviations():
    """2e-5 rad std per hold mean (the rig's angle noise 2e-4 rad over ~100 readings), 2.5 mrad steps:
    expected relative std of K_aa sqrt(2) 2e-5 / 5e-3 = 0.57 %; each repetition within 3 % (5 std);
    over 400 repetitions the normalised errors (K - K_true) / std have a std of
    1 +- 0.15 (the reported std is right) and |error| < 4 std each."""
    print(f"seed {SEED}")
    rng = np.random.default_rng(SEED)
    sigma = 2e-5
    z = []
    for _ in range(400):
        torques, poses = _holds(K_TRUE, sigma, rng)
        ident = identify(torques, poses, np.full(poses.shape, sigma))
        assert np.all(np.abs(ident.k[[0, 1], [0, 1]] - np.diag(K_TRUE)) / np.diag(K_TRUE) < 0.03)
        z.append(((ident.k - K_TRUE) / ident.k_std)[[0, 1, 0], [0, 1, 1]])
    z = np.array(z)
    assert np.all(np.abs(z) < 4.0)
    np.testing.assert_allclose(z.std(axis=0), 1.0, atol=0.15)
    np.testing.assert_allclose(z.mean(axis=0), 0.0, atol=0.2)


def test_without_a_std_the_residuals_give_the_covariance():
    rng = np.random.default_rng(SEED + 1)
    print(f"seed {SEED + 1}")
    torques, poses = _holds(K_TRUE, 2e-5, rng)
    ident = identify(torques, poses)
    assert np.all(np.isfinite(ident.k_std)) and np.all(ident.k_std > 0)
    assert np.all(np.abs(ident.k - K_TRUE) < 5 * ident.k_std)


@pytest.mark.parametrize("torques", [
    [[0.0, 0.0], [0.3, 0.0], [-0.3, 0.0], [0.6, 0.0]],     # pitch only: roll not excited
    [[0.0, 0.0], [0.3, 0.0]],                              # too few holds
])
def test_steps_that_do_not_span_both_axes_are_refused(torques):
    poses = np.zeros((len(torques), 2))
    with pytest.raises(ValueError, match="identifiable"):
        identify(torques, poses)


def test_malformed_input_is_refused():
    with pytest.raises(ValueError, match="finite"):
        identify([[0, 0], [1, 0], [0, 1], [np.nan, 0]], np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"\(m, 2\)"):
        identify([[0, 0], [1, 0], [0, 1]], np.zeros((4, 2)))
