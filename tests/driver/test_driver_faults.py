"""Each injected rig fault and the driver's reaction: safe state (quick stop, then voltage off),
the reason in the fault state, and recover (refused while the cause persists; afterwards the
drives re-enable at their measured positions: no jump)."""
from __future__ import annotations

import re

import numpy as np
import pytest

from vsm_control.canbus import cia402
from vsm_control.driver.cycle import DriverFault

from support.driver_harness import rig_and_driver

POSITION_TOL = 1.5e-6   # [m]


def _safe(h):
    h.wait_until(lambda: all(s in (cia402.SWITCH_ON_DISABLED, cia402.FAULT) for s in h.sim_states()),
                 what="every drive switched off")
    assert not any(d.power_stage_following for d in h.rig.drives)


def _recover_without_jump(h):
    before = h.model.actuator_positions.copy()
    message = h.cycle.recover()
    assert message.startswith("recovered from:")
    assert h.cycle.state == "RUNNING"
    assert h.sim_states() == [cia402.OPERATION_ENABLED] * 5
    h.wait_cycles(20)
    assert np.max(np.abs(h.model.actuator_positions - before)) <= POSITION_TOL
    for d in h.rig.drives:
        assert abs(d.target_counts - d.position_counts) <= 1
    # The old command is gone: the driver holds until a new one arrives.
    assert h.cycle.snapshot().holding


def _move_a_little(h):
    q = h.measured().actuator_positions + np.array([0.001, 0.0, 0.0])
    h.command_toward(q, lambda: abs(h.model.actuator_positions[0] - q[0]) <= POSITION_TOL, "move")


def test_drive_fault_with_emcy():
    with rig_and_driver() as h:
        _move_a_little(h)
        h.faults.drive_fault("vsm_leg_2", emcy_code=0x2310)
        reason = h.wait_fault()
        assert "vsm_leg_2 (node 2)" in reason
        assert "0x2310" in reason or "FAULT" in reason
        _safe(h)
        snap = h.cycle.snapshot()
        assert snap.drives[1].state == cia402.FAULT and snap.drives[1].last_emcy_code == 0x2310
        _recover_without_jump(h)


def test_persistent_drive_fault_blocks_recover():
    with rig_and_driver() as h:
        handle = h.faults.drive_fault("load_leg_2", emcy_code=0x4310, persistent=True)
        reason = h.wait_fault()
        assert "load_leg_2" in reason
        with pytest.raises(DriverFault, match="load_leg_2"):
            h.cycle.recover(timeout=0.3)
        assert h.cycle.state == "FAULT"
        _safe(h)
        h.faults.clear(handle)
        _recover_without_jump(h)


def test_heartbeat_loss():
    with rig_and_driver() as h:
        handle = h.faults.heartbeat_loss(h.rig.module.node_id)
        reason = h.wait_fault()
        assert reason.startswith("heartbeat lost: sensor_module (node 10)")
        _safe(h)
        with pytest.raises(DriverFault, match="sensor_module .*heartbeat missing"):
            h.cycle.recover()
        h.faults.clear(handle)
        h.wait_until(lambda: h.bus.module.heartbeat.alive(h.cfg.heartbeat_timeout), what="heartbeat back")
        _recover_without_jump(h)


def test_occasional_dropped_frames_are_counted_not_fatal():
    with rig_and_driver() as h:
        handle = h.faults.drop_frames(cob=h.bus.module.tpdo_layouts[1].cob_id, probability=0.2)
        h.wait_until(lambda: h.faults.rule_hits(handle) >= 20, what="20 dropped frames")
        # The cycle counts a drop when it next checks the feedback, a cycle after the drop.
        h.wait_until(lambda: h.cycle.snapshot().incomplete_cycles >= 20, what="20 incomplete cycles counted")
        snap = h.cycle.snapshot()
        assert snap.state == "RUNNING"
        assert snap.complete_fraction < 1.0


def test_dropped_feedback_of_one_drive_faults_after_the_missed_cycle_limit():
    with rig_and_driver() as h:
        drive = h.bus.drives[3]
        handle = h.faults.drop_frames(cob=drive.tpdo.layout.cob_id)
        reason = h.wait_fault()
        assert reason.startswith(f"feedback lost: load_leg_1 (node 4) TPDO 0x{drive.tpdo.layout.cob_id:X}")
        missed = int(re.search(r"missing for (\d+) consecutive SYNCs", reason).group(1))
        assert missed == h.cfg.feedback_missed_cycles + 1           # the first SYNC beyond the limit
        _safe(h)
        with pytest.raises(DriverFault, match="feedback lost"):
            h.cycle.recover()
        h.faults.clear(handle)
        h.wait_feedback_flowing()
        _recover_without_jump(h)


def test_lost_rpdos_leave_the_drive_holding():
    """Frames from the driver to one drive are lost: it keeps its last target (CSP), and the
    driver's own feedback monitoring keeps running."""
    with rig_and_driver() as h:
        drive = h.bus.vsm_drives[0]
        before = h.model.actuator_positions.copy()
        handle = h.faults.drop_received(cob=drive.rpdo.cob_id)
        h.cycle.command_actuators(before + np.array([0.003, 0.003, 0.0]))
        h.wait_until(lambda: h.faults.rule_hits(handle) >= 30, what="lost RPDOs")
        after = h.model.actuator_positions
        assert abs(after[0] - before[0]) <= POSITION_TOL      # leg 1 got nothing
        assert after[1] > before[1] + 1e-4                    # leg 2 moved


def test_small_delays_are_tolerated_long_delays_fault():
    with rig_and_driver() as h:
        module = h.bus.module.node_id
        small = h.faults.delay_frames(0.0002, node=module)
        h.wait_until(lambda: h.faults.rule_hits(small) >= 50, what="delayed frames")
        assert h.cycle.state == "RUNNING"
        h.faults.clear(small)
        # Much later than the missed-cycle limit (50 cycles = 0.1 s here): as good as lost.
        h.faults.delay_frames(1.0, node=module)
        reason = h.wait_fault()
        assert reason.startswith("feedback lost: sensor_module")
        _safe(h)


def test_stuck_force_sensor_is_caught_by_the_spring_model_cross_check():
    with rig_and_driver() as h:
        handle = h.faults.stick_sensor("leg_force_1")
        q = h.measured().actuator_positions + np.array([0.005, 0.0, 0.0])
        h.command_toward(q, lambda: h.cycle.state == "FAULT", "plausibility fault")
        reason = h.cycle.fault_reason
        assert reason.startswith("leg 1 sensors implausible")
        _safe(h)
        h.faults.clear(handle)
        h.wait_feedback_flowing()
        _recover_without_jump(h)


def test_stuck_pitch_sensor_is_caught_when_the_pose_moves():
    with rig_and_driver() as h:
        h.faults.stick_sensor("pitch_angle")
        h.cycle.command_load(3, leg_targets=[150.0, 150.0])      # both load legs push: pitch changes
        reason = h.wait_fault()
        assert "sensors implausible" in reason
        _safe(h)


def test_sensor_noise_within_tolerance_runs_excessive_noise_faults():
    with rig_and_driver() as h:
        low = h.faults.noisy_sensor("leg_force_2", std=2.0)        # [N] a real load cell
        h.wait_cycles(200)
        assert h.cycle.state == "RUNNING"
        h.faults.clear(low)
        h.faults.noisy_sensor("leg_force_2", std=300.0)           # broken cable / EMI
        reason = h.wait_fault()
        assert reason.startswith("leg 2 ")
        _safe(h)


def test_error_frames_below_and_above_the_threshold():
    with rig_and_driver() as h:
        h.faults.error_frames(h.cfg.error_frames_fault - 2)
        h.wait_until(lambda: h.cycle.snapshot().error_frames_total == h.cfg.error_frames_fault - 2,
                     what="error frames counted")
        h.wait_cycles(5)
        assert h.cycle.state == "RUNNING"
        h.faults.error_frames(2)
        reason = h.wait_fault()
        assert reason == f"bus error: {h.cfg.error_frames_fault} error frames within {h.cfg.error_window:g} s"
        _safe(h)
        h.wait_feedback_flowing()
        _recover_without_jump(h)


def test_bus_off():
    with rig_and_driver(error_window=0.2) as h:
        handle = h.faults.bus_off()
        reason = h.wait_fault()
        assert reason == "bus error: bus-off reported by the CAN controller"
        with pytest.raises(DriverFault, match="cannot recover"):
            h.cycle.recover()
        h.faults.clear(handle)
        # Drives kept their last RPDO (quick stop); once frames pass again they switch off.
        _safe(h)
        h.wait_until(lambda: all(d.heartbeat.alive(h.cfg.heartbeat_timeout) for d in h.bus.devices),
                     what="heartbeats back")
        h.wait_until(lambda: h.bus.clock() - h.bus.errors.bus_off_at > h.cfg.error_window, what="error window")
        h.wait_feedback_flowing()
        _recover_without_jump(h)


def test_cable_pulled():
    with rig_and_driver() as h:
        before = h.model.actuator_positions.copy()
        h.faults.cable_pulled()
        reason = h.wait_fault()
        assert reason.startswith("feedback lost") or reason.startswith("heartbeat lost")
        with pytest.raises(DriverFault, match="cannot recover"):
            h.cycle.recover()
        # The quick stop cannot reach the devices: CSP drives hold their last target.
        assert np.max(np.abs(h.model.actuator_positions - before)) <= POSITION_TOL


def test_node_reboot_requires_reconfiguration():
    with rig_and_driver() as h:
        with h.rig._lock:
            h.rig.drive("vsm_leg_3").boot()                     # power glitch: boot-up, PRE-OPERATIONAL
        reason = h.wait_fault()
        assert "vsm_leg_3 (node 3)" in reason
        h.wait_until(lambda: h.bus.vsm_drives[2].heartbeat.boot_ups > 0, what="boot-up seen")
        with pytest.raises(DriverFault, match="vsm_leg_3 rebooted since configure"):
            h.cycle.recover()


def test_setpoints_are_held_while_the_feedback_is_missing_and_follow_again_after():
    """The measuring module's TPDO lost (the driver's soft limits would predict from a measurement
    the rig has left): after feedback.hold_missed_cycles incomplete SYNCs the VSM setpoints stop
    where they are, the drives hold, and the driver says why; with the feedback back the command
    is followed again (before the feedback-loss fault)."""
    with rig_and_driver() as h:
        start = h.model.actuator_positions.copy()
        target = start + np.array([0.004, -0.004, 0.004])
        h.cycle.command_actuators(target)
        h.wait_until(lambda: np.max(np.abs(h.model.actuator_positions - start)) > 2e-4, what="motion")
        handle = h.faults.drop_frames(cob=h.bus.module.tpdo_layouts[1].cob_id)
        h.wait_until(lambda: any("setpoints held" in w for w in h.cycle.snapshot().warnings), what="the hold")
        held = [d.target for d in h.cycle.snapshot().drives[:3]]
        h.wait_cycles(20)                                  # < feedback_missed_cycles (50 in the harness)
        h.cycle.command_actuators(target)                  # the command keeps coming
        snap = h.cycle.snapshot()
        assert snap.state == "RUNNING" and snap.holding
        assert [d.target for d in snap.drives[:3]] == held
        h.faults.clear(handle)
        h.cycle.command_actuators(target)
        h.wait_until(lambda: np.max(np.abs(h.model.actuator_positions - target)) < 1e-5, what="target reached")
        assert not any("setpoints held" in w for w in h.cycle.snapshot().warnings)
