"""Safety limits without a bus: command validation (reject with reason, never clip), rate
limiting, and the feedback monitor (500 N, 10 bar via the spring model, strokes, work range,
sensor cross-check). Units: m, N, Pa, rad."""
from __future__ import annotations

import math

import numpy as np
import pytest

from vsm_control.driver.safety import (CommandRejected, FeedbackMonitor, Measurement, load_safety_limits,
                                       step_toward, validate_actuator_command, validate_load_command)
from vsm_control.model import kinematics
from vsm_control.model.spring import chamber_pressures, spring_deflection


@pytest.fixture(scope="module")
def limits():
    return load_safety_limits()


def _consistent(limits, q_a, pose=(0.0, 0.0)) -> Measurement:
    """A measurement whose forces agree with each leg's spring model at this pose and q_a (eq. 3.4/3.16)."""
    lengths = kinematics.leg_lengths(limits.params, pose)
    forces = [law.force(q) for law, q in zip(limits.params.laws, lengths - np.asarray(q_a))]
    lu = kinematics.load_unit_leg_lengths(limits.params.load_unit, pose)
    return Measurement(np.asarray(q_a, float), np.asarray(forces), np.asarray(pose, float), lu, np.zeros(2))


def test_limits_come_from_rig_yaml_and_driver_yaml(limits):
    assert limits.max_leg_force == 500.0
    assert limits.max_chamber_pressure == 1.0e6
    assert np.allclose(limits.actuator_min, 0.85 * 0.3) and np.allclose(limits.actuator_max, 1.25 * 0.3)
    assert limits.vsm_velocity_limit == 0.05 and limits.watchdog_timeout == 0.1


def test_actuator_command_validation(limits):
    targets, v = validate_actuator_command(limits, [0.3, 0.31, 0.29], 0.0)
    assert v == limits.vsm_velocity_limit and targets.tolist() == [0.3, 0.31, 0.29]
    assert validate_actuator_command(limits, [0.3] * 3, math.nan)[1] == limits.vsm_velocity_limit
    assert validate_actuator_command(limits, [0.3] * 3, 0.01)[1] == 0.01
    for bad, reason in [([0.3] * 4, "expected 3"), ([0.3, 0.3, math.inf], "non-finite"), ("abc", "not numeric"),
                        ([0.3, 0.3, 0.2549], r"\[2\] = 0.254900 m outside")]:
        with pytest.raises(CommandRejected, match=reason):
            validate_actuator_command(limits, bad)
    for v in (-0.01, 0.06, math.inf):
        with pytest.raises(CommandRejected, match="velocity_limit"):
            validate_actuator_command(limits, [0.3] * 3, v)


def test_load_command_validation_and_torque_mapping(limits):
    assert validate_load_command(limits, 0).mode == "hold"
    target = validate_load_command(limits, 1, torque=[5.0, -2.0], pose=[0.05, 0.02])
    assert target.mode == "force"
    # f = J_luᵀ τ reproduces the torque (thesis eq. 3.12 for the load unit).
    jac = kinematics.load_unit_jacobian(limits.params.load_unit, [0.05, 0.02])
    assert np.allclose(jac.T @ target.values, [5.0, -2.0], atol=1e-9)
    with pytest.raises(CommandRejected, match="beyond the 500 N limit"):
        validate_load_command(limits, 1, torque=[200.0, 0.0], pose=[0.0, 0.0])
    with pytest.raises(CommandRejected, match="needs a measured pose"):
        validate_load_command(limits, 1, torque=[1.0, 0.0], pose=None)
    with pytest.raises(CommandRejected, match="unknown"):
        validate_load_command(limits, 7)


def test_rate_limiting_moves_at_most_one_step():
    assert step_toward(0.3, 0.31, 1e-4) == pytest.approx(0.3001, abs=1e-15)
    assert step_toward(0.3, 0.299, 1e-4) == pytest.approx(0.2999, abs=1e-15)
    assert step_toward(0.3, 0.30005, 1e-4) == 0.30005            # the last step lands on the target


def test_consistent_measurement_passes_and_estimates_match_the_spring_model(limits):
    mon = FeedbackMonitor(limits)
    q_a = np.array([0.302, 0.297, 0.3005])
    m = _consistent(limits, q_a, pose=(0.0, 0.0))
    assert mon.check(m) is None
    est = mon.estimate(m)
    springs = limits.params.springs
    assert np.allclose(est.deflections, [spring_deflection(s, f) for s, f in zip(springs, m.leg_forces)], atol=1e-12)
    p_a, p_b = np.array([chamber_pressures(s, q) for s, q in zip(springs, est.deflections)]).T
    assert np.allclose(est.pressures_max, np.maximum(p_a, p_b), rtol=1e-12)
    assert np.allclose(est.model_forces, m.leg_forces, atol=1e-6)


def test_force_limit(limits):
    m = _consistent(limits, [0.3, 0.3, 0.3])
    m.leg_forces = np.array([0.0, -500.5, 0.0])
    assert FeedbackMonitor(limits).check(m) == "leg 2 force -500.5 N exceeds the 500 N limit"
    # Just below the limit, with positions consistent with that force: accepted.
    q_f = spring_deflection(limits.params.springs[1], 499.9)
    below = _consistent(limits, [0.3, 0.3 - q_f, 0.3])
    assert below.leg_forces[1] == pytest.approx(499.9)
    assert FeedbackMonitor(limits).check(below) is None


def test_pressure_limit_uses_the_spring_model(limits):
    low = load_safety_limits(params=limits.params.derive({"limits": {"max_chamber_pressure": 3.0e5}}))
    law = low.params.laws[0]
    q = law.deflection_for_pressure(3.0e5)[1] + 1e-4                 # chamber b just above 3 bar
    m = _consistent(low, [0.3, 0.3, 0.3])
    m.leg_forces = np.array([law.force(q), 0.0, 0.0])
    reason = FeedbackMonitor(low).check(m)
    assert reason.startswith("leg 1 chamber pressure 3.0") and "exceeds 3.0 bar" in reason


def test_pressure_check_is_exact_at_the_limit(limits):
    """The cycle compares forces with the precomputed force interval of the pressure limit: the
    verdict must equal the direct one (deflection, then pressures) on both sides of the bound."""
    low = load_safety_limits(params=limits.params.derive({"limits": {"max_chamber_pressure": 5.0e5}}))
    law = low.params.laws[2]
    for q_bound in law.deflection_for_pressure(5.0e5):
        for dq in (-1e-7, 1e-7):
            f = law.force(q_bound + dq)
            m = _consistent(low, [0.3, 0.3, 0.3])
            m.leg_forces = np.array([0.0, 0.0, f])
            direct = max(law.pressures(law.deflection(f))) > 5.0e5
            reason = FeedbackMonitor(low).check(m) or ""
            assert direct == reason.startswith("leg 3 chamber pressure"), (q_bound, dq, reason)


def test_position_and_pose_ranges(limits):
    m = _consistent(limits, [0.3, 0.3, 0.3])
    m.actuator_positions = np.array([0.3, 0.3, limits.actuator_max[2] + limits.vsm_position_margin + 1e-4])
    m.leg_forces = np.zeros(3)
    assert "leg 3 actuator position" in FeedbackMonitor(limits).check(m)
    m = _consistent(limits, [0.3, 0.3, 0.3])
    m.pose = np.array([0.0, limits.roll_range[1] + limits.pose_margin + 0.01])
    assert FeedbackMonitor(limits).check(m).startswith("measured roll")
    m = _consistent(limits, [0.3, 0.3, 0.3])
    m.leg_forces = np.array([0.0, math.nan, 0.0])
    assert FeedbackMonitor(limits).check(m).startswith("non-finite leg force")


def test_plausibility_needs_consecutive_mismatches(limits):
    mon = FeedbackMonitor(limits)
    good = _consistent(limits, [0.303, 0.3, 0.3])
    bad = _consistent(limits, [0.303, 0.3, 0.3])
    bad.leg_forces = good.leg_forces + np.array([limits.plausibility_tolerance * 1.5, 0.0, 0.0])
    for _ in range(limits.plausibility_cycles - 1):
        assert mon.check(bad) is None
    assert mon.check(good) is None                                   # one good reading resets the count
    for _ in range(limits.plausibility_cycles - 1):
        assert mon.check(bad) is None
    assert mon.check(bad).startswith("leg 1 sensors implausible")
