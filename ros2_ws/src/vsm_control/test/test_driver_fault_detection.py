"""Fault detection as a pure function of a feedback view (vsm_control.driver.fault_detection):
each cause gives its reason, in order of severity, in the driver states where it applies. No bus."""
from __future__ import annotations

import pytest

from vsm_control.canbus import cia402
from vsm_control.canbus.config import load_bus_config
from vsm_control.canbus.devices import EmcyRecord
from vsm_control.driver.fault_detection import DeviceHealth, DriveHealth, FeedbackView, detect_fault
from vsm_control.driver.states import DriverState

S = DriverState
CFG = load_bus_config()
DRIVES = ("vsm_leg_1", "vsm_leg_2", "vsm_leg_3", "load_leg_1", "load_leg_2")


def view(**changes) -> FeedbackView:
    """A healthy rig: every heartbeat 10 ms old, no EMCY, every drive OPERATION ENABLED."""
    healthy = FeedbackView(
        bus_off=False, receive_error=None, send_error="", error_frames_recent=0, check_heartbeats=True,
        devices=tuple(DeviceHealth(d.name, d.node_id, 0.01, None) for d in CFG.devices),
        drives=tuple(DriveHealth(d.name, d.node_id, cia402.OPERATION_ENABLED, 0x1637, False) for d in CFG.drives),
        stale_feedback="", has_measurement=True)
    return healthy._replace(**changes)


def with_drive(i: int, **changes) -> tuple[DriveHealth, ...]:
    drives = list(view().drives)
    drives[i] = drives[i]._replace(**changes)
    return tuple(drives)


def with_device(i: int, **changes) -> tuple[DeviceHealth, ...]:
    devices = list(view().devices)
    devices[i] = devices[i]._replace(**changes)
    return tuple(devices)


def test_a_healthy_rig_has_no_fault_in_any_state():
    assert tuple(d.name for d in view().drives) == DRIVES
    for state in (S.ENABLING, S.RUNNING, S.RECOVERING, S.DISABLING, S.DISABLED):
        assert detect_fault(view(), CFG, state) == ""


@pytest.mark.parametrize("changes, reason", [
    (dict(bus_off=True), "bus error: bus-off reported by the CAN controller"),
    (dict(receive_error="OSError: gone"), "bus error: receive thread stopped (OSError: gone)"),
    (dict(send_error="CanOperationError: tx full"), "bus error: send failed (CanOperationError: tx full)"),
    (dict(error_frames_recent=CFG.error_frames_fault), f"bus error: {CFG.error_frames_fault} error frames within"),
    (dict(devices=with_device(5, heartbeat_age=CFG.heartbeat_timeout + 0.001)),
     "heartbeat lost: sensor_module (node 10) silent for"),
    (dict(devices=with_device(1, emcy=EmcyRecord(0x7121, 0x81, b"", 0.0))), "EMCY from vsm_leg_2 (node 2)"),
    (dict(drives=with_drive(4, state=cia402.FAULT, statusword=0x0008)),
     "drive fault: load_leg_2 (node 5) in FAULT, statusword 0x0008"),
    (dict(drives=with_drive(0, state=cia402.SWITCHED_ON)), "drive vsm_leg_1 left OPERATION ENABLED (now SWITCHED ON)"),
    (dict(drives=with_drive(2, rebooted=True)), "vsm_leg_3 (node 3) rebooted (boot-up message)"),
    (dict(stale_feedback="feedback lost: x"), "feedback lost: x"),
    (dict(has_measurement=False), "no sensor feedback"),
])
def test_each_cause_gives_its_reason_while_running(changes, reason):
    assert detect_fault(view(**changes), CFG, S.RUNNING).startswith(reason)


def test_the_most_severe_cause_is_reported_first():
    everything = view(bus_off=True, send_error="x", devices=with_device(0, heartbeat_age=9.0),
                      drives=with_drive(0, state=cia402.FAULT), stale_feedback="feedback lost: y",
                      has_measurement=False)
    assert detect_fault(everything, CFG, S.RUNNING).startswith("bus error: bus-off")
    assert detect_fault(everything._replace(bus_off=False), CFG, S.RUNNING).startswith("bus error: send failed")
    no_bus_problem = everything._replace(bus_off=False, send_error="")
    assert detect_fault(no_bus_problem, CFG, S.RUNNING).startswith("heartbeat lost: vsm_leg_1")
    # Right after a stall of the driver process the heartbeat ages are not judged (grace).
    assert detect_fault(no_bus_problem._replace(check_heartbeats=False), CFG, S.RUNNING).startswith("drive fault")


def test_state_dependent_checks():
    faulted, rebooted, off = (view(drives=with_drive(1, state=cia402.FAULT)), view(drives=with_drive(1, rebooted=True)),
                              view(drives=with_drive(1, state=cia402.SWITCH_ON_DISABLED)))
    # Recovering resets the drives' faults: a drive in FAULT is expected then.
    assert detect_fault(faulted, CFG, S.RECOVERING) == ""
    assert detect_fault(faulted, CFG, S.DISABLING).startswith("drive fault: vsm_leg_2")
    # A reboot matters while the drives are (being) enabled, not while they are switched off.
    for state in (S.RUNNING, S.ENABLING, S.RECOVERING):
        assert detect_fault(rebooted, CFG, state).startswith("vsm_leg_2 (node 2) rebooted")
    assert detect_fault(rebooted, CFG, S.DISABLING) == ""
    # Only RUNNING requires every drive OPERATION ENABLED.
    assert detect_fault(off, CFG, S.RUNNING).startswith("drive vsm_leg_2 left OPERATION ENABLED")
    assert detect_fault(off, CFG, S.ENABLING) == "" and detect_fault(off, CFG, S.DISABLED) == ""
