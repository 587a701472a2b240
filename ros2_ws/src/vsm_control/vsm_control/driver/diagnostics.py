"""/diagnostics of the driver (diagnostic_msgs/DiagnosticStatus): one status for the bus and the
driver, one per drive (state, EMCY, heartbeat), one for the measuring module (freshness, heartbeat).
Levels: ERROR in FAULT or for a lost node, WARN for a degraded but running bus; the message of
every WARN and ERROR says why (the key/value pairs carry the figures behind it).
"""
from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from vsm_control.canbus import cia402
from vsm_control.canbus.busload import BusLoad
from vsm_control.canbus.config import BusConfig

from .snapshot import CycleSnapshot
from .messages import bus_warnings
from .safety import SafetyLimits
from .states import DRIVE_FAULTED, DriverState


def build_diagnostics(snap: CycleSnapshot, cfg: BusConfig, load: BusLoad | None, limits: SafetyLimits,
                      rejected: int = 0, last_rejected: str = "") -> list[DiagnosticStatus]:
    """The driver's statuses for one snapshot of the cycle on the bus `cfg` (`load`: its bus-load check)."""
    out = []
    faulted = snap.state == DriverState.FAULT

    def status(name, hw, level, message, values):
        s = DiagnosticStatus(name=f"vsm_driver: {name}", hardware_id=hw, level=level, message=message)
        s.values = [KeyValue(key=k, value=str(v)) for k, v in values]
        out.append(s)

    reasons = bus_warnings(snap)
    if faulted:
        level, message = DiagnosticStatus.ERROR, f"FAULT: {snap.fault_reason}"
    elif reasons:
        level, message = DiagnosticStatus.WARN, f"{snap.state}: " + "; ".join(reasons)
    else:
        level, message = DiagnosticStatus.OK, str(snap.state)
    status("bus", f"{cfg.interface}:{cfg.channel}", level, message,
           [("driver_state", snap.state), ("fault_reason", snap.fault_reason), ("bitrate", cfg.bitrate),
            ("cycle_period_s", cfg.cycle_period), ("bus_load_fraction", f"{snap.bus_load:.3f}"),
            ("worst_cycle_fraction", f"{load.worst_cycle_fraction:.3f}" if load else "unchecked"),
            ("cycle_complete_fraction", f"{snap.complete_fraction:.4f}"), ("cycles", snap.cycles),
            ("incomplete_cycles", snap.incomplete_cycles), ("overruns", snap.overruns),
            ("error_frames_recent", snap.error_frames_recent), ("error_frames_total", snap.error_frames_total),
            ("send_errors", snap.send_errors), ("holding", snap.holding),
            ("commands_rejected", rejected), ("last_rejected", last_rejected),
            ("soft_limit_clamped", ", ".join(snap.soft_clamps) or "none"),
            ("soft_limit_reason", snap.soft_reason), ("soft_limit_cycles", snap.soft_clamp_cycles),
            ("load_unit_mode", snap.load_mode),
            ("warnings", "; ".join(reasons)),
            ("cycle_cpu_us_median", f"{snap.cycle_cpu[0]:.1f}"), ("cycle_cpu_us_p99", f"{snap.cycle_cpu[1]:.1f}"),
            ("cycle_cpu_share_p99", f"{snap.cycle_cpu[2]:.3f}"), ("sched_policy", snap.sched_policy)])
    for d in snap.drives:
        hb_ok = d.heartbeat_age <= cfg.heartbeat_timeout
        emcy = snap.emcy.get(d.name, "")
        if not hb_ok:
            level, message = DiagnosticStatus.ERROR, (f"heartbeat lost: silent for {d.heartbeat_age:.3f} s "
                                                      f"(timeout {cfg.heartbeat_timeout:g} s)")
        elif d.state in DRIVE_FAULTED:
            level, message = DiagnosticStatus.ERROR, (f"drive in {d.state} (statusword 0x{d.statusword:04X}, "
                                                      f"last EMCY: {emcy or 'none'})")
        elif faulted:
            level, message = DiagnosticStatus.ERROR, f"{d.state} (driver FAULT: {snap.fault_reason})"
        elif snap.enabled and d.state != cia402.OPERATION_ENABLED:
            level, message = DiagnosticStatus.WARN, (f"{d.state} while the driver is enabled "
                                                     "(expected OPERATION ENABLED)")
        else:
            level, message = DiagnosticStatus.OK, d.state
        status(d.name, f"CANopen node {d.node_id}", level, message,
               [("state", d.state), ("statusword", f"0x{d.statusword:04X}"), ("mode_of_operation", d.mode),
                ("last_emcy", emcy or "none"), ("heartbeat_age_s", f"{d.heartbeat_age:.3f}"),
                ("position_m", f"{d.position:.6f}"), ("velocity_m_s", f"{d.velocity:.5f}"),
                ("target", f"{d.target:.6f}")])
    module = cfg.measuring_module
    age = snap.heartbeat_ages.get(module.name, math.inf)
    if age > cfg.heartbeat_timeout:
        level, message = DiagnosticStatus.ERROR, (f"heartbeat lost: silent for {age:.3f} s "
                                                  f"(timeout {cfg.heartbeat_timeout:g} s)")
    elif faulted:
        level, message = DiagnosticStatus.ERROR, f"driver FAULT: {snap.fault_reason}"
    elif snap.sensor_age > limits.stale_sensor_age:
        level, message = DiagnosticStatus.WARN, (f"sensor data {snap.sensor_age * 1e3:.1f} ms old "
                                                 f"(limit {limits.stale_sensor_age * 1e3:g} ms)")
    else:
        level, message = DiagnosticStatus.OK, "sensors fresh"
    values = [("sensor_age_s", f"{snap.sensor_age:.4f}"), ("heartbeat_age_s", f"{age:.3f}"),
              ("last_emcy", snap.emcy.get(module.name, "none"))]
    m = snap.measurement
    if m is not None:
        values += [(f"leg_force_{i + 1}_N", f"{f:.1f}") for i, f in enumerate(m.leg_forces)]
        values += [("pitch_rad", f"{m.pose[0]:.5f}"), ("roll_rad", f"{m.pose[1]:.5f}")]
    status(module.name, f"CANopen node {module.node_id}", level, message, values)
    return out
