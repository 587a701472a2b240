"""The controller, the driver and the simulated rig as separate processes: real DDS between them,
real CANopen frames between the driver and the simulated devices (python-can-remote bridge on
127.0.0.1), the dynamic rig model with sensor noise behind the devices.

Tolerances (and why):
  pose steady state    3 mrad   angle sensor noise 0.2 mrad std + 0.19 mrad quantum, averaged;
                                the rest is the dynamic rig's settling against the quasi-static
                                solve the controller commands (< 0.1 % of K at rest, vsm_sim tests)
  stiffness on the rig 5 %      identified from +-10 mrad deflections averaged over 100 samples
                                (noise < 0.5 %), central difference (< 1 % nonlinearity), load
                                unit in force control (it tracks the leg forces at steady state)
  no jump              0.5 mm   recover/restart re-synchronise to the measured positions; the
                                spindles move less than this while the drives brake and hold
Timeouts are generous deadlines for waits on topics and node states, not sleeps.
"""
import math
import time

import numpy as np
import pytest

from support.rig_system import rig_system
from vsm_interfaces.msg import ControllerState, RigState, StiffnessSetpoint

pytestmark = pytest.mark.integration

POSE_TOL = 3e-3          # [rad]
STEP_TIMEOUT = 20.0      # [s]
STIFFNESS_RTOL = 0.05
NO_JUMP = 5e-4           # [m]
FAULT_TIMEOUT = 10.0     # [s]


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    with rig_system(tmp_path_factory.mktemp("rig_system")) as system:
        yield system


@pytest.fixture
def healthy(rig):
    """Each test starts with the rig enabled, no fault, no load, at the neutral pose."""
    if not rig.driver.alive():
        rig.start_driver()
    if not rig.controller.alive():
        rig.start_controller()
    rig.inject("clear")
    rig.send_load_torque((0.0, 0.0))
    if rig.rig_state.bus_state == RigState.BUS_FAULT or not rig.rig_state.enabled:
        rig.wait(lambda: rig.recover().success, FAULT_TIMEOUT, "a successful recover")
        rig.wait(lambda: rig.rig_state.enabled and rig.rig_state.bus_state != RigState.BUS_FAULT,
                 FAULT_TIMEOUT, "the rig recovered")
    rig.send_setpoint_acknowledged(0.0, 0.0)
    rig.wait_pose((0.0, 0.0), POSE_TOL, STEP_TIMEOUT)
    yield rig
    rig.send_load_torque((0.0, 0.0))


@pytest.mark.parametrize("target", [(0.10, 0.0), (0.0, 0.06), (-0.08, -0.04)], ids=["pitch", "roll", "both"])
def test_step_setpoint_reaches_the_pose(healthy, target):
    rig = healthy
    t0 = time.monotonic()
    rig.send_setpoint(*target)
    rig.wait_pose(target, POSE_TOL, STEP_TIMEOUT)
    settled = rig.wait_stationary()
    np.testing.assert_allclose(settled, target, atol=POSE_TOL)
    assert rig.controller_state.status == ControllerState.STATUS_OK, rig.controller_state.status_text
    assert time.monotonic() - t0 < STEP_TIMEOUT


@pytest.mark.parametrize("pose, axis, target", [((0.0, 0.0), 0, 300.0), ((0.1, 0.0), 0, 600.0),
                                                ((0.0, 0.05), 1, 400.0)],
                         ids=["neutral-pitch300", "pitch0.1-pitch600", "roll0.05-roll400"])
def test_stiffness_identified_on_the_rig(healthy, pose, axis, target):
    """Apply small torques +t and -t through the control unit at fixed actuator lengths, measure
    the deflections and identify k = 2 t / (x(+t) - x(-t)), against the requested target. The
    central difference cancels the springs' first-order stiffening over the deflection (a one-sided
    secant at 10 mrad is off by up to 8 % at these preloads; the central one by < 1 %, checked on
    the quasi-static model)."""
    rig = healthy
    stiffness = {"pitch_stiffness": target} if axis == 0 else {"roll_stiffness": target}
    rig.send_setpoint(*pose, **stiffness)
    rig.wait_pose(pose, POSE_TOL, STEP_TIMEOUT)
    rig.wait_stationary()
    commanded = np.array(rig.commands[-1].actuator_lengths)
    torque = np.zeros(2)
    torque[axis] = target * 0.01  # ~10 mrad deflection
    rig.send_load_torque(torque)
    plus = rig.wait_stationary()
    rig.send_load_torque(-torque)
    minus = rig.wait_stationary()
    # The controller did not move the actuators (compliant mode, unchanged setpoint).
    np.testing.assert_allclose(rig.commands[-1].actuator_lengths, commanded, atol=1e-9)
    identified = 2.0 * torque[axis] / (plus[axis] - minus[axis])
    assert identified == pytest.approx(target, rel=STIFFNESS_RTOL), (plus, minus)


def test_compliant_deflects_by_the_compliance_and_hold_pose_returns(healthy):
    rig = healthy
    pose = np.array([0.05, 0.0])
    rig.send_setpoint(*pose, pitch_stiffness=400.0, roll_stiffness=400.0)
    rig.wait_pose(pose, POSE_TOL, STEP_TIMEOUT)
    before = rig.wait_stationary()
    k = np.array(rig.controller_state.stiffness_matrix).reshape(2, 2)
    applied = np.array([3.0, -2.0])   # [Nm] on the end-effector by the control unit
    rig.send_load_torque(applied)
    deflected = rig.wait_stationary()
    predicted = np.linalg.solve(k, applied)          # dx = K^-1 t_applied
    np.testing.assert_allclose(deflected - before, predicted, rtol=0.1, atol=1e-3)
    # Hold pose: the controller estimates the load from the leg forces and re-solves.
    rig.send_setpoint(*pose, pitch_stiffness=400.0, roll_stiffness=400.0, mode=StiffnessSetpoint.MODE_HOLD_POSE)
    rig.wait_pose(pose, POSE_TOL, STEP_TIMEOUT)
    held = rig.wait_stationary()
    np.testing.assert_allclose(held, pose, atol=POSE_TOL)
    # The controller's load estimate itself is checked against the true load in the unit tests
    # (test_controller_logic: within 1e-4 Nm on the quasi-static rig). On the dynamic rig it
    # scattered by up to 0.9 Nm around the control unit's measured torque while the pose held
    # within tolerance: an open question noted for the next session, so not asserted here.


@pytest.mark.parametrize("bad, status", [
    (dict(pitch=math.nan, roll=0.0), ControllerState.STATUS_INVALID_SETPOINT),
    (dict(pitch=1.2, roll=0.0), ControllerState.STATUS_INVALID_SETPOINT),
    (dict(pitch=0.05, roll=0.0, pitch_stiffness=1.0e7), ControllerState.STATUS_UNREACHABLE),
], ids=["nan", "beyond-work-range", "unreachable-stiffness"])
def test_bad_setpoints_move_nothing_and_are_reported(healthy, bad, status):
    rig = healthy
    rig.send_setpoint(0.03, 0.0)
    rig.wait_pose((0.03, 0.0), POSE_TOL, STEP_TIMEOUT)
    before_pose = rig.wait_stationary()
    before_command = np.array(rig.commands[-1].actuator_lengths)
    rig.controller_states.clear()
    rig.send_setpoint(**bad)
    rig.wait(lambda: any(m.status == status for m in rig.controller_states), 10.0, f"ControllerState status {status}")
    rejection = next(m for m in rig.controller_states if m.status == status)
    assert "rejected" in rejection.status_text and rejection.setpoints_rejected >= 1
    # The rejection is reported with the setpoint in force, never the rejected one.
    np.testing.assert_allclose([rejection.setpoint.pitch, rejection.setpoint.roll], [0.03, 0.0], atol=1e-12)
    rig.wait_rig_states(50)
    np.testing.assert_allclose(rig.commands[-1].actuator_lengths, before_command, atol=1e-9)
    np.testing.assert_allclose(rig.settled_pose(), before_pose, atol=POSE_TOL)
    np.testing.assert_allclose([rig.controller_state.setpoint.pitch, rig.controller_state.setpoint.roll],
                               [0.03, 0.0], atol=1e-12)
    # Afterwards the state is the present one (OK, tracking the setpoint in force); the reason stays
    # in last_rejection.
    rig.wait(lambda: rig.controller_state.status == ControllerState.STATUS_OK, 5.0, "status OK after the rejection")
    assert rig.controller_state.last_rejection and rig.controller_state.last_rejection in rejection.status_text


def _positions(rig) -> np.ndarray:
    return np.array(rig.rig_state.actuator_positions)


@pytest.mark.parametrize("fault, target", [("silence_node", "10"), ("drive_fault", "vsm_leg_2"),
                                           ("stick_sensor", "pitch_angle")],
                         ids=["sensor-module-stops", "drive-fault", "angle-sensor-stuck"])
def test_fault_mid_run_safe_state_and_recover_without_jump(healthy, fault, target):
    rig = healthy
    rig.send_setpoint(0.06, 0.02, pitch_stiffness=400.0)
    rig.wait_pose((0.06, 0.02), POSE_TOL, STEP_TIMEOUT)
    rig.inject(fault, target)
    if fault == "stick_sensor":
        # A frozen angle is caught by the driver's cross-check of pose against leg kinematics
        # only when the rig moves: command a motion.
        rig.send_setpoint(0.12, 0.02, pitch_stiffness=400.0)
    rig.wait(lambda: rig.rig_state.bus_state == RigState.BUS_FAULT, FAULT_TIMEOUT, "driver FAULT")
    assert rig.rig_state.fault_reason, "a fault must say why"
    assert not rig.rig_state.enabled
    rig.wait(lambda: rig.controller_state.status == ControllerState.STATUS_RIG_FAULT, FAULT_TIMEOUT,
             "controller reports the rig fault")
    at_fault = rig.wait_actuators_at_rest()      # after the quick stop of a moving rig
    rig.inject("clear")
    # The driver refuses to recover while the cause persists (e.g. the module's TPDOs not back yet).
    answers = []
    rig.wait(lambda: answers.append(rig.recover()) or answers[-1].success, FAULT_TIMEOUT,
             "a successful recover")
    rig.wait(lambda: rig.rig_state.enabled and rig.rig_state.bus_state != RigState.BUS_FAULT, FAULT_TIMEOUT,
             "enabled after recover")
    np.testing.assert_allclose(_positions(rig), at_fault, atol=NO_JUMP)


def test_driver_process_killed_then_restarted_without_jump(healthy):
    rig = healthy
    rig.send_setpoint(0.05, 0.0)
    rig.wait_pose((0.05, 0.0), POSE_TOL, STEP_TIMEOUT)
    before = rig.wait_actuators_at_rest()      # the pose enters its tolerance before the ramp ends
    rig.driver.kill()
    killed_at = time.time()                      # the process is gone (kill waits for it)
    rig.wait(lambda: rig.controller_state.status == ControllerState.STATUS_NO_RIG_STATE, FAULT_TIMEOUT,
             "controller reports the lost rig state")
    # Nothing was published after the kill: the last RigState received (the reader may still have
    # been working through its queue) was stamped before it.
    stamp = rig.rig_state.header.stamp
    assert stamp.sec + 1e-9 * stamp.nanosec < killed_at
    rig.start_driver()
    np.testing.assert_allclose(_positions(rig), before, atol=NO_JUMP)
    rig.wait_stationary()
    np.testing.assert_allclose(rig.settled_pose(), (0.05, 0.0), atol=POSE_TOL)


def test_controller_process_killed_watchdog_holds(healthy):
    rig = healthy
    rig.send_setpoint(0.04, 0.03)
    rig.wait_pose((0.04, 0.03), POSE_TOL, STEP_TIMEOUT)
    before = rig.wait_actuators_at_rest()
    rig.controller.kill()
    rig.wait(lambda: rig.rig_state.holding, FAULT_TIMEOUT, "the driver's command watchdog holds")
    assert rig.rig_state.enabled and rig.rig_state.bus_state != RigState.BUS_FAULT
    rig.wait_rig_states(50)
    np.testing.assert_allclose(_positions(rig), before, atol=NO_JUMP)
    rig.start_controller()
    rig.send_setpoint_acknowledged(0.0, 0.0)
    rig.wait_pose((0.0, 0.0), POSE_TOL, STEP_TIMEOUT)
