"""The feedback monitor with per-leg springs and a calibration (no bus): each leg's own spring law in
the pressure, stroke and cross-check limits (a rig whose legs differ no longer raises), the cross-check
band floor + relative force + calibrated seal friction, skipped only for un-referenced drives or in
the TARE state; the sensor corrections (driver.corrections) inverting the calibration's sensor laws.
Units: m, N, Pa, rad."""
from __future__ import annotations

import numpy as np
import pytest

from vsm_control.driver.corrections import SensorCorrection
from vsm_control.driver.safety import FeedbackMonitor, Measurement, load_safety_limits
from vsm_control.model import kinematics
from vsm_control.model.calibration import SensorCalibration
from vsm_control.model.params import load_params

from test_driver_safety import _consistent          # forces that agree with each leg's spring model

LEGS = {"spring": {"legs": [{"chamber_a": {"p0": 1.2e5}}, {}, {"chamber_b": {"p0": 0.9e5, "V0": 1.2e-5}}]}}
FRICTION = [0.0, 12.0, 4.0]


@pytest.fixture(scope="module")
def per_leg():
    """Legs with their own springs, and a calibration with seal friction."""
    params = load_params().derive({**LEGS, "calibration": {"seal_friction": FRICTION}})
    assert not params.has_common_spring
    return load_safety_limits(params=params)


def test_each_leg_uses_its_own_spring_law(per_leg):
    mon = FeedbackMonitor(per_leg)                   # today's common-law monitor raised here
    q_a = np.array([0.301, 0.2985, 0.300])
    m = _consistent(per_leg, q_a, (0.02, -0.01))
    assert mon.check(m) is None
    lengths = kinematics.leg_lengths(per_leg.params, (0.02, -0.01))
    model = mon.model_forces(m)
    for i, law in enumerate(per_leg.params.laws):
        assert model[i] == pytest.approx(law.force(lengths[i] - q_a[i]), abs=1e-12)
    assert len({round(f, 6) for f in model}) == 3 and per_leg.params.laws[0] is not per_leg.params.laws[2]
    est = mon.estimate(m)
    for i, law in enumerate(per_leg.params.laws):
        assert est.deflections[i] == pytest.approx(lengths[i] - q_a[i], abs=1e-12)
        assert est.pressures_max[i] == pytest.approx(max(law.pressures(est.deflections[i])), rel=1e-12)
    # the pressure limit per leg (3 bar here): each leg's verdict is its own law's, deflection then pressures
    low = load_safety_limits(params=per_leg.params.derive({"limits": {"max_chamber_pressure": 3.0e5}}))
    verdicts = set()
    for leg in range(3):
        for other in range(3):
            law = low.params.laws[other]
            f = law.force(law.deflection_for_pressure(3.0e5)[1] + 1e-5)     # beyond 3 bar for leg `other`
            m.leg_forces = np.zeros(3)
            m.leg_forces[leg] = f
            own = low.params.laws[leg]
            direct = max(own.pressures(own.deflection(f))) > 3.0e5
            reason = FeedbackMonitor(low).check(m, cross_check=False) or ""
            assert direct == reason.startswith(f"leg {leg + 1} chamber pressure"), (leg, other, reason)
            verdicts.add(direct)
    assert verdicts == {True, False}            # the legs' limits differ: some forces fault one leg only


def test_the_band_is_floor_plus_relative_force_plus_seal_friction(per_leg):
    floor, rel = per_leg.plausibility_tolerance, per_leg.plausibility_relative_tolerance
    assert floor == 10.0 and rel == 0.05
    q_a = np.array([0.296, 0.296, 0.296])           # springs extended: tens of N
    good = _consistent(per_leg, q_a)
    model = np.array(FeedbackMonitor(per_leg).model_forces(good))
    assert np.all(np.abs(model) > 40.0)
    for leg in range(3):
        band = floor + rel * abs(model[leg]) + FRICTION[leg]
        for excess, faults in ((-0.01, False), (0.01, True)):
            mon = FeedbackMonitor(per_leg)
            bad = _consistent(per_leg, q_a)
            bad.leg_forces = good.leg_forces.copy()
            bad.leg_forces[leg] += band + excess
            verdicts = [mon.check(bad) for _ in range(per_leg.plausibility_cycles)]
            assert all(v is None for v in verdicts[:-1])
            assert (verdicts[-1] is not None) == faults, (leg, excess, verdicts[-1])
            if faults:
                assert verdicts[-1].startswith(f"leg {leg + 1} sensors implausible")
                assert f"+-{band:.1f} N" in verdicts[-1]
    # the same mismatch without the calibrated friction of leg 2 (12 N) faults
    plain = load_safety_limits(params=load_params().derive(LEGS))
    mon = FeedbackMonitor(plain)
    bad = _consistent(plain, q_a)
    bad.leg_forces[1] += floor + rel * abs(model[1]) + 6.0
    assert [mon.check(bad) for _ in range(plain.plausibility_cycles)][-1].startswith("leg 2 sensors implausible")


def test_unreferenced_drives_and_the_tare_state_skip_only_what_they_must(per_leg):
    q_a = np.array([0.296, 0.296, 0.296])
    m = _consistent(per_leg, q_a)
    m.leg_forces = np.zeros(3)                      # vented springs / a wrong q_a: model and sensor disagree
    referenced = [False, True, True, True, True]
    mon = FeedbackMonitor(per_leg)
    reasons = [mon.check(m, referenced) for _ in range(per_leg.plausibility_cycles)]
    assert reasons[-1].startswith("leg 2 sensors implausible")      # leg 1 unknown, leg 2 still checked
    tare = FeedbackMonitor(per_leg)
    assert all(tare.check(m, cross_check=False) is None for _ in range(3 * per_leg.plausibility_cycles))
    # an un-referenced drive's position is not checked; a referenced one is
    far = _consistent(per_leg, q_a)
    far.actuator_positions = np.array([0.5, 0.296, 0.296])
    far.leg_forces = np.array([0.0, far.leg_forces[1], far.leg_forces[2]])
    assert FeedbackMonitor(per_leg).check(far, referenced, cross_check=False) is None
    assert "leg 1 actuator position" in FeedbackMonitor(per_leg).check(far)
    # the limits that need no position stay: 500 N from the force sensor alone
    far.leg_forces = np.array([520.0, far.leg_forces[1], far.leg_forces[2]])
    assert "leg 1 force 520.0 N exceeds" in FeedbackMonitor(per_leg).check(far, referenced, cross_check=False)


def test_sensor_corrections_invert_the_calibrations_sensor_laws():
    cal = SensorCalibration(force_offset=[3.0, -3.0, 1.5, -2.0, 0.5], force_gain=[1.01, 0.99, 1.02, 0.98, 1.0],
                            angle_offset=[0.005, -0.004])
    rng = np.random.default_rng(7)
    print("sensor correction seed 7")
    corr = SensorCorrection(cal)
    for _ in range(20):
        true_f, true_x = rng.uniform(-400, 400, 5), rng.uniform(-0.3, 0.3, 2)
        raw_f, raw_x = cal.sensor_forces(true_f), cal.sensor_pose(true_x)
        raw = Measurement(np.full(3, 0.3), raw_f[:3], raw_x, np.full(2, 0.28), raw_f[3:])
        out = corr.apply(raw)
        assert np.allclose(out.leg_forces, true_f[:3], atol=1e-12)
        assert np.allclose(out.load_forces, true_f[3:], atol=1e-12)
        assert np.allclose(out.pose, true_x, atol=1e-15)
        assert np.allclose(out.leg_forces, cal.correct_forces(raw_f)[:3], atol=1e-12)
        assert out.actuator_positions is raw.actuator_positions and out.load_positions is raw.load_positions
    ideal = SensorCorrection(SensorCalibration())
    assert ideal.identity and ideal.apply(raw) is raw
