"""vsm_control.estimation on synthetic data f = f_0 - K (x - x_0) + noise (seeded): the RLS recovers
K within its stated standard deviation, restarts when the actuator lengths move, and rejects bad
configuration."""
from __future__ import annotations

import numpy as np
import pytest

from vsm_control.estimation import EstimatorConfig, StiffnessEstimator

SEED = 4711


def test_rls_recovers_a_known_stiffness_within_its_stated_uncertainty():
    rng = np.random.default_rng(SEED)
    print(f"seed {SEED}")
    k = np.array([[700.0, -30.0], [-30.0, 820.0]])      # [Nm/rad]
    f0, x0, q = np.array([1.5, -0.5]), np.array([0.1, -0.05]), np.array([0.3, 0.31, 0.29])
    est = StiffnessEstimator(EstimatorConfig(forgetting=1.0, average_samples=1))
    zs = []
    for _ in range(2000):
        x = x0 + rng.normal(0.0, 2e-3, 2)
        est.update(x, f0 - k @ (x - x0) + rng.normal(0.0, 0.2, 2), q)
    e = est.estimate()
    zs = (e.stiffness - k) / e.std
    # least squares std: sigma / (sqrt(N) * std(x)) = 0.2 / (sqrt(2000) * 2e-3) = 2.24 Nm/rad
    assert np.allclose(e.std, 2.24, rtol=0.1)
    assert np.all(np.abs(zs) < 3.5) and e.valid
    assert e.excitation == pytest.approx(2e-3 * np.sqrt(2), rel=0.1)


def test_moving_actuators_start_a_new_estimate():
    est = StiffnessEstimator(EstimatorConfig(average_samples=1, actuator_tolerance=1e-4))
    q = np.array([0.3, 0.3, 0.3])
    for i in range(50):
        est.update([0.001 * (i % 3), 0.0], [0.0, 0.0], q)
    assert est.samples == 50
    est.update([0.0, 0.0], [0.0, 0.0], q + [2e-4, 0.0, 0.0])
    assert est.samples == 1
    assert est.estimate().samples == 1 and not est.estimate().valid


@pytest.mark.parametrize("change", [{"forgetting": 0.2}, {"actuator_tolerance": 0.0}, {"min_samples": 1},
                                    {"average_samples": 0}])
def test_bad_configuration_is_refused(change):
    with pytest.raises(ValueError):
        StiffnessEstimator(EstimatorConfig(**change))
