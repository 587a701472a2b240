"""The driver against the simulated rig on the virtual bus: configure, enable sequence, cyclic
exchange, rate limiting, command watchdog, rejected commands, disable. Positions in m, forces in N."""
from __future__ import annotations

import math

import numpy as np
import pytest

from vsm_control.canbus import cia402
from vsm_control.canbus.devices import DeviceConfigurationError
from vsm_control.driver.cycle import DriverFault
from vsm_control.driver.safety import CommandRejected

from support.driver_harness import rig_and_driver

POSITION_TOL = 1.5e-6        # [m] one count (1 um) plus rounding


def test_configure_writes_the_pdo_mapping_and_leaves_drives_disabled():
    with rig_and_driver(enable=False, start_cycle=False) as h:
        for dev in h.rig.drives:
            rpdo_map = [dev.od_raw(0x1600, s) for s in range(1, dev.od_raw(0x1600, 0) + 1)]
            expected = [(e.index << 16) | (e.subindex << 8) | e.bits for e in dev.cfg.rpdos[0].entries]
            assert rpdo_map == expected
            assert dev.od_raw(0x1017) == round(h.cfg.heartbeat_period * 1e3)
            assert dev.mode == cia402.MODE_CSP
        # Nothing may be enabled by configure, and no PDO runs before activate.
        assert h.sim_states() == [cia402.SWITCH_ON_DISABLED] * 5
        assert set(h.rig.nmt_states().values()) == {"PRE-OPERATIONAL"}


def test_configure_rejects_a_device_with_the_wrong_identity():
    with rig_and_driver(enable=False, configure=False, start_cycle=False) as h:
        wrong = h.rig.vsm_drives[1]
        wrong.node.data_store.setdefault(0x1018, {})[2] = (0x1234).to_bytes(4, "little")
        with pytest.raises(DeviceConfigurationError, match="vsm_leg_2 .*product 0x00001234"):
            h.bus.configure()


def test_cycle_alone_never_enables_and_enable_syncs_targets_to_measured_positions():
    with rig_and_driver(enable=False) as h:
        h.wait_cycles(30)
        assert h.cycle.state == "DISABLED"
        assert h.sim_states() == [cia402.SWITCH_ON_DISABLED] * 5
        before = h.model.actuator_positions
        h.cycle.enable()
        assert h.cycle.state == "RUNNING"
        assert h.sim_states() == [cia402.OPERATION_ENABLED] * 5
        h.wait_cycles(20)
        # Enabling must not move anything: targets equal the measured positions (within one count).
        assert np.max(np.abs(h.model.actuator_positions - before)) <= POSITION_TOL
        for d in h.rig.vsm_drives:
            assert abs(d.target_counts - d.position_counts) <= 1


def test_commanded_move_is_rate_limited_and_reaches_the_target():
    with rig_and_driver() as h:
        q0 = h.measured().actuator_positions.copy()
        target = q0 + np.array([0.004, -0.002, 0.0])
        velocity = 0.01                             # [m/s]
        h.cycle.command_actuators(target, velocity)
        h.wait_cycles(10)
        # Setpoint steps are at most velocity * period per cycle.
        assert np.max(np.abs(h.model.actuator_positions - q0)) <= velocity * h.cfg.cycle_period * 12 + POSITION_TOL
        h.command_toward(target, lambda: np.allclose(h.model.actuator_positions, target, atol=POSITION_TOL),
                         "actuators at target", velocity)
        h.wait_until(lambda: np.allclose(h.measured().actuator_positions, target, atol=POSITION_TOL),
                     what="measured positions at target")
        assert h.cycle.state == "RUNNING"
        snap = h.cycle.snapshot()
        # RigState sign convention: springs of the locked end-effector push back on the extended
        # leg 1 (shorter spring, q_f < 0 -> F > 0) and pull on the retracted leg 2.
        assert snap.measurement.leg_forces[0] > 0.0 > snap.measurement.leg_forces[1]


def test_command_watchdog_holds_the_setpoint():
    with rig_and_driver() as h:
        q0 = h.measured().actuator_positions.copy()
        target = q0 + np.array([0.01, 0.0, 0.0])
        h.cycle.command_actuators(target, 0.02)
        # One command only: after the watchdog timeout the driver holds where it got to.
        h.wait_until(lambda: h.cycle.snapshot().holding
                     and any("command watchdog" in w for w in h.cycle.snapshot().warnings), what="watchdog hold")
        held_setpoint = h.cycle.snapshot().drives[0].target
        h.wait_cycles(5)                  # RPDO -> next SYNC -> rig: two cycles of pipeline
        held = h.model.actuator_positions.copy()
        assert abs(held[0] - held_setpoint) <= POSITION_TOL
        h.wait_cycles(50)
        assert np.max(np.abs(h.model.actuator_positions - held)) <= POSITION_TOL
        moved = held[0] - q0[0]
        limit = 0.02 * (h.limits.watchdog_timeout + 10 * h.cfg.cycle_period)
        assert 0.0 < moved <= limit
        assert h.cycle.state == "RUNNING"


@pytest.mark.parametrize("command, reason", [
    ([0.3, 0.3], "expected 3 values"),
    ([0.3, math.nan, 0.3], "non-finite"),
    ([0.3, 0.3, 0.40], r"actuator_lengths\[2\] = 0.400000 m outside the stroke range"),
    ([0.2, 0.3, 0.3], r"actuator_lengths\[0\]"),
])
def test_bad_commands_are_rejected_and_move_nothing(command, reason):
    with rig_and_driver() as h:
        before = h.model.actuator_positions.copy()
        with pytest.raises(CommandRejected, match=reason):
            h.cycle.command_actuators(command)
        h.wait_cycles(30)
        assert np.max(np.abs(h.model.actuator_positions - before)) <= POSITION_TOL
        assert h.cycle.state == "RUNNING"


def test_velocity_limit_above_the_configured_one_is_rejected():
    with rig_and_driver() as h:
        q = h.measured().actuator_positions
        with pytest.raises(CommandRejected, match="velocity_limit"):
            h.cycle.command_actuators(q, h.limits.vsm_velocity_limit * 2.0)
        with pytest.raises(CommandRejected, match="stale command"):
            h.cycle.command_actuators(q, 0.0, age=h.limits.max_command_age * 2.0)


def test_commands_before_enable_are_rejected():
    with rig_and_driver(enable=False) as h:
        h.wait_until(lambda: h.measured() is not None, what="feedback")
        q = h.measured().actuator_positions
        with pytest.raises(CommandRejected, match="not enabled"):
            h.cycle.command_actuators(q)


def test_load_unit_force_mode_switches_to_cst_and_applies_the_force():
    with rig_and_driver() as h:
        h.cycle.command_load(3, leg_targets=[60.0, -40.0])
        h.wait_until(lambda: all(d.mode == cia402.MODE_CST for d in h.rig.load_drives), what="CST mode")
        h.wait_until(lambda: np.allclose(h.measured().load_forces, [60.0, -40.0], atol=1.3), what="load forces")
        # Quasi-static equilibrium of the rig: the load torque is carried by the VSM springs.
        assert h.model.equilibrium_residual() < 1e-6
        assert np.linalg.norm(h.measured().pose) > 1e-4
        # Back to holding the position: CSP again.
        h.cycle.command_load(0)
        h.wait_until(lambda: all(d.mode == cia402.MODE_CSP for d in h.rig.load_drives), what="CSP mode")


def test_load_command_beyond_the_force_limit_is_rejected():
    with rig_and_driver() as h:
        with pytest.raises(CommandRejected, match="load leg 2 force -600.0 N beyond"):
            h.cycle.command_load(3, leg_targets=[10.0, -600.0])
        with pytest.raises(CommandRejected, match="outside the load-unit stroke"):
            h.cycle.command_load(2, leg_targets=[0.1, 0.28])
        assert all(d.mode == cia402.MODE_CSP for d in h.rig.load_drives)


def test_disable_quick_stops_then_switches_off():
    with rig_and_driver() as h:
        h.cycle.disable()
        assert h.cycle.state == "DISABLED"
        assert h.sim_states() == [cia402.SWITCH_ON_DISABLED] * 5
        assert not np.any([d.power_stage_following for d in h.rig.drives])
        with pytest.raises(CommandRejected):
            h.cycle.command_actuators(h.measured().actuator_positions)


def test_enable_fails_with_reason_when_a_drive_is_faulted():
    with rig_and_driver(enable=False) as h:
        h.faults.drive_fault("load_leg_1", persistent=True)
        with pytest.raises(DriverFault, match="load_leg_1"):
            h.cycle.enable()
        assert h.cycle.state == "FAULT"
