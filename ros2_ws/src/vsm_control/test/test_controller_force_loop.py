"""vsm_control.controller.force_loop against a real inverse solution (quasistatic.solve_inverse):
the corrected command realises τ* + c n for the model exactly and changes no torque (J†ᵀ n = 0), the
integrators move at their gains and rate limits, and every clamp (|c|, the measured-force guard, the
actuator range, the pose offset's bound and the work range) holds the loop and says so."""
from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from vsm_control.controller.force_loop import ForceLoop, ForceLoopConfig
from vsm_control.model import kinematics, quasistatic
from vsm_control.model.params import load_params

DT = 0.01


@pytest.fixture(scope="module")
def params():
    return load_params()


@pytest.fixture(scope="module")
def limits(params):
    return replace(params.limits, max_leg_force=450.0, max_chamber_pressure=0.9 * params.limits.max_chamber_pressure)


@pytest.fixture(scope="module")
def solution(params, limits):
    sol = quasistatic.solve_inverse(params, (0.1, 0.05), (-3.0, 2.0), objective="pitch_stiffness",
                                    pitch_stiffness=600.0, limits=limits)
    assert sol.success, sol.reason
    return sol


def _measurement(tau, pose=(0.1, 0.05)):
    return SimpleNamespace(leg_forces=np.asarray(tau, dtype=float), pose=np.asarray(pose, dtype=float))


def test_corrected_command_realises_the_preload_shift_and_no_torque(params, limits, solution):
    loop = ForceLoop(params, ForceLoopConfig(enabled=True), limits)
    c = 40.0
    q_a = loop.corrected_lengths(solution, c)
    tau = np.array([law.force(length - q) for law, length, q in zip(params.laws, solution.leg_lengths, q_a)])
    n = np.asarray(solution.kernel_direction)
    assert np.allclose(tau, np.asarray(solution.leg_forces) + c * n, atol=1e-6)        # [N]
    torque = kinematics.torque_from_leg_forces(params, solution.pose, tau)
    assert np.allclose(torque, solution.external_torque, atol=1e-6)                    # [Nm]


def test_preload_integrator_gain_and_rate_limit(params, limits, solution):
    cfg = ForceLoopConfig(enabled=True, preload_gain=2.0, preload_rate_limit=50.0)
    loop = ForceLoop(params, cfg, limits)
    n = np.asarray(solution.kernel_direction)
    tau_small = np.asarray(solution.leg_forces) - 10.0 * n          # measured preload 10 N short
    loop.step(DT, solution, _measurement(tau_small), solution.pose, limits, False, True)
    assert loop.correction == pytest.approx(2.0 * 10.0 * DT, rel=1e-9)
    assert loop.state.preload_measured == pytest.approx(solution.preload - 10.0, abs=1e-9)
    loop.reset()
    tau_far = np.asarray(solution.leg_forces) - 200.0 * n           # 400 N/s wanted, 50 N/s allowed
    loop.step(DT, solution, _measurement(tau_far), solution.pose, limits, False, True)
    assert loop.correction == pytest.approx(50.0 * DT, rel=1e-9)
    loop.step(DT, solution, _measurement(tau_far), solution.pose, limits, False, False)   # not settled
    assert loop.correction == pytest.approx(50.0 * DT, rel=1e-9)


def test_magnitude_clamp_and_force_guard_hold_the_loop(params, limits, solution):
    n = np.asarray(solution.kernel_direction)
    loop = ForceLoop(params, ForceLoopConfig(enabled=True, preload_gain=50.0, preload_rate_limit=5000.0,
                                             preload_max=5.0), limits)
    far = np.asarray(solution.leg_forces) - 100.0 * n
    loop.step(DT, solution, _measurement(far), solution.pose, limits, False, True)
    assert loop.correction == 5.0 and loop.state.saturated
    # a leg measured within limit_band of its force bound is not pushed further out: the measured
    # preload 30 N short in magnitude, the leg force bound 5 N above the largest measured force
    sign = np.sign(solution.preload)
    tau = np.asarray(solution.leg_forces) - 30.0 * sign * n
    i = int(np.argmax(np.abs(tau)))
    assert sign * n[i] * tau[i] > 0.0                # a larger |preload| raises |tau_i|
    tight = replace(limits, max_leg_force=float(abs(tau[i])) + 5.0)
    loop = ForceLoop(params, ForceLoopConfig(enabled=True, limit_band=10.0), tight)
    loop.step(DT, solution, _measurement(tau), solution.pose, tight, False, True)
    assert loop.state.preload_target - loop.state.preload_measured == pytest.approx(30.0 * sign, abs=1e-9)
    assert loop.correction == 0.0 and loop.state.saturated
    # the same with the bound far away: the loop integrates
    loop = ForceLoop(params, ForceLoopConfig(enabled=True, limit_band=10.0), limits)
    loop.step(DT, solution, _measurement(tau), solution.pose, limits, False, True)
    assert loop.correction * sign > 0.0 and not loop.state.saturated


def test_a_correction_beyond_the_actuator_range_is_refused(params, limits, solution):
    amin, amax = limits.actuator_bounds
    narrow = replace(limits, actuator_min=np.asarray(solution.actuator_lengths) - 1e-5,
                     actuator_max=np.asarray(solution.actuator_lengths) + 1e-5)
    loop = ForceLoop(params, ForceLoopConfig(enabled=True, preload_gain=50.0, preload_rate_limit=5000.0), narrow)
    n = np.asarray(solution.kernel_direction)
    command = loop.step(DT, solution, _measurement(np.asarray(solution.leg_forces) - 100.0 * n),
                        solution.pose, narrow, False, True)
    assert loop.correction == 0.0 and loop.state.saturated
    assert np.allclose(command, solution.actuator_lengths)


def test_pose_offset_integrates_is_bounded_and_stays_in_the_work_range(params, limits, solution):
    loop = ForceLoop(params, ForceLoopConfig(enabled=True, pose_gain=1.0, pose_rate_limit=0.02, pose_max=0.03), limits)
    sp = np.array([0.1, 0.05])
    loop.update_pose(DT, sp, sp - [0.002, 0.0], limits, True)
    assert np.allclose(loop.pose_offset, [0.002 * DT, 0.0])
    for _ in range(1000):
        loop.update_pose(DT, sp, sp - [0.1, -0.1], limits, True)
    assert np.allclose(loop.pose_offset, [0.03, -0.03])               # |o| <= pose_max
    edge = np.array([limits.pitch_range[1] - 0.01, 0.0])
    loop.reset()
    for _ in range(1000):
        saturated = loop.update_pose(DT, edge, edge - [0.1, 0.0], limits, True)
    assert loop.pose_offset[0] == pytest.approx(0.01) and saturated  # setpoint + offset inside the range
    assert np.allclose(loop.solve_pose(edge, edge, limits, True), [limits.pitch_range[1], 0.0])
    assert np.allclose(loop.solve_pose(edge, edge, limits, False), edge)   # compliant mode: no offset


def test_off_means_the_feed_forward_solution_and_switching_resets(params, limits, solution):
    loop = ForceLoop(params, ForceLoopConfig(enabled=True), limits)
    n = np.asarray(solution.kernel_direction)
    loop.step(DT, solution, _measurement(np.asarray(solution.leg_forces) - 10.0 * n), solution.pose, limits,
              False, True)
    assert loop.correction != 0.0
    loop.set_config(ForceLoopConfig(enabled=False))
    assert loop.correction == 0.0
    command = loop.step(DT, solution, _measurement(solution.leg_forces), solution.pose, limits, False, True)
    assert np.array_equal(command, solution.actuator_lengths) and not loop.state.enabled
    with pytest.raises(ValueError):
        ForceLoop(params, ForceLoopConfig(preload_gain=-1.0), limits)
