"""Measured-value limits enforced by the driver against the simulated rig: 500 N leg force,
10 bar chamber pressure (spring model on the measured force), actuator position range. Each ends
in FAULT with the reason, every drive quick-stopped and then switched off, nothing moving.
The hard faults are what is left when the soft limits (driver.soft_limits) cannot stop a motion:
the fault tests run with the soft limits off (soft=None), so that the command reaches the limit;
with them on, the same command stops below it (test_soft_limit_stops_the_force_below_500_n)."""
from __future__ import annotations


import numpy as np
import pytest

from vsm_control.canbus import cia402
from dataclasses import replace

from vsm_control.driver.safety import CommandRejected, load_safety_limits

from support.driver_harness import rig_and_driver

POSITION_TOL = 1.5e-6   # [m]


def _assert_safe_state(h):
    """All drives quick-stopped and switched off, setpoints held, the rig not moving."""
    h.wait_until(lambda: all(s in (cia402.SWITCH_ON_DISABLED, cia402.FAULT) for s in h.sim_states()),
                 what="drives switched off")
    assert not any(d.power_stage_following for d in h.rig.drives)
    before = h.model.actuator_positions.copy()
    h.wait_cycles(20)
    assert np.max(np.abs(h.model.actuator_positions - before)) <= POSITION_TOL
    valid = np.clip(h.measured().actuator_positions, h.limits.actuator_min, h.limits.actuator_max)
    with pytest.raises(CommandRejected, match="FAULT"):
        h.cycle.command_actuators(valid)


def _hard_only(limits=None):
    """The limits without the soft limits: only the hard faults stand between a command and 500 N."""
    return replace(load_safety_limits() if limits is None else limits, soft=None)


def test_leg_force_limit_500_n():
    with rig_and_driver(limits=_hard_only()) as h:
        law = h.limits.params.laws[0]
        q0 = h.measured().actuator_positions.copy()
        # Extending actuator 1 against the locked end-effector compresses spring 1 (q_f < 0, F > 0).
        target = q0 + np.array([-law.deflection(550.0), 0.0, 0.0])
        h.command_toward(target, lambda: h.cycle.state == "FAULT", "force fault")
        reason = h.cycle.fault_reason
        assert "leg 1 force" in reason and "exceeds the 500 N limit" in reason
        # The fault fired on the first reading beyond 500 N: at most one cycle of motion beyond it.
        f = h.measured().leg_forces[0]
        assert 500.0 < f < 500.0 + 0.05 * h.cfg.cycle_period * 3 * abs(law.rate(law.deflection(500.0)))
        _assert_safe_state(h)


def test_chamber_pressure_limit_from_the_spring_model():
    params = load_safety_limits().params.derive({"limits": {"max_chamber_pressure": 4.0e5}})
    limits = _hard_only(load_safety_limits(params=params))
    law = params.laws[1]
    q_lo, _ = law.deflection_for_pressure(4.0e5)          # chamber a at 4 bar
    with rig_and_driver(limits=limits) as h:
        q0 = h.measured().actuator_positions.copy()
        target = q0 + np.array([0.0, -q_lo + 0.002, 0.0])
        h.command_toward(target, lambda: h.cycle.state == "FAULT", "pressure fault")
        reason = h.cycle.fault_reason
        assert "leg 2 chamber pressure" in reason and "exceeds 4.0 bar" in reason
        # Force stayed far below 500 N: it was the pressure limit, evaluated from the measured force.
        f = h.measured().leg_forces[1]
        assert law.force(q_lo) - 15.0 < f < 500.0
        _assert_safe_state(h)


def test_soft_limit_stops_the_force_below_500_n():
    """The command of test_leg_force_limit_500_n with the soft limits on: the spindle stops where the
    spring model predicts 450 N (0.9 x 500 N), the driver stays RUNNING and says which leg is held."""
    with rig_and_driver() as h:
        law = h.limits.params.laws[0]
        q0 = h.measured().actuator_positions.copy()
        target = q0 + np.array([-law.deflection(550.0), 0.0, 0.0])
        peak = [0.0]

        def clamped():
            peak[0] = max(peak[0], abs(float(h.model.leg_forces[0])))
            return "vsm_leg_1 force" in h.cycle.snapshot().soft_clamps
        h.command_toward(target, clamped, "the soft limit holding leg 1")
        for _ in range(50):                   # keep commanding: it stays held
            h.cycle.command_actuators(target)
            h.wait_cycles(2)
            peak[0] = max(peak[0], abs(float(h.model.leg_forces[0])))
        assert h.cycle.state == "RUNNING", h.cycle.fault_reason
        f = h.measured().leg_forces[0]
        # one rate-limited step (0.05 m/s x cycle) of the 450 N soft limit, plus the sensor noise
        step = 0.05 * h.cfg.cycle_period * abs(law.rate(law.deflection(450.0)))
        assert 450.0 - step - 5.0 < f < 450.0 + 5.0
        assert peak[0] < 450.0 + step + 5.0                   # the model's true force
        # short of the target: at least half the stroke between 450 N and 550 N (stiff near the stop)
        assert h.model.actuator_positions[0] < target[0] - 0.5 * abs(law.deflection(550.0) - law.deflection(450.0))
        snap = h.cycle.snapshot()
        assert "vsm_leg_1 force" in snap.soft_clamps and "450" in snap.soft_reason
        # the way back is free
        h.command_toward(q0, lambda: abs(h.measured().actuator_positions[0] - q0[0]) < 2e-4, "back to q0")
        assert h.cycle.state == "RUNNING"


def test_measured_actuator_position_outside_the_stroke_faults():
    with rig_and_driver() as h:
        q = h.measured().actuator_positions[2]
        over = h.limits.actuator_max[2] + 2.0 * h.limits.vsm_position_margin - q
        h.faults.encoder_offset("vsm_leg_3", over)     # the encoder now reads beyond the stroke
        reason = h.wait_fault()
        assert "leg 3 actuator position" in reason and "outside" in reason
        _assert_safe_state(h)


def test_recover_from_a_force_fault_moves_out_slowly_and_only_toward_the_admissible_side():
    """A force fault the soft limits did not stop (they are switched off while leg 1 is driven into
    it): recover is accepted while the force is still beyond 500 N (limit recovery), the spindle
    then refuses to move toward more force, moves back at recovery_velocity, and once inside every
    limit the driver runs normally again."""
    with rig_and_driver() as h:
        law = h.limits.params.laws[0]
        soft = h.cycle.guard.soft
        h.cycle.guard.soft = None
        q0 = h.measured().actuator_positions.copy()
        target = q0 + np.array([-law.deflection(550.0), 0.0, 0.0])
        h.command_toward(target, lambda: h.cycle.state == "FAULT", "force fault")
        assert "leg 1 force" in h.cycle.fault_reason
        h.cycle.guard.soft = soft
        h.wait_until(lambda: all(s in (cia402.SWITCH_ON_DISABLED, cia402.FAULT) for s in h.sim_states()),
                     what="drives switched off")
        f_fault = h.measured().leg_forces[0]
        assert f_fault > 500.0
        message = h.cycle.recover()
        assert "leg 1 force" in message and h.cycle.state == "RUNNING"
        assert h.cycle.guard.recovery_baseline            # in limit recovery
        at = h.model.actuator_positions.copy()
        for _ in range(100):                              # toward more force: refused
            h.cycle.command_actuators(np.clip(at + [0.002, 0, 0], h.limits.actuator_min, h.limits.actuator_max))
            h.wait_cycles(2)
        assert h.cycle.state == "RUNNING", h.cycle.fault_reason
        assert h.model.actuator_positions[0] <= at[0] + 2e-6
        # back toward less force: slowly (recovery_velocity per cycle, read in the cycle itself:
        # a wall-clock average would take in the full-speed cycles after the recovery ends before
        # this test sees it), until inside the limit
        steps = []
        leg1 = h.cycle._vsm[0]
        listener = (1, lambda _n: steps.append((leg1.setpoint, bool(h.cycle.guard.recovery_baseline))))
        x0 = h.model.actuator_positions[0]
        h.cycle.cycle_listeners.append(listener)
        h.command_toward(q0, lambda: not h.cycle.guard.recovery_baseline, "limit recovery finished")
        h.cycle.cycle_listeners.remove(listener)
        dx = x0 - h.model.actuator_positions[0]
        assert h.measured().leg_forces[0] <= 500.0 + 1.0
        # a cycle's step is in recovery when the baseline is still set after it (the cycle that
        # finds every limit inside again clears it first and runs at full speed: normal operation)
        recovering = [(a, b) for (a, _), (b, rec) in zip(steps, steps[1:]) if rec]
        assert len(recovering) > 10 and dx > 0.0
        assert max(abs(b - a) for a, b in recovering) <= h.limits.soft.recovery_velocity * h.cycle.period + 1e-12
        # normal operation: full speed again
        h.command_toward(q0, lambda: abs(h.measured().actuator_positions[0] - q0[0]) < 2e-4, "back to q0",
                         timeout=30.0)
        assert h.cycle.state == "RUNNING"
