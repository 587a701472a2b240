"""Judging a rig model against a reference (vsm_control.calibration.evaluation): a model against
itself is exact, a known error shows with its size, a configuration outside the model's chamber
range counts as a failure, the demo's gait plan keeps the thesis's targets where the rig reaches
them and lowers them into reach on a softer rig, and the gait check of a model on itself realises
the commanded stiffness."""
import numpy as np
import pytest

from vsm_control.calibration import evaluation as ev
from vsm_control.model import gait
from vsm_control.model.params import load_params

PHASES = ("predefined_stiffness", "energy_optimal")


@pytest.fixture(scope="module")
def nominal():
    return load_params()


@pytest.fixture(scope="module")
def soft(nominal):
    """Every chamber with 12 % dead volume: a softer spring than the nominal's."""
    v0 = 1.12 * nominal.springs[0].area * nominal.springs[0].d0
    return nominal.derive({"spring": {"chamber_a": {"V0": v0}, "chamber_b": {"V0": v0}}})


def test_a_model_against_itself_is_exact_and_a_gain_error_shows(nominal):
    configs = ev.held_out_configurations(nominal, np.random.default_rng(1), 40, 300.0)
    same = ev.compare(nominal, nominal, configs)
    assert np.max(np.abs(same.force_error)) < 1e-9 and np.max(same.k_relative_error) < 1e-12
    assert same.force_within(0.0, 1e-9).all()
    assert np.max(np.abs(same.force_reference)) > 200.0          # the configurations span the range
    # p0 3 % high in every chamber: every force and K 3 % high (eq. 3.16 is linear in p0)
    high = nominal.derive({"spring": {"chamber_a": {"p0": 1.03 * nominal.springs[0].p0_a},
                                      "chamber_b": {"p0": 1.03 * nominal.springs[0].p0_b}}})
    off = ev.compare(high, nominal, configs)
    np.testing.assert_allclose(off.force_model, 1.03 * off.force_reference, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(off.k_relative_error, 0.03, rtol=1e-6)
    assert not off.force_within(0.02, 1.0).all()


def test_the_angle_calibration_moves_the_pose_the_model_sees(nominal):
    configs = ev.held_out_configurations(nominal, np.random.default_rng(2), 5, 100.0)
    # the reference's sensor reads 5 mrad high; a model that knows it sees the true pose
    knows = nominal.derive({"calibration": {"angle_offset": [0.005, 0.0]}})
    assert np.max(np.abs(ev.compare(knows, nominal, configs, (0.005, 0.0)).force_error)) < 1e-9
    assert np.max(np.abs(ev.compare(nominal, nominal, configs, (0.005, 0.0)).force_error)) > 1.0


def test_a_configuration_the_model_cannot_represent_is_a_failure(nominal):
    configs = ev.held_out_configurations(nominal, np.random.default_rng(3), 3, 100.0)
    shifted = nominal.derive({"geometry": {"u": (nominal.u + [0.0, 0.0, -0.02]).tolist()}})   # 20 mm longer legs
    cmp = ev.compare(shifted, nominal, configs)
    assert cmp.summary()["undefined_in_model"] == 3
    assert np.all(np.isinf(cmp.force_error)) and cmp.force_excess == np.inf
    assert not cmp.force_within(0.02, 1.0).any()


def test_gait_plan_keeps_reachable_targets_and_lowers_unreachable_ones(nominal, soft):
    profile = gait.load_stance_profile()
    plan = ev.gait_plan(nominal, profile, PHASES, 0.9)
    assert plan.targets["predefined_stiffness"] == {"pitch_stiffness": 800.0, "roll_stiffness": 900.0}
    assert plan.targets["energy_optimal"] == {}
    soft_plan = ev.gait_plan(soft, profile, PHASES, 0.9)
    lowered = soft_plan.targets["predefined_stiffness"]
    limits = ev.planning_limits(soft)
    reach = ev.reachable_targets(soft, profile, {"objective": "weighted_fit", "pitch_stiffness": 1e4,
                                                 "roll_stiffness": 1e4}, limits, 1.0)
    # 1e4 is out of reach: capped at exactly the smallest reachable maximum over the stance (margin 1)
    assert lowered["roll_stiffness"] < 900.0 and lowered["pitch_stiffness"] < 800.0
    np.testing.assert_allclose([lowered["pitch_stiffness"], lowered["roll_stiffness"]],
                               [0.9 * reach["pitch_stiffness"], 0.9 * reach["roll_stiffness"]], rtol=1e-9)
    assert 0.0 < soft_plan.scale <= plan.scale


def test_gait_check_of_a_model_on_itself_realises_the_commanded_stiffness(nominal, soft):
    plan = ev.gait_plan(nominal, gait.load_stance_profile(), PHASES, 0.9)
    for phase in PHASES:
        check = ev.gait_check(nominal, nominal, phase, plan.scale, targets=plan.targets[phase], n_points=11)
        assert np.max(check.diagonal_relative_rms) < 1e-6
        np.testing.assert_allclose(check.pose_realised, check.pose_commanded, atol=1e-8)
    # the nominal model on a softer rig: the realised stiffness is off by far more than 3 %
    off = ev.gait_check(nominal, soft, "predefined_stiffness", plan.scale,
                        targets=plan.targets["predefined_stiffness"], n_points=11)
    assert np.max(off.diagonal_relative_rms) > 0.03
