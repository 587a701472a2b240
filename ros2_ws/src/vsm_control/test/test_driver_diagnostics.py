"""/diagnostics and RigState.bus_state of a cycle snapshot (vsm_control.driver.diagnostics, .messages):
every WARN and ERROR message says why, with the figure behind it. No bus: snapshots built here."""
from __future__ import annotations

import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus

from vsm_control.canbus import cia402
from vsm_control.canbus.busload import compute_bus_load
from vsm_control.canbus.config import load_bus_config
from vsm_control.driver.snapshot import CycleSnapshot, DriveStatus
from vsm_control.driver.diagnostics import build_diagnostics
from vsm_control.driver.messages import WARN_COMPLETE_FRACTION, bus_state
from vsm_control.driver.safety import Measurement, load_safety_limits
from vsm_control.driver.states import DriverState
from vsm_interfaces.msg import RigState

CFG = load_bus_config()
LOAD = compute_bus_load(CFG)
LIMITS = load_safety_limits()


def snapshot(state=DriverState.RUNNING, complete=1.0, warnings=(), drive_state=cia402.OPERATION_ENABLED,
             heartbeat_age=0.01, sensor_age=0.002, fault_reason="") -> CycleSnapshot:
    drives = tuple(DriveStatus(d.name, d.node_id, drive_state, 0x1637, 0, 0.3, 0.0, 0.3, heartbeat_age, 8)
                   for d in CFG.drives)
    m = Measurement(np.full(3, 0.3), np.zeros(3), np.zeros(2), np.full(2, 0.2), np.zeros(2))
    return CycleSnapshot(
        stamp=1.0, cycle_counter=1000, state=state, fault_reason=fault_reason, enabled=state == DriverState.RUNNING,
        holding=True, measurement=m, spring=None, actuator_velocities=np.zeros(3), drives=drives, load_mode="hold",
        complete_fraction=complete, incomplete_cycles=27, cycles=1000, overruns=0, sensor_age=sensor_age,
        heartbeat_ages={d.name: heartbeat_age for d in CFG.devices}, emcy={}, error_frames_recent=0,
        error_frames_total=0, send_errors=0, bus_load=LOAD.load_fraction, warnings=tuple(warnings))


def statuses(snap) -> dict[str, DiagnosticStatus]:
    return {s.name.removeprefix("vsm_driver: "): s for s in build_diagnostics(snap, CFG, LOAD, LIMITS)}


def values(status: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def test_healthy_running_rig_is_ok_everywhere():
    out = statuses(snapshot())
    assert len(out) == 7 and all(s.level == DiagnosticStatus.OK for s in out.values())
    assert out["bus"].message == "RUNNING" and values(out["bus"])["warnings"] == ""
    assert bus_state(snapshot()) == RigState.BUS_OK


def test_incomplete_cycles_warn_with_the_fraction_and_its_threshold():
    snap = snapshot(complete=0.946)
    bus = statuses(snap)["bus"]
    assert bus.level == DiagnosticStatus.WARN and bus_state(snap) == RigState.BUS_WARNING
    assert bus.message.startswith("RUNNING: complete-cycle fraction 0.946 below 0.99")
    assert "0.946" in values(bus)["warnings"] and values(bus)["cycle_complete_fraction"] == "0.9460"
    assert WARN_COMPLETE_FRACTION == 0.99


def test_cycle_warnings_are_the_message():
    bus = statuses(snapshot(warnings=("command watchdog: no ActuatorCommand for 0.250 s, holding",)))["bus"]
    assert bus.level == DiagnosticStatus.WARN
    assert bus.message == "RUNNING: command watchdog: no ActuatorCommand for 0.250 s, holding"


def test_fault_is_an_error_with_the_reason_on_every_device():
    out = statuses(snapshot(state=DriverState.FAULT, fault_reason="EMCY from load_leg_2 (node 5): motor blocked"))
    assert all(s.level == DiagnosticStatus.ERROR for s in out.values())
    assert out["bus"].message == "FAULT: EMCY from load_leg_2 (node 5): motor blocked"
    assert all("motor blocked" in s.message for s in out.values())


def test_drive_and_sensor_problems_say_why():
    out = statuses(snapshot(drive_state=cia402.SWITCHED_ON))
    assert out["vsm_leg_1"].level == DiagnosticStatus.WARN
    assert out["vsm_leg_1"].message == "SWITCHED ON while the driver is enabled (expected OPERATION ENABLED)"
    out = statuses(snapshot(drive_state=cia402.FAULT))
    assert out["load_leg_1"].level == DiagnosticStatus.ERROR
    assert out["load_leg_1"].message == "drive in FAULT (statusword 0x1637, last EMCY: none)"
    out = statuses(snapshot(heartbeat_age=0.75))
    assert out["vsm_leg_2"].message == f"heartbeat lost: silent for 0.750 s (timeout {CFG.heartbeat_timeout:g} s)"
    assert out["sensor_module"].level == DiagnosticStatus.ERROR and "silent for 0.750 s" in out["sensor_module"].message
    out = statuses(snapshot(sensor_age=0.0234))
    assert out["sensor_module"].level == DiagnosticStatus.WARN
    assert out["sensor_module"].message == f"sensor data 23.4 ms old (limit {LIMITS.stale_sensor_age * 1e3:g} ms)"


@pytest.mark.parametrize("snap", [snapshot(complete=0.5), snapshot(drive_state=cia402.FAULT),
                                  snapshot(heartbeat_age=math.inf), snapshot(sensor_age=1.0),
                                  snapshot(state=DriverState.FAULT, fault_reason="x")])
def test_no_warn_or_error_message_is_a_bare_state(snap):
    for s in statuses(snap).values():
        if s.level != DiagnosticStatus.OK:
            assert s.message not in [str(v) for v in DriverState] + list(cia402.STATE_CODES), s
            assert "np.float64" not in s.message
