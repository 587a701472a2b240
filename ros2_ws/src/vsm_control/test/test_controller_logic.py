"""The controller's logic (no ROS) in closed loop with the quasi-static rig model.

The "rig" here is the model's forward problem: for the commanded actuator lengths q_a and the true
external load f_true it returns the equilibrium pose and leg forces, as a slow real rig would.
Tolerances: pose within 1e-5 rad after convergence (the quasi-static solves are exact to ~1e-10);
the linear compliance prediction within 5 % for a load 1 % of the rig's torque range.
"""
import math

import numpy as np
import pytest

from vsm_control.controller.logic import (
    MODE_COMPLIANT, MODE_HOLD_POSE, STATUS_INVALID_SETPOINT, STATUS_NO_RIG_STATE, STATUS_OK, STATUS_RIG_FAULT,
    STATUS_SOLVER_FAILED, STATUS_UNREACHABLE, ControllerConfig, RigMeasurement, Setpoint, StiffnessController,
)
from vsm_control.model import quasistatic
from vsm_control.model.params import load_params

DT = 0.01  # [s] control step


@pytest.fixture(scope="module")
def params():
    return load_params()


def rig_measurement(params, q_a, f_true, stamp, x0=None, enabled=True, faulted=False):
    fwd = quasistatic.solve_forward(params, q_a, f_true, x0=x0)
    assert fwd.success, fwd.reason
    return fwd, RigMeasurement(stamp=stamp, pose=fwd.pose.copy(), leg_forces=fwd.leg_forces.copy(),
                               actuator_positions=np.asarray(q_a, float).copy(), enabled=enabled,
                               faulted=faulted, fault_reason="EMCY" if faulted else "")


def run_loop(params, ctrl, q_a0, f_true, steps):
    """Step controller and quasi-static rig together; returns the last forward result."""
    q_a, now = np.asarray(q_a0, float), 0.0
    fwd, meas = rig_measurement(params, q_a, f_true, now)
    ctrl.update_rig(meas)
    for _ in range(steps):
        now += DT
        result = ctrl.step(now)
        if result.command is not None:
            q_a = result.command
        fwd, meas = rig_measurement(params, q_a, f_true, now, x0=fwd.pose)
        ctrl.update_rig(meas)
    return fwd, result


def neutral_q_a(params):
    sol = quasistatic.solve_inverse(params, (0.0, 0.0), (0.0, 0.0), objective="min_energy")
    assert sol.success
    return sol.actuator_lengths


def test_invalid_setpoints_are_rejected_with_reasons(params):
    ctrl = StiffnessController(params, ControllerConfig())
    status, reason = ctrl.set_setpoint(Setpoint(math.nan, 0.0))
    assert status == STATUS_INVALID_SETPOINT and "non-finite" in reason
    status, reason = ctrl.set_setpoint(Setpoint(params.limits.pitch_range[1] + 0.01, 0.0))
    assert status == STATUS_INVALID_SETPOINT and "work range" in reason
    status, reason = ctrl.set_setpoint(Setpoint(0.0, 0.0, pitch_stiffness=-5.0))
    assert status == STATUS_INVALID_SETPOINT and "positive" in reason
    status, reason = ctrl.set_setpoint(Setpoint(0.05, 0.0, pitch_stiffness=1.0e7))
    assert status == STATUS_UNREACHABLE and "unreachable" in reason
    assert ctrl.setpoint is None
    assert ctrl.step(0.0).command is None


def test_rejected_setpoint_keeps_the_last_valid_one(params):
    ctrl = StiffnessController(params, ControllerConfig())
    good = Setpoint(0.05, 0.02, pitch_stiffness=600.0)
    assert ctrl.set_setpoint(good)[0] == STATUS_OK
    assert ctrl.set_setpoint(Setpoint(0.05, math.nan))[0] == STATUS_INVALID_SETPOINT
    assert ctrl.setpoint == good


def test_command_ramp_respects_the_actuator_speed(params):
    cfg = ControllerConfig(max_pose_rate=10.0, max_actuator_speed=0.01)
    ctrl = StiffnessController(params, cfg)
    q_a0 = neutral_q_a(params)
    _, meas = rig_measurement(params, q_a0, (0.0, 0.0), 0.0)
    ctrl.update_rig(meas)
    assert ctrl.set_setpoint(Setpoint(0.2, 0.0))[0] == STATUS_OK
    previous, now = q_a0, 0.0
    ctrl.step(now)
    for _ in range(50):
        now += DT
        ctrl.update_rig(RigMeasurement(now, meas.pose, meas.leg_forces, meas.actuator_positions, True, False))
        result = ctrl.step(now)
        step = np.linalg.norm(result.command - previous)
        assert step <= cfg.max_actuator_speed * DT * (1 + 1e-9)
        previous = result.command
    assert np.linalg.norm(previous - q_a0) == pytest.approx(50 * cfg.max_actuator_speed * DT, rel=1e-6)


@pytest.mark.parametrize("pose", [(0.15, 0.0), (0.0, 0.08), (-0.1, -0.05)])
def test_compliant_mode_reaches_the_pose_and_the_stiffness(params, pose):
    ctrl = StiffnessController(params, ControllerConfig(max_pose_rate=1.0, max_actuator_speed=0.05))
    assert ctrl.set_setpoint(Setpoint(*pose, pitch_stiffness=500.0))[0] == STATUS_OK
    fwd, result = run_loop(params, ctrl, neutral_q_a(params), (0.0, 0.0), 200)
    assert result.status == STATUS_OK
    np.testing.assert_allclose(fwd.pose, pose, atol=1e-5)
    assert fwd.stiffness_matrix[0, 0] == pytest.approx(500.0, rel=1e-4)


def test_hold_pose_returns_to_the_setpoint_under_load(params):
    f_true = np.array([3.0, -1.0])  # [Nm] unknown to the controller
    pose = (0.05, 0.02)
    ctrl = StiffnessController(params, ControllerConfig(max_pose_rate=1.0, max_actuator_speed=0.05,
                                                        load_filter_gain=0.3))
    assert ctrl.set_setpoint(Setpoint(*pose, pitch_stiffness=400.0, mode=MODE_HOLD_POSE))[0] == STATUS_OK
    fwd, result = run_loop(params, ctrl, neutral_q_a(params), f_true, 300)
    assert result.status == STATUS_OK
    np.testing.assert_allclose(fwd.pose, pose, atol=1e-5)
    np.testing.assert_allclose(result.external_torque, f_true, atol=1e-4)


def test_compliant_mode_deflects_by_the_compliance(params):
    """An unmodelled load change df moves the pose by dx = -K^-1 df (K = -df/dx at fixed q_a)."""
    pose = np.array([0.05, 0.0])
    ctrl = StiffnessController(params, ControllerConfig(max_pose_rate=1.0, max_actuator_speed=0.05))
    assert ctrl.set_setpoint(Setpoint(*pose, pitch_stiffness=300.0, roll_stiffness=300.0,
                                      mode=MODE_COMPLIANT))[0] == STATUS_OK
    fwd0, result = run_loop(params, ctrl, neutral_q_a(params), (0.0, 0.0), 200)
    np.testing.assert_allclose(fwd0.pose, pose, atol=1e-5)
    stiffness = result.solution.stiffness_matrix
    df = np.array([0.2, -0.1])
    loaded = quasistatic.solve_forward(params, result.command, df, x0=fwd0.pose)
    predicted = -np.linalg.solve(stiffness, df)
    np.testing.assert_allclose(loaded.pose - fwd0.pose, predicted, rtol=0.05, atol=1e-6)


def test_stale_rig_state_sends_nothing(params):
    ctrl = StiffnessController(params, ControllerConfig(rig_state_timeout=0.5))
    _, meas = rig_measurement(params, neutral_q_a(params), (0.0, 0.0), 0.0)
    ctrl.update_rig(meas)
    assert ctrl.set_setpoint(Setpoint(0.05, 0.0))[0] == STATUS_OK
    assert ctrl.step(0.1).command is not None
    result = ctrl.step(0.7)
    assert result.status == STATUS_NO_RIG_STATE and result.command is None


def test_fault_then_recovery_restarts_from_the_measured_positions(params):
    ctrl = StiffnessController(params, ControllerConfig(max_pose_rate=1.0, max_actuator_speed=0.01))
    q_a0 = neutral_q_a(params)
    _, meas = rig_measurement(params, q_a0, (0.0, 0.0), 0.0)
    ctrl.update_rig(meas)
    assert ctrl.set_setpoint(Setpoint(0.1, 0.0))[0] == STATUS_OK
    for k in range(1, 20):
        ctrl.step(k * DT)
    _, faulted = rig_measurement(params, q_a0, (0.0, 0.0), 0.2, faulted=True, enabled=False)
    ctrl.update_rig(faulted)
    result = ctrl.step(0.21)
    assert result.status == STATUS_RIG_FAULT and result.command is None
    # The rig was moved while faulted (e.g. by hand); after recovery the ramp starts there.
    moved = q_a0 + np.array([0.002, -0.001, 0.0])
    _, back = rig_measurement(params, moved, (0.0, 0.0), 0.3)
    ctrl.update_rig(back)
    result = ctrl.step(0.31)
    assert result.status == STATUS_OK
    assert np.linalg.norm(result.command - moved) <= 0.01 * 0.1 * (1 + 1e-9)  # speed * dt


def test_a_load_the_model_cannot_evaluate_is_a_clear_error(params):
    """A torque of 1e308 Nm overflows the weighted fit's objective (NaN everywhere): the solver says
    so (ArithmeticError), it does not fail on an empty sequence; the controller rejects the setpoint."""
    with pytest.raises(ArithmeticError, match="finite objective"):
        quasistatic.solve_inverse(params, (0.2, 0.1), (1e308, 0.0), objective="weighted_fit",
                                  pitch_stiffness=500.0, roll_stiffness=500.0)
    ctrl = StiffnessController(params, ControllerConfig())
    status, reason = ctrl.set_setpoint(Setpoint(0.2, 0.1, pitch_stiffness=500.0, roll_stiffness=500.0,
                                                feedforward_torque=(1e308, 0.0)))
    assert status == STATUS_INVALID_SETPOINT and "finite objective" in reason and ctrl.setpoint is None


def test_a_solver_error_during_a_step_holds_the_last_command(params):
    """The 2026-12 fuzz ended the controller process: a solve at a ramp pose raised out of step().
    Now the step holds the last command and reports STATUS_SOLVER_FAILED; the next good solve goes on.
    (The error is injected by replacing the solve: which inputs overflow depends on the solver.)"""
    ctrl = StiffnessController(params, ControllerConfig())
    q0 = neutral_q_a(params)
    assert ctrl.set_setpoint(Setpoint(0.05, 0.02, pitch_stiffness=600.0))[0] == STATUS_OK
    fwd, result = run_loop(params, ctrl, q0, (0.0, 0.0), 50)
    last = result.command.copy()
    solve = ctrl.solve

    def broken(*args, **kwargs):
        raise ArithmeticError("injected overflow")
    ctrl.solve = broken
    failed = ctrl.step(50 * DT + DT)                # the rig state of run_loop is fresh
    assert failed.status == STATUS_SOLVER_FAILED and "injected overflow" in failed.status_text
    np.testing.assert_array_equal(failed.command, last)
    ctrl.solve = solve
    assert ctrl.step(50 * DT + 2 * DT).status == STATUS_OK
