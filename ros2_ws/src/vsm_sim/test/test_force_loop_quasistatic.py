"""The controller's force-based loop (thesis 5, vsm_control.controller.force_loop) closed around the
quasi-static rig model (vsm_sim.quasistatic_rig), in one process at the controller's 100 Hz:

  * on the ideal rig and on a truth rig (truth_moderate.yaml's geometry and springs: attachment points
    1 mm off, filling pressures +3 / -2 %, 10 % dead volume) with the model's rig.yaml (no calibration)
    and with an exact calibration (the truth's parameters), the realised preload n·τ (true leg forces,
    true kernel direction) and the pose reach the solution's; the loop off leaves the truth rig's
    preload far off (numbers below);
  * a step to each corner of the reachable stiffness range settles without sustained oscillation and
    never takes a leg past its soft limit (the controller's margined 450 N force bound, the actuator
    range, the spring stroke).
The control unit is in force mode with zero force (transparent); the rig carries an external torque
on the end-effector (hold-pose mode: the controller estimates that load from the measured forces).
Seal friction needs the dynamic rig: test_force_loop_dynamic.py and tests/test_force_loop_integration.py.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from vsm_control.controller.force_loop import ForceLoopConfig
from vsm_control.controller.logic import (
    MODE_HOLD_POSE, STATUS_OK, ControllerConfig, RigMeasurement, Setpoint, StiffnessController,
)
from vsm_control.model import kinematics, stiffness
from vsm_control.model.params import load_params
from vsm_sim.quasistatic_rig import QuasiStaticRig
from vsm_sim.truth import load_truth

TRUTH = Path(__file__).resolve().parents[1] / "config" / "truth_moderate.yaml"
DT = 0.01                    # [s] controller step (command_rate 100 Hz)
SUBSTEPS = 2
POSE = (0.1, 0.05)           # [rad]
TORQUE = (3.0, -2.0)         # [Nm] on the end-effector
SOFT_FORCE = 450.0           # [N] the controller's margined force bound (limit_margin 0.9 x 500 N)


class ClosedLoop:
    """StiffnessController (model params) commanding a QuasiStaticRig (true params)."""

    def __init__(self, model, true_params, loop_on: bool):
        self.true_params = true_params
        self.rig = QuasiStaticRig(true_params)
        self.rig.set_drives_enabled([True] * 5)
        self.rig.set_load_unit_targets([0.0, 0.0], "force")
        self.rig.set_external_torque(TORQUE)
        self.ctrl = StiffnessController(model, ControllerConfig(force_loop=ForceLoopConfig(enabled=loop_on)))
        self.now = 1000.0
        self.max_force = 0.0
        self.actuator_ok = True
        self.stroke_ok = True
        self.trace: list[tuple[float, float]] = []      # (preload error [N], saturated)
        self._measure()
        self.ctrl.step(self.now)

    def _measure(self) -> None:
        rig = self.rig
        self.ctrl.update_rig(RigMeasurement(self.now, rig.pose, rig.leg_forces, rig.actuator_positions, True, False))

    def run(self, setpoint: Setpoint | None, seconds: float):
        if setpoint is not None:
            # set_setpoint checks the RigState's age against the wall clock: re-stamp it
            import time
            self.ctrl.update_rig(RigMeasurement(time.monotonic(), self.rig.pose, self.rig.leg_forces,
                                                self.rig.actuator_positions, True, False))
            status, reason = self.ctrl.set_setpoint(setpoint)
            assert status == STATUS_OK, reason
        amin, amax = self.true_params.limits.actuator_bounds
        stroke = self.true_params.limits.spring_strokes
        result = None
        self.trace = []
        for _ in range(int(round(seconds / DT))):
            self.now += DT
            self._measure()
            result = self.ctrl.step(self.now)
            assert result.status == STATUS_OK, result.status_text
            self.rig.set_actuator_targets(result.command)
            for _ in range(SUBSTEPS):
                self.rig.step(DT / SUBSTEPS)
            q_a = self.rig.actuator_positions
            lengths = kinematics.leg_lengths(self.true_params, self.rig.pose)
            self.max_force = max(self.max_force, float(np.max(np.abs(self.rig.leg_forces))))
            self.actuator_ok &= all(amin[i] <= q_a[i] <= amax[i] for i in range(3))
            self.stroke_ok &= all(abs(lengths[i] - q_a[i]) <= stroke[i] for i in range(3))
            state = self.ctrl.force_loop.state
            self.trace.append((state.preload_target - state.preload_measured, state.saturated))
        return result

    def true_preload(self) -> float:
        """n_true · τ_true [N]: the preload the rig really has (its own kernel direction)."""
        return float(kinematics.kernel_direction(self.true_params, self.rig.pose) @ self.rig.leg_forces)

    def true_stiffness(self) -> np.ndarray:
        return stiffness.stiffness_matrix(self.true_params, self.rig.pose, self.rig.actuator_positions)


@pytest.fixture(scope="module")
def model():
    return load_params()


@pytest.fixture(scope="module")
def truth():
    return load_truth(TRUTH)


SETPOINT = Setpoint(*POSE, 600.0, 700.0, (0.0, 0.0), MODE_HOLD_POSE)


@pytest.mark.parametrize("case", ["ideal", "truth_uncalibrated", "truth_calibrated"])
def test_loop_brings_the_realised_preload_and_pose_to_the_solution(model, truth, case):
    true_params = model if case == "ideal" else truth.params
    controller_params = model if case != "truth_calibrated" else truth.params
    loop = ClosedLoop(controller_params, true_params, loop_on=True)
    result = loop.run(SETPOINT, 12.0)
    s_target = float(result.solution.preload)
    s_true = loop.true_preload()
    pose_error = np.asarray(POSE) - loop.rig.pose
    state = loop.ctrl.force_loop.state
    print(f"{case}: preload target {s_target:.2f} N, realised {s_true:.2f} N, correction "
          f"{state.preload_correction:.2f} N, pose error {pose_error * 1e3} mrad, "
          f"K true {loop.true_stiffness().ravel().round(1)} "
          f"vs solution {result.solution.stiffness_matrix.ravel().round(1)}")
    # the measured preload (model n) within 0.5 N; the true one (the truth's own n) within 3 N: the
    # 1 mm attachment errors tilt n by ~0.5 %
    assert abs(state.preload_target - state.preload_measured) < 0.5
    assert abs(s_true - s_target) < 3.0
    assert np.all(np.abs(pose_error) < 2e-4)          # [rad]
    assert loop.max_force <= SOFT_FORCE and loop.actuator_ok and loop.stroke_ok
    assert not state.saturated
    if case != "truth_uncalibrated":                   # the model is exact: nothing to correct
        assert abs(state.preload_correction) < 1.0
        assert np.all(np.abs(state.pose_correction) < 1e-4)


def test_without_the_loop_the_truth_rig_misses_the_preload(model, truth):
    loop = ClosedLoop(model, truth.params, loop_on=False)
    result = loop.run(SETPOINT, 6.0)
    s_target, s_true = float(result.solution.preload), loop.true_preload()
    print(f"loop off: preload target {s_target:.2f} N, realised {s_true:.2f} N, pose {loop.rig.pose}")
    # the truth's soft springs (10 % dead volume) realise about two thirds of the preload
    assert s_true < s_target - 100.0
    assert loop.ctrl.force_loop.state.enabled is False


def _corners(loop: ClosedLoop):
    """The four stiffness targets at 5 % inside the reachable ranges at the present load."""
    sp = Setpoint(*POSE, math.nan, math.nan, (0.0, 0.0), MODE_HOLD_POSE)
    status, reason, solution = loop.ctrl.validate(sp)
    assert status == STATUS_OK, reason
    (p_lo, p_hi) = solution.reachable_range["pitch_stiffness"]
    (r_lo, r_hi) = solution.reachable_range["roll_stiffness"]
    return [("pitch_low", 1.05 * p_lo, math.nan), ("pitch_high", 0.95 * p_hi, math.nan),
            ("roll_low", math.nan, 1.05 * r_lo), ("roll_high", math.nan, 0.95 * r_hi)]


@pytest.mark.parametrize("corner", ["pitch_low", "pitch_high", "roll_low", "roll_high"])
def test_step_to_each_corner_of_the_reachable_stiffness_range_settles(model, truth, corner):
    loop = ClosedLoop(model, truth.params, loop_on=True)
    loop.run(Setpoint(*POSE, math.nan, math.nan, (0.0, 0.0), MODE_HOLD_POSE), 8.0)   # min_energy, settled
    targets = {name: (kp, kr) for name, kp, kr in _corners(loop)}
    kp, kr = targets[corner]
    result = loop.run(Setpoint(*POSE, kp, kr, (0.0, 0.0), MODE_HOLD_POSE), 12.0)
    errors = np.array([e for e, _ in loop.trace])
    peak = float(np.max(np.abs(errors)))
    tail = errors[-200:]                                 # the last 2 s
    late = errors[len(errors) // 2:]
    crossings = int(np.sum(np.diff(np.sign(late[np.abs(late) > 0.05])) != 0))
    print(f"{corner}: targets ({kp:.1f}, {kr:.1f}) Nm/rad, preload error peak {peak:.1f} N, at 1/2/4/8 s "
          f"{[round(float(errors[int(t / DT) - 1]), 2) for t in (1, 2, 4, 8)]} N, last 2 s max "
          f"{np.max(np.abs(tail)):.3f} N, max |tau| {loop.max_force:.1f} N, saturated "
          f"{sum(s for _, s in loop.trace)} steps")
    state = loop.ctrl.force_loop.state
    print(f"{corner}: final correction {state.preload_correction:.1f} N, saturated {state.saturated}")
    assert loop.max_force <= SOFT_FORCE and loop.actuator_ok and loop.stroke_ok
    assert np.ptp(tail) < 0.5                          # [N] settled (no drift, no limit cycle)
    # at the solution, or held at a limit of the loop (then it says so: the model is too far off
    # at this corner for the correction the loop may apply)
    assert np.max(np.abs(tail)) < 0.5 or state.saturated
    assert crossings <= 2                              # no sustained oscillation in the second half
    assert np.all(np.abs(np.asarray(POSE) - loop.rig.pose) < 5e-4)
    assert result.solution is not None
