"""Sensor models of vsm_sim.sensors: noise statistics with a seeded RNG, offset, quantization,
saturation, reproducibility, and clear errors on bad configuration or input."""
from __future__ import annotations

import math

import numpy as np
import pytest

from vsm_sim.physics import DynamicRig
from vsm_sim.sim_config import load_sim_config
from vsm_sim.sensors import SENSOR_CHANNELS, RigSensors, SensorSpec

N = 20000


def _cfg(**group_overrides):
    cfg = load_sim_config()["sensors"]
    cfg = {k: (dict(v) if isinstance(v, dict) else v) for k, v in cfg.items()}
    for group, values in group_overrides.items():
        cfg[group].update(values)
    return cfg


def test_noise_mean_and_std_match_config():
    """Force channel, noise_std 0.5 N, offset (1, -2, 0) N, quantum 0.1 N: over N = 20000 samples
    the mean must equal true + offset within 4 sigma/sqrt(N) (+ the quantization's zero-mean
    rounding), and the std must be sqrt(sigma^2 + q^2/12) within 3 % (the std of a sample std is
    sigma/sqrt(2N) = 0.5 %, so 3 % is 6 of those)."""
    sigma, q = 0.5, 0.1
    sensors = RigSensors(_cfg(leg_force={"noise_std": sigma, "offset": [1.0, -2.0, 0.0], "quantum": q}), seed=7)
    true = np.array([100.0, -50.0, 3.3])
    samples = np.array([sensors.leg_forces(true) for _ in range(N)])
    tol = 4 * sigma / math.sqrt(N)
    assert np.all(np.abs(samples.mean(axis=0) - (true + [1.0, -2.0, 0.0])) < tol)
    expected_std = math.sqrt(sigma ** 2 + q ** 2 / 12.0)
    assert np.all(np.abs(samples.std(axis=0) / expected_std - 1.0) < 0.03)


def test_quantization_and_range():
    """Readings are integer multiples of the quantum (to 1e-9 of it) and saturate to the range."""
    q = 1.9175e-4
    sensors = RigSensors(_cfg(angle={"noise_std": 1e-3, "quantum": q, "range": [-0.05, 0.05]}), seed=1)
    readings = np.array([sensors.pose([0.01, -0.2]) for _ in range(500)])
    steps = readings[:, 0] / q
    assert np.all(np.abs(steps - np.round(steps)) < 1e-9)
    assert np.all(readings[:, 1] == -0.05)          # -0.2 rad saturates at the range end
    assert len(np.unique(readings[:, 0])) > 5       # noise of 5 quanta shows several levels


def test_noise_free_channel_is_pure_quantizer():
    """Encoders (noise 0, quantum 1.2207e-6 m): reading = round(true/q) q exactly, every call."""
    sensors = RigSensors(_cfg(), seed=3)
    q = sensors.channels["vsm_drive_position"].spec.quantum
    true = np.array([0.3000004, 0.2999996, 0.31])
    first = sensors.actuator_positions(true)
    assert np.array_equal(first, np.round(true / q) * q)
    assert np.array_equal(sensors.actuator_positions(true), first)


def test_seed_reproduces_and_differs():
    a = RigSensors(_cfg(), seed=42)
    b = RigSensors(_cfg(), seed=42)
    c = RigSensors(_cfg(), seed=43)
    true = np.array([10.0, 20.0, 30.0])
    ra = [a.leg_forces(true) for _ in range(5)]
    rb = [b.leg_forces(true) for _ in range(5)]
    rc = [c.leg_forces(true) for _ in range(5)]
    assert all(np.array_equal(x, y) for x, y in zip(ra, rb))
    assert not all(np.array_equal(x, y) for x, y in zip(ra, rc))


def test_config_seed_is_used_by_default():
    cfg = _cfg()
    assert RigSensors(cfg).seed == int(cfg["seed"])


def test_read_samples_every_sensor_of_a_rig():
    rig = DynamicRig()
    readings = RigSensors.from_file().read(rig)
    assert readings.leg_forces.shape == (3,) and readings.load_unit_forces.shape == (2,)
    assert readings.pose.shape == (2,) and readings.actuator_positions.shape == (3,)
    assert readings.load_unit_positions.shape == (2,)
    # home pose, springs unloaded: readings within 5 noise std of zero / the true lengths
    assert np.all(np.abs(readings.leg_forces) < 5 * 0.5 + 0.1)
    assert np.allclose(readings.actuator_positions, rig.actuator_positions, atol=1e-6)


@pytest.mark.parametrize("field,value", [("noise_std", -1.0), ("quantum", float("nan")), ("range", [1.0, -1.0]),
                                         ("offset", [0.0, float("inf"), 0.0])])
def test_bad_config_is_rejected_with_field_name(field, value):
    with pytest.raises(ValueError, match=field if field != "offset" else "offset"):
        SensorSpec.from_mapping("leg_force", 3, {**_cfg()["leg_force"], field: value})


def test_bad_input_is_rejected():
    sensors = RigSensors(_cfg(), seed=0)
    with pytest.raises(ValueError, match="not finite"):
        sensors.leg_forces([1.0, float("nan"), 0.0])
    with pytest.raises(ValueError, match="shape"):
        sensors.pose([0.0, 0.0, 0.0])


def test_every_group_configured():
    cfg = load_sim_config()["sensors"]
    assert set(SENSOR_CHANNELS) <= set(cfg)


def test_single_channel_measure_has_the_same_statistics():
    """measure(group, index, value): the per-channel path (for SimRig's sensor_model hook) has the
    configured offset and noise (mean within 4 sigma/sqrt(N), std within 3 %) and quantum."""
    sensors = RigSensors(_cfg(load_unit_force={"noise_std": 0.5, "offset": [0.0, 2.0], "quantum": 0.1}), seed=11)
    samples = np.array([sensors.measure("load_unit_force", 1, 40.0) for _ in range(N)])
    assert abs(samples.mean() - 42.0) < 4 * 0.5 / math.sqrt(N)
    assert abs(samples.std() / math.sqrt(0.25 + 0.01 / 12) - 1.0) < 0.03
    assert np.all(np.abs(samples / 0.1 - np.round(samples / 0.1)) < 1e-9)
    with pytest.raises(ValueError, match="index"):
        sensors.measure("load_unit_force", 2, 0.0)
    with pytest.raises(ValueError, match="unknown sensor group"):
        sensors.measure("torque", 0, 0.0)
