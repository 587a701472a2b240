"""Fault detection of one cycle as a pure function of what the cycle observed (no bus needed).

The cycle fills a `FeedbackView` (bus health, each device's heartbeat and EMCY, each drive's
CiA 402 state, feedback loss) and `detect_fault` returns the first reason to fault, in order of
severity: the bus itself, heartbeats and EMCY, the drives, lost feedback. The measured limits
(500 N, 10 bar, strokes, pose, sensor cross-check) come after, from vsm_control.driver.safety's
FeedbackMonitor, which keeps counters and so stays outside this function.
Times are monotonic seconds.
"""
from __future__ import annotations

from typing import NamedTuple

from vsm_control.canbus import cia402
from vsm_control.canbus.config import BusConfig
from vsm_control.canbus.devices import EmcyRecord

from .states import DRIVE_FAULTED, DriverState


class DeviceHealth(NamedTuple):
    name: str
    node_id: int
    heartbeat_age: float             # [s] since the last heartbeat (inf: none yet)
    emcy: EmcyRecord | None          # the active EMCY (None: none, or reset by code 0x0000)


class DriveHealth(NamedTuple):
    name: str
    node_id: int
    state: str                       # CiA 402 state of the last TPDO
    statusword: int
    rebooted: bool                   # boot-up message since the drives were last enabled


class FeedbackView(NamedTuple):
    bus_off: bool                    # the CAN controller reported bus-off
    receive_error: str | None        # why the receive thread stopped; None while it runs
    send_error: str                  # the last failed send ("" if none)
    error_frames_recent: int         # error frames within cfg.error_window
    check_heartbeats: bool           # False right after a stall of the driver process (grace)
    devices: tuple[DeviceHealth, ...]
    drives: tuple[DriveHealth, ...]
    stale_feedback: str              # the first lost cyclic TPDO, as a reason ("" if none)
    has_measurement: bool            # every sensor channel has delivered


def detect_fault(view: FeedbackView, cfg: BusConfig, state: DriverState) -> str:
    """The first reason to fault in driver state `state`, or "" (see the module docstring)."""
    if view.bus_off:
        return "bus error: bus-off reported by the CAN controller"
    if view.receive_error is not None:
        return f"bus error: receive thread stopped ({view.receive_error})"
    if view.send_error:
        return f"bus error: send failed ({view.send_error})"
    if view.error_frames_recent >= cfg.error_frames_fault:
        return f"bus error: {view.error_frames_recent} error frames within {cfg.error_window:g} s"
    for dev in view.devices:
        if view.check_heartbeats and not dev.heartbeat_age <= cfg.heartbeat_timeout:
            return (f"heartbeat lost: {dev.name} (node {dev.node_id}) silent for "
                    f"{dev.heartbeat_age:.3f} s (timeout {cfg.heartbeat_timeout:g} s)")
        if dev.emcy is not None:
            e = dev.emcy
            return f"EMCY from {dev.name} (node {dev.node_id}): {e.description}, error register 0x{e.register:02X}"
    for d in view.drives:
        if d.rebooted and state in (DriverState.RUNNING, DriverState.ENABLING, DriverState.RECOVERING):
            return f"{d.name} (node {d.node_id}) rebooted (boot-up message)"
        if d.state in DRIVE_FAULTED and state != DriverState.RECOVERING:
            return f"drive fault: {d.name} (node {d.node_id}) in {d.state}, statusword 0x{d.statusword:04X}"
        if state == DriverState.RUNNING and d.state != cia402.OPERATION_ENABLED:
            return f"drive {d.name} left OPERATION ENABLED (now {d.state})"
    if view.stale_feedback:
        return view.stale_feedback
    if not view.has_measurement:
        return "no sensor feedback"
    return ""
