"""Simulated CiA 402 drive (spindle of a VSM leg or of a load-unit leg): state machine (controlword ->
statusword), cyclic synchronous position (CSP) and torque (CST, leg force on these linear drives),
software position limits, fault with EMCY. Its actual values come from the rig model through
vsm_sim.devices.sim_rig.SimRig.

Position frame (incremental encoder). The drive counts position in a frame of its own:
    position actual [counts] = round((q + position_offset + encoder_offset) / position_scale)
with q the true actuator coordinate [m] (the rig model's), and
  * position_offset [m]: the position counter minus the true coordinate. At power-up it is the
    truth file's imperfections.encoder_offset (vsm_sim.truth): a drive with an incremental encoder
    starts counting wherever the spindle stands. Targets are in the same frame: the model follows
    q_target = target [counts] * position_scale - position_offset, so a drive commanded its own
    reported position holds still. It survives NMT resets (the counter is the drive's hardware
    state, not application state) and changes only by homing (set_homed). 0 on the ideal rig.
  * encoder_offset [m]: fault injection (vsm_sim.faults.encoder_offset), the reported value alone
    is off (today's fault semantics); cleared by an application reset.

Homing (CiA 402-2 homing mode 6 in 0x6060, methods 19/21 of 0x6098: a home switch without index
pulse, active on the positive (19) or negative (21) side of its edge at the true coordinate q_switch,
config/can_bus.yaml devices[].homing.switch_position). In OPERATION ENABLED in mode 6 a rising edge of
controlword bit 4 starts the search: away from the switch when it is active at the start, toward it
when not, at 0x6099:1 (ramped at 0x609A), the spindle following the moving target through the rig
model like a CSP target. When the switch changes state the drive references its counter so that the
position actual value reads the home offset 0x607C there (after homing, home position = home offset):
    set_homed(q_switch)  ->  position_offset = home_offset_counts * position_scale - q_switch,
then returns to the edge at 0x6099:2 and stops. With 0x607C = round(q_switch / position_scale) the
counter equals the true coordinate to the count quantum. Statusword in mode 6: bit 10 target reached
(not searching), bit 12 homing attained (referenced: from the switch edge on, while the drive still
returns to it with bit 10 = 0), bit 13 homing error (the search ran into the drive's software
position limits, or no switch is configured); bit 4 = 0 halts a search (the reference is then lost).
`homed` survives NMT resets and a new master, not a power cycle (a new SimDrive).
"""
from __future__ import annotations

import math

from vsm_control.canbus import cia402
from vsm_control.canbus.config import DeviceConfig
from vsm_control.canbus.devices import emcy_frame
from vsm_control.canbus.scaling import INT16_RANGE

from .device import SimDevice
from .network import SimNetwork

EMCY_GENERIC_ERROR_BIT = 0x01
MODES_WITH_FOLLOWING = (cia402.MODE_CSP, cia402.MODE_CST, cia402.MODE_HOMING)
MODES = MODES_WITH_FOLLOWING
HOMING_WINDOW_COUNTS = 10          # |position - home offset| for "target reached" after the return to the edge


def _cw_command(cw: int) -> str:
    """Device command of a controlword (CiA 402 table 28), fault reset handled separately."""
    if cw & 0x0002 == 0:
        return "disable_voltage"
    if cw & 0x0006 == 0x0002:
        return "quick_stop"
    if cw & 0x0007 == 0x0006:
        return "shutdown"
    if cw & 0x000F == 0x0007:
        return "switch_on"
    if cw & 0x000F == 0x000F:
        return "enable_operation"
    return "none"


_TRANSITIONS = {
    (cia402.SWITCH_ON_DISABLED, "shutdown"): cia402.READY_TO_SWITCH_ON,                 # 2
    (cia402.READY_TO_SWITCH_ON, "switch_on"): cia402.SWITCHED_ON,                      # 3
    (cia402.READY_TO_SWITCH_ON, "enable_operation"): cia402.SWITCHED_ON,               # 3 (then 4)
    (cia402.READY_TO_SWITCH_ON, "disable_voltage"): cia402.SWITCH_ON_DISABLED,         # 7
    (cia402.READY_TO_SWITCH_ON, "quick_stop"): cia402.SWITCH_ON_DISABLED,              # 7
    (cia402.SWITCHED_ON, "enable_operation"): cia402.OPERATION_ENABLED,                # 4
    (cia402.SWITCHED_ON, "shutdown"): cia402.READY_TO_SWITCH_ON,                       # 6
    (cia402.SWITCHED_ON, "disable_voltage"): cia402.SWITCH_ON_DISABLED,                # 10
    (cia402.SWITCHED_ON, "quick_stop"): cia402.SWITCH_ON_DISABLED,                     # 10
    (cia402.OPERATION_ENABLED, "switch_on"): cia402.SWITCHED_ON,                       # 5
    (cia402.OPERATION_ENABLED, "shutdown"): cia402.READY_TO_SWITCH_ON,                 # 8
    (cia402.OPERATION_ENABLED, "disable_voltage"): cia402.SWITCH_ON_DISABLED,          # 9
    (cia402.OPERATION_ENABLED, "quick_stop"): cia402.QUICK_STOP_ACTIVE,                # 11
    (cia402.QUICK_STOP_ACTIVE, "disable_voltage"): cia402.SWITCH_ON_DISABLED,          # 12
    (cia402.QUICK_STOP_ACTIVE, "enable_operation"): cia402.OPERATION_ENABLED,          # 16
}
# objects the drive computes (index -> attribute), read over SDO and mapped into TPDOs
_DYNAMIC_OBJECTS = {
    cia402.STATUSWORD: "statusword", cia402.POSITION_ACTUAL: "position_counts",
    cia402.VELOCITY_ACTUAL: "velocity_counts", cia402.TORQUE_ACTUAL: "torque_actual_counts",
    cia402.MODES_OF_OPERATION_DISPLAY: "mode_display", cia402.MODES_OF_OPERATION: "mode",
    cia402.ERROR_CODE: "error_code", cia402.ERROR_REGISTER: "error_register", cia402.CONTROLWORD: "controlword",
    cia402.TARGET_POSITION: "target_counts", cia402.TARGET_TORQUE: "torque_target_counts",
}
_VOLTAGE_STATES = (cia402.READY_TO_SWITCH_ON, cia402.SWITCHED_ON, cia402.OPERATION_ENABLED,
                   cia402.QUICK_STOP_ACTIVE, cia402.FAULT_REACTION_ACTIVE)


class SimDrive(SimDevice):
    """A CiA 402 drive; its actual values come from the rig model through SimRig."""

    def __init__(self, network: SimNetwork, cfg: DeviceConfig, position_offset: float = 0.0):
        super().__init__(network, cfg)
        self.position_scale = float(cfg.position_scale)   # [m/count]
        #: [m] position counter minus true coordinate (see the module docstring); power-up value
        self.position_offset = float(position_offset)
        #: True when the counter is referenced to the true frame: ideal drives from power-up, drives
        #: with a power-up offset once homed (set_homed)
        self.homed = self.position_offset == 0.0
        self.home_offset_counts = self.od_raw(cia402.HOME_OFFSET)   # 0x607C [counts], applied by set_homed
        self.reset_application()

    def reset_application(self) -> None:
        self.state = cia402.SWITCH_ON_DISABLED     # NOT READY TO SWITCH ON passes at power-on
        self.controlword = 0
        self._applied_controlword = 0
        self.pending: dict[tuple[int, int], int] = {}
        self.mode = int(self.od_raw(cia402.MODES_OF_OPERATION))
        self.mode_display = self.mode
        self._mode_announced = self.mode
        self.target_counts = 0
        self.torque_target_counts = 0
        self.position_counts = 0
        self.torque_actual_counts = 0
        self.velocity_counts = 0
        self.error_code = 0
        self.error_register = 0
        self.fault_latched = False       # the fault condition is present (cleared by the injector)
        self.internal_limit = False
        self.hold_counts: int | None = None
        self.encoder_offset = 0.0        # [m] fault injection: a slipped / miscounted encoder
        # Parameters the cycle uses, cached from the object dictionary (refreshed on SDO writes).
        self.rated_force_mn = self.od_raw(cia402.MOTOR_RATED_TORQUE)
        self.position_limit_counts = [self.od_raw(cia402.SOFTWARE_POSITION_LIMIT, 1),
                                      self.od_raw(cia402.SOFTWARE_POSITION_LIMIT, 2)]
        self.homing_method = self.od_raw(cia402.HOMING_METHOD)
        self.homing_speeds = [self.od_raw(cia402.HOMING_SPEEDS, 1), self.od_raw(cia402.HOMING_SPEEDS, 2)]
        self.homing_acceleration = self.od_raw(cia402.HOMING_ACCELERATION)      # [counts/s^2]
        self.homing_active = False
        self.homing_error = False
        self._homing_phase = ""           # "search" | "return" | "settle" while homing_active
        self._homing_target: float | None = None     # [m] true coordinate followed in mode 6
        self._homing_velocity = 0.0       # [m/s] signed, ramped
        self._homing_start_active = False
        self._true_position = math.nan    # [m] the rig model's coordinate at the last sample

    # -- the rig side --
    @property
    def power_stage_following(self) -> bool:
        """True when the drive follows its target (OPERATION ENABLED in CSP/CST)."""
        return self.state == cia402.OPERATION_ENABLED and self.mode in MODES_WITH_FOLLOWING

    def update_actual(self, position_m: float, force_n: float | None, velocity_m_s: float) -> None:
        self._true_position = float(position_m)
        self.position_counts = int(round((position_m + self.position_offset + self.encoder_offset)
                                         / self.position_scale))
        self.velocity_counts = int(round(velocity_m_s / self.position_scale))
        if force_n is not None and self.cfg.force_scale is not None:
            self.torque_actual_counts = min(max(round(force_n / self.force_scale_now()), INT16_RANGE[0]),
                                            INT16_RANGE[1])
        if not self.power_stage_following:
            self.hold_counts = None

    def force_scale_now(self) -> float:
        """[N per mille]: rated force from 0x6076 (mN) as the driver configured it."""
        return self.rated_force_mn * 1e-3 / 1000.0

    def position_target_m(self) -> float:
        """True coordinate [m] the drive holds or follows (software limits applied in counts)."""
        if self.power_stage_following and self.mode == cia402.MODE_HOMING:
            if self._homing_target is None:
                self._homing_target = self._hold_position_m()
            return self._homing_target
        if self.power_stage_following and self.mode == cia402.MODE_CSP:
            lo, hi = self.position_limit_counts
            target = min(max(self.target_counts, lo), hi)
            self.internal_limit = target != self.target_counts
            return target * self.position_scale - self.position_offset
        if self.hold_counts is None:
            self.hold_counts = self.position_counts
        return self.hold_counts * self.position_scale - self.position_offset

    def _hold_position_m(self) -> float:
        q = self._true_position
        return q if math.isfinite(q) else self.position_counts * self.position_scale - self.position_offset

    # -- homing (mode 6, see the module docstring) --
    def switch_active(self, q: float) -> bool:
        """The home switch's state at true coordinate q [m] (method 19: active for q >= q_switch)."""
        q_switch = self.cfg.switch_position
        return q >= q_switch if self.homing_method == cia402.HOMING_POSITIVE_SWITCH else q <= q_switch

    def _start_homing(self) -> None:
        self.homing_error = False
        self.homed = False                    # the reference is re-established at the switch edge
        if self.cfg.switch_position is None or self.homing_method not in cia402.HOMING_METHODS:
            self.homing_error = True           # nothing to search for
            return
        q = self._hold_position_m()
        self._homing_target = q
        self._homing_start_active = self.switch_active(q)
        self._homing_velocity = 0.0
        self.homing_active = True
        self._homing_phase = "search"

    def _halt_homing(self) -> None:
        self.homing_active = False
        self._homing_phase = ""
        self._homing_target = self._hold_position_m()

    def _ramp(self, toward: float, dt: float) -> float:
        a = self.homing_acceleration * self.position_scale
        v = self._homing_velocity
        v = min(v + a * dt, toward) if toward > v else max(v - a * dt, toward)
        self._homing_velocity = v
        return v

    def _homing_step(self, dt: float) -> None:
        """One SYNC of the search: the target moves, the switch is watched (true coordinates)."""
        scale = self.position_scale
        if self._homing_phase == "search":
            forward = self._homing_start_active != (self.homing_method == cia402.HOMING_POSITIVE_SWITCH)
            speed = self.homing_speeds[0] * scale
            target = self._homing_target + self._ramp(speed if forward else -speed, dt) * dt
            lo, hi = (c * scale - self.position_offset for c in self.position_limit_counts)
            if not lo <= target <= hi:
                self.homing_error = True      # ran into the end of travel without finding the switch
                self._halt_homing()
                return
            self._homing_target = target
            if self.switch_active(self._true_position) != self._homing_start_active:
                self.set_homed(self.cfg.switch_position)
                self._homing_velocity = 0.0
                self._homing_phase = "return"
        elif self._homing_phase == "return":
            q_switch = self.cfg.switch_position
            gap = q_switch - self._homing_target
            speed = self.homing_speeds[1] * scale
            step = abs(self._ramp(speed, dt)) * dt
            if abs(gap) <= step:
                self._homing_target = q_switch
                self._homing_phase = "settle"
            else:
                self._homing_target += math.copysign(step, gap)
        elif abs(self.position_counts - self.home_offset_counts) <= HOMING_WINDOW_COUNTS:
            self.homing_active = False
            self._homing_phase = ""

    def set_homed(self, switch_position_m: float) -> None:
        """Homing done with the home switch at true coordinate `switch_position_m` [m]: the counter
        now reads the home offset (home_offset_counts, 0x607C) there (module docstring). The counts
        already reported and a held position move with the frame, so the spindle does not; a CSP
        target in the old frame is the master's to re-read (as on a real drive after homing)."""
        new_offset = self.home_offset_counts * self.position_scale - float(switch_position_m)
        shift = int(round((new_offset - self.position_offset) / self.position_scale))
        self.position_offset = new_offset
        self.position_counts += shift
        if self.hold_counts is not None:
            self.hold_counts += shift
        self.homed = True

    def force_target_n(self) -> float:
        return self.torque_target_counts * self.force_scale_now()

    # -- faults --
    def inject_fault(self, emcy_code: int, error_register: int = EMCY_GENERIC_ERROR_BIT) -> None:
        """Drive fault (e.g. 0x2310 overcurrent): FAULT REACTION ACTIVE, EMCY, then FAULT."""
        self.fault_latched = True
        self.error_code = emcy_code
        self.error_register = error_register
        self.state = cia402.FAULT_REACTION_ACTIVE
        self.send(0x80 + self.node_id, emcy_frame(emcy_code, error_register))

    def clear_fault_condition(self) -> None:
        """The cause is gone; a fault reset (controlword bit 7 edge) can now clear the FAULT."""
        self.fault_latched = False

    # -- PDO / SDO --
    def on_rpdo(self, values: dict[tuple[int, int], int], synchronous: bool) -> None:
        if synchronous:
            self.pending.update(values)        # applied at the next SYNC
        else:
            self._apply(values)

    def _apply(self, values: dict[tuple[int, int], int]) -> None:
        for (index, _sub), value in values.items():
            if index == cia402.TARGET_POSITION:
                self.target_counts = value
            elif index == cia402.TARGET_TORQUE:
                self.torque_target_counts = value
            elif index == cia402.MODES_OF_OPERATION:
                self._set_mode(value)
        if (cia402.CONTROLWORD, 0) in values:
            self.apply_controlword(values[(cia402.CONTROLWORD, 0)])

    def _set_mode(self, mode: int) -> None:
        if mode in MODES and mode != self.mode:
            self.mode = mode
            self.hold_counts = None
            self._homing_target = None
            self.homing_active = False
            self._homing_phase = ""
        self.mode_display = self.mode

    def apply_sync(self) -> None:
        """SYNC: apply the RPDO values received since the previous SYNC; finish automatic transitions."""
        if self.state == cia402.FAULT_REACTION_ACTIVE:
            self.state = cia402.FAULT                  # transition 14 (reaction done: power off)
        pending, self.pending = self.pending, {}
        if pending:
            self._apply(pending)
        elif self.state != cia402.FAULT:
            self.apply_controlword(self.controlword)   # a held controlword keeps acting (3+4)
        if self.homing_active:
            if self.state != cia402.OPERATION_ENABLED or self.mode != cia402.MODE_HOMING:
                self._halt_homing()                   # quick stop, disable, mode change: the search stops
            else:
                self._homing_step(self.od_raw(cia402.COMMUNICATION_CYCLE_PERIOD) * 1e-6)

    def apply_controlword(self, cw: int) -> None:
        previous = self._applied_controlword
        self.controlword = cw
        self._applied_controlword = cw
        if self.state == cia402.FAULT:
            if cw & cia402.CW_FAULT_RESET_BIT and not previous & cia402.CW_FAULT_RESET_BIT \
                    and not self.fault_latched:
                self.state = cia402.SWITCH_ON_DISABLED                     # transition 15
                self.error_code = 0
                self.error_register = 0
                self.send(0x80 + self.node_id, emcy_frame(0x0000, 0))      # EMCY error reset
            return
        if self.state in (cia402.FAULT_REACTION_ACTIVE, cia402.NOT_READY_TO_SWITCH_ON):
            return
        new = _TRANSITIONS.get((self.state, _cw_command(cw)))
        was_enabled = self.state == cia402.OPERATION_ENABLED
        if new is not None:
            if new == cia402.OPERATION_ENABLED and not was_enabled:
                self.hold_counts = None
                self._homing_target = None
            self.state = new
        if self.mode == cia402.MODE_HOMING and was_enabled and self.state == cia402.OPERATION_ENABLED:
            start = cw & cia402.CW_HOMING_START_BIT
            if start and not previous & cia402.CW_HOMING_START_BIT:
                self._start_homing()
            elif not start and self.homing_active:
                self._halt_homing()

    def _on_sdo_write(self, index: int, subindex: int, od, data: bytes) -> None:
        value = od.decode_raw(data)
        if index == cia402.CONTROLWORD:
            self.apply_controlword(value)
        elif index == cia402.MODES_OF_OPERATION:
            self._set_mode(value)
        elif index == cia402.TARGET_POSITION:
            self.target_counts = value
        elif index == cia402.TARGET_TORQUE:
            self.torque_target_counts = value
        elif index == cia402.MOTOR_RATED_TORQUE:
            self.rated_force_mn = value
        elif index == cia402.SOFTWARE_POSITION_LIMIT and subindex in (1, 2):
            self.position_limit_counts[subindex - 1] = value
        elif index == cia402.HOMING_METHOD:
            self.homing_method = value
        elif index == cia402.HOME_OFFSET:
            self.home_offset_counts = value
        elif index == cia402.HOMING_SPEEDS and subindex in (1, 2):
            self.homing_speeds[subindex - 1] = value
        elif index == cia402.HOMING_ACCELERATION:
            self.homing_acceleration = value

    @property
    def statusword(self) -> int:
        sw = cia402.STATE_STATUSWORD[self.state] | cia402.SW_REMOTE
        if self.state in _VOLTAGE_STATES:
            sw |= cia402.SW_VOLTAGE_ENABLED
        if self.mode == cia402.MODE_HOMING:
            # CiA 402-2 homing bits (reported in every power state, so a master can read them by SDO)
            if not self.homing_active:
                sw |= cia402.SW_TARGET_REACHED
            if self.homed:
                sw |= cia402.SW_HOMING_ATTAINED
            if self.homing_error:
                sw |= cia402.SW_HOMING_ERROR
        elif self.power_stage_following:
            sw |= cia402.SW_FOLLOWS_COMMAND
        if self.internal_limit:
            sw |= cia402.SW_INTERNAL_LIMIT
        return sw

    def dynamic_value(self, index: int, subindex: int) -> int | None:
        attribute = _DYNAMIC_OBJECTS.get(index)
        return None if attribute is None else getattr(self, attribute)

    def transmit_event_tpdos(self) -> None:
        """Event-driven TPDOs (modes of operation display) when their value changed."""
        if not self.operational or self.silent or self.mode_display == self._mode_announced:
            return
        for layout, trans_type in self.tpdos:
            if trans_type > 240 and any(o.index == cia402.MODES_OF_OPERATION_DISPLAY for o in layout.objects):
                self.send_tpdo(layout)
        self._mode_announced = self.mode_display


