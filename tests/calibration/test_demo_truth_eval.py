"""The demo's truth evaluation (`./vsm demo --truth T`): the true configuration behind a RigState
(angle offset, encoder offsets of drives not yet homed, a driver that corrects the pose with the rig
file's calibration) and the report's rms error of the true K against the commanded K."""
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from vsm_bringup.demo import report, truth_eval
from vsm_control.model import kinematics
from vsm_control.model.params import load_params
from vsm_control.model.stiffness import stiffness

TRUTH = Path(__file__).resolve().parents[2] / "ros2_ws/src/vsm_sim/config/truth_moderate.yaml"


@pytest.fixture(scope="module")
def evaluator():
    params = load_params().derive({"calibration": {"angle_offset": [0.004, -0.006]}})
    return truth_eval.TruthStiffness(TRUTH, params)


def test_true_configuration_of_a_rig_state(evaluator):
    """RigState carries the pose corrected by the rig file's calibration (the driver applies it):
    the evaluation puts the raw reading back, then removes the truth's own sensor offset."""
    imp = evaluator.truth.imperfections
    raw_pose = np.array([0.1 + imp.angle_offset[0], -0.05 + imp.angle_offset[1]])
    corrected = raw_pose - np.array(evaluator.params.calibration.angle_offset)
    counter = np.array([0.30, 0.301, 0.299])
    pose, q_a = evaluator.configuration(corrected, counter, [False] * 5)
    np.testing.assert_allclose(pose, [0.1, -0.05], atol=1e-15)
    np.testing.assert_allclose(q_a, counter - np.array(imp.encoder_offset[:3]), atol=1e-15)
    _, q_a = evaluator.configuration(corrected, counter, [True, False, True, True, True])
    np.testing.assert_allclose(q_a, counter - [0.0, imp.encoder_offset[1], 0.0], atol=1e-15)


def test_row_is_the_truths_stiffness_at_that_configuration(evaluator):
    truth = evaluator.truth
    pose_true = np.array([0.12, 0.03])
    q_f = np.array([0.002, -0.001, 0.0015])
    q_true = kinematics.leg_lengths(truth.params, pose_true) - q_f
    imp = truth.imperfections
    cal = evaluator.params.calibration.angle_offset        # RigState's pose: corrected by the rig file
    rs = SimpleNamespace(pitch=pose_true[0] + imp.angle_offset[0] - cal[0],
                         roll=pose_true[1] + imp.angle_offset[1] - cal[1],
                         actuator_positions=q_true + np.array(imp.encoder_offset[:3]), homed=[False] * 5)
    k = stiffness(truth.params, pose_true, q_true).matrix
    row = evaluator.row(rs)
    assert row["true_k_pitch"] == pytest.approx(k[0, 0], rel=1e-12)
    assert row["true_k_roll"] == pytest.approx(k[1, 1], rel=1e-12)
    assert row["true_k_offdiag"] == pytest.approx(k[0, 1], rel=1e-12)
    rs.actuator_positions = rs.actuator_positions - 0.05      # a piston beyond its chamber: no row, no error
    assert evaluator.row(rs) == {}


def test_report_summarises_the_true_stiffness_error():
    """rms over all samples and over the settled ones (actuators within SETTLED_TOL of the solution)."""
    errors, gaps = (0.01, -0.02, 0.03, 0.5), (0.0, 1e-4, 0.0, 3e-3)      # the last: the command still ramping
    rows = [{"measured_pitch": 0.0, "setpoint_pitch": 0.0, "measured_roll": 0.0, "setpoint_roll": 0.0,
             "solution_k_pitch": 800.0, "solution_k_roll": 900.0, "true_k_pitch": 800.0 * (1 + e),
             "true_k_roll": 900.0 * (1 - e), "measured_leg_force_1": 10.0, "target_pitch_stiffness": 800.0,
             "target_roll_stiffness": 900.0, **{f"solution_q_a_{i}": 0.3 for i in (1, 2, 3)},
             **{f"measured_q_a_{i}": 0.3 + gap for i in (1, 2, 3)}} for e, gap in zip(errors, gaps)]
    summary = report.phase_summary(rows)
    every = float(np.sqrt(np.mean(np.square(errors))))
    expected = float(np.sqrt(np.mean(np.square(errors[:3]))))
    assert summary["k_pitch_true_vs_solution_rel_error_rms"] == pytest.approx(every, rel=1e-12)
    assert summary["k_pitch_true_vs_solution_rel_error_rms_settled"] == pytest.approx(expected, rel=1e-12)
    assert summary["k_roll_true_vs_solution_rel_error_rms_settled"] == pytest.approx(expected, rel=1e-12)
    assert summary["settled_fraction"] == pytest.approx(0.75)
    rows = rows[:3]
    summary = report.phase_summary(rows)
    table = report.summary_table({"predefined_stiffness": summary}, 0.04, 63.0)
    assert "true k_p" in table and f"{100 * expected:9.2f}" in table
    assert "true k_p" not in report.summary_table({"p": report.phase_summary([{k: v for k, v in rows[0].items()
                                                                           if not k.startswith("true")}])}, 0.04, 63.0)
