"""ROS messages of a cycle snapshot: RigState and sensor_msgs/JointState (also used by bench/bench_driver.py).

RigState carries the calibrated measurement (driver.corrections: forces and pose corrected by the rig
file's calibration section) and `homed` per drive. RigState.bus_state: BUS_FAULT in FAULT, BUS_WARNING
while `bus_warnings` has a reason (the cycle's own warnings, or fewer than WARN_COMPLETE_FRACTION of
the recent cycles complete), else BUS_OK.
Units SI; joint names of urdf/vsm_rig.urdf.
"""
from __future__ import annotations

import math

from sensor_msgs.msg import JointState

from vsm_control.canbus import cia402
from vsm_interfaces.msg import DriveState, RigState

from .snapshot import CycleSnapshot
from .states import DriverState

JOINT_NAMES = ["ankle_pitch", "ankle_roll", "leg_1", "leg_2", "leg_3"]     # urdf/vsm_rig.urdf
NAN3 = [math.nan] * 3
NAN2 = [math.nan] * 2
WARN_COMPLETE_FRACTION = 0.99      # below this share of complete cycles the bus state is WARNING
#: LoadTarget.mode -> RigState.load_unit_mode (a torque command becomes leg forces: LEG_FORCE)
LOAD_UNIT_MODES = {"hold": RigState.LOAD_UNIT_HOLD, "position": RigState.LOAD_UNIT_LEG_POSITION,
                   "force": RigState.LOAD_UNIT_LEG_FORCE}


def bus_warnings(snap: CycleSnapshot) -> list[str]:
    """Why the bus is at WARNING ([] when it is not)."""
    reasons = list(snap.warnings)
    if snap.complete_fraction < WARN_COMPLETE_FRACTION:
        reasons.append(f"complete-cycle fraction {snap.complete_fraction:.3f} below {WARN_COMPLETE_FRACTION:g} "
                       "(some devices' feedback arrived after the next SYNC)")
    return reasons


def bus_state(snap: CycleSnapshot) -> int:
    if snap.state == DriverState.FAULT:
        return RigState.BUS_FAULT
    if snap.complete_fraction < WARN_COMPLETE_FRACTION or snap.warnings:
        return RigState.BUS_WARNING
    return RigState.BUS_OK


def build_joint_state(snap: CycleSnapshot, stamp) -> JointState | None:
    """ankle_pitch, ankle_roll [rad] and leg_1..3 = q_a [m] (urdf/vsm_rig.urdf); effort = leg force [N]."""
    m = snap.measurement
    if m is None:
        return None
    js = JointState()
    js.header.stamp = stamp
    js.name = JOINT_NAMES
    js.position = [float(m.pose[0]), float(m.pose[1])] + [float(v) for v in m.actuator_positions]
    js.velocity = [math.nan, math.nan] + [float(v) for v in snap.actuator_velocities]
    js.effort = [math.nan, math.nan] + [float(v) for v in m.leg_forces]
    return js


def build_rig_state(snap: CycleSnapshot, stamp, msg: RigState | None = None) -> RigState:
    """RigState of a snapshot; pass the previous message to refill it (rclpy serialises on
    publish, so one instance can be reused: message construction is a large part of the cost)."""
    msg = RigState() if msg is None else msg
    msg.header.stamp = stamp
    msg.header.frame_id = "base_link"
    m, est = snap.measurement, snap.spring
    if m is not None:
        msg.actuator_positions = [float(v) for v in m.actuator_positions]
        msg.actuator_velocities = [float(v) for v in snap.actuator_velocities]
        msg.leg_forces = [float(v) for v in m.leg_forces]
        msg.pitch, msg.roll = float(m.pose[0]), float(m.pose[1])
        msg.load_unit_positions = [float(v) for v in m.load_positions] if len(m.load_positions) == 2 else NAN2
        msg.load_unit_forces = [float(v) for v in m.load_forces] if len(m.load_forces) == 2 else NAN2
    else:
        msg.actuator_positions = msg.actuator_velocities = msg.leg_forces = NAN3
        msg.pitch = msg.roll = math.nan
        msg.load_unit_positions = msg.load_unit_forces = NAN2
    msg.spring_deflections = [float(v) for v in est.deflections] if est is not None else NAN3
    msg.chamber_pressures_max = [float(v) for v in est.pressures_max] if est is not None else NAN3
    if len(msg.drives) != len(snap.drives):
        msg.drives = [DriveState() for _ in snap.drives]
    for ds, d in zip(msg.drives, snap.drives):
        ds.name, ds.node_id = d.name, d.node_id
        ds.state = cia402.STATE_CODES.get(d.state, 0)
        ds.statusword, ds.last_emcy_code = d.statusword, d.last_emcy_code
        ds.position, ds.velocity, ds.target = float(d.position), float(d.velocity), float(d.target)
    msg.bus_state = bus_state(snap)
    msg.fault_reason = snap.fault_reason
    msg.enabled = snap.enabled
    msg.holding = snap.holding
    msg.cycle_counter = snap.cycle_counter
    msg.cycle_complete_fraction = float(snap.complete_fraction)
    msg.homed = list(snap.homed) if len(snap.homed) == len(msg.homed) else [False] * len(msg.homed)
    msg.load_unit_mode = LOAD_UNIT_MODES.get(snap.load_mode, RigState.LOAD_UNIT_HOLD)
    msg.soft_limit_clamped = list(snap.soft_clamps)
    msg.soft_limit_reason = snap.soft_reason
    msg.soft_limit_cycles = int(snap.soft_clamp_cycles)
    return msg
