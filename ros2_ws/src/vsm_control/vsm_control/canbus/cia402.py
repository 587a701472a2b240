"""CiA 402 (drives and motion control) objects and the non-blocking state stepping of the driver.

canopen's BaseNode402 changes states by blocking loops with fixed timeouts; with synchronous RPDOs
its setter only changes the mapped value. The driver instead computes, every cycle, the
controlword that moves a drive one transition toward the wanted state from the statusword of the
last TPDO, using canopen's own CiA 402 tables (State402). The simulated drives implement the device
side of the same state machine (vsm_sim.devices).
"""
from __future__ import annotations

from canopen.profiles.p402 import State402

# ---- object dictionary indices (CiA 402 / CiA 301) ---------------------------------------------
ERROR_REGISTER = 0x1001
PRODUCER_HEARTBEAT_TIME = 0x1017
COMMUNICATION_CYCLE_PERIOD = 0x1006
IDENTITY = 0x1018
IDENTITY_VENDOR_ID = 1
IDENTITY_PRODUCT_CODE = 2
ERROR_CODE = 0x603F
CONTROLWORD = 0x6040
STATUSWORD = 0x6041
QUICK_STOP_OPTION_CODE = 0x605A
MODES_OF_OPERATION = 0x6060
MODES_OF_OPERATION_DISPLAY = 0x6061
POSITION_ACTUAL = 0x6064
VELOCITY_ACTUAL = 0x606C
TARGET_TORQUE = 0x6071
MOTOR_RATED_TORQUE = 0x6076
TORQUE_ACTUAL = 0x6077
TARGET_POSITION = 0x607A
HOME_OFFSET = 0x607C              # [counts] position actual value at the home position (CiA 402-2)
SOFTWARE_POSITION_LIMIT = 0x607D
HOMING_METHOD = 0x6098
HOMING_SPEEDS = 0x6099            # sub 1: search for the switch, sub 2: search for zero [counts/s]
HOMING_SPEED_SWITCH = 1
HOMING_SPEED_ZERO = 2
HOMING_ACCELERATION = 0x609A      # [counts/s^2]
SUPPORTED_DRIVE_MODES = 0x6502

# ---- modes of operation (0x6060 / 0x6061) -------------------------------------------------------
MODE_HOMING = 6  # homing mode (HM)
MODE_CSP = 8     # cyclic synchronous position
MODE_CST = 10    # cyclic synchronous torque (leg force on these linear drives)
SUPPORTED_MODE_BIT = {MODE_HOMING: 1 << 5, MODE_CSP: 1 << 7, MODE_CST: 1 << 9}

# ---- homing methods (0x6098, CiA 402-2): home switch without index pulse, the home position at the
# switch edge; the initial direction follows the switch state (active: move off it, inactive: toward it)
HOMING_POSITIVE_SWITCH = 19      # the switch is active on the positive side of its edge (q >= q_switch)
HOMING_NEGATIVE_SWITCH = 21      # active on the negative side (q <= q_switch)
HOMING_METHODS = (HOMING_POSITIVE_SWITCH, HOMING_NEGATIVE_SWITCH)

# ---- states (canopen's names) -------------------------------------------------------------------
NOT_READY_TO_SWITCH_ON = "NOT READY TO SWITCH ON"
SWITCH_ON_DISABLED = "SWITCH ON DISABLED"
READY_TO_SWITCH_ON = "READY TO SWITCH ON"
SWITCHED_ON = "SWITCHED ON"
OPERATION_ENABLED = "OPERATION ENABLED"
QUICK_STOP_ACTIVE = "QUICK STOP ACTIVE"
FAULT_REACTION_ACTIVE = "FAULT REACTION ACTIVE"
FAULT = "FAULT"
UNKNOWN = "UNKNOWN"

#: State numbers of vsm_interfaces/DriveState (STATE_*).
STATE_CODES = {
    UNKNOWN: 0, NOT_READY_TO_SWITCH_ON: 1, SWITCH_ON_DISABLED: 2, READY_TO_SWITCH_ON: 3,
    SWITCHED_ON: 4, OPERATION_ENABLED: 5, QUICK_STOP_ACTIVE: 6, FAULT_REACTION_ACTIVE: 7, FAULT: 8,
}

# ---- controlword commands (CiA 402 table 28) ----------------------------------------------------
CW_DISABLE_VOLTAGE = State402.CW_DISABLE_VOLTAGE      # 0x0000
CW_QUICK_STOP = State402.CW_QUICK_STOP                # 0x0002
CW_SHUTDOWN = State402.CW_SHUTDOWN                    # 0x0006
CW_SWITCH_ON = State402.CW_SWITCH_ON                  # 0x0007
CW_ENABLE_OPERATION = State402.CW_OPERATION_ENABLED   # 0x000F
CW_FAULT_RESET = State402.CW_SWITCH_ON_DISABLED       # 0x0080 (bit 7, acts on the rising edge)
CW_FAULT_RESET_BIT = 0x0080
CW_HOMING_START_BIT = 0x0010     # bit 4 in homing mode: a rising edge starts homing, 0 halts it

#: Controlword that keeps a drive in the state it is in.
HOLD_CONTROLWORD = {
    SWITCH_ON_DISABLED: CW_DISABLE_VOLTAGE,
    READY_TO_SWITCH_ON: CW_SHUTDOWN,
    SWITCHED_ON: CW_SWITCH_ON,
    OPERATION_ENABLED: CW_ENABLE_OPERATION,
    QUICK_STOP_ACTIVE: CW_QUICK_STOP,
    FAULT: CW_DISABLE_VOLTAGE,
    FAULT_REACTION_ACTIVE: CW_DISABLE_VOLTAGE,
    NOT_READY_TO_SWITCH_ON: CW_DISABLE_VOLTAGE,
    UNKNOWN: CW_DISABLE_VOLTAGE,
}

# ---- statusword bits ----------------------------------------------------------------------------
SW_READY_TO_SWITCH_ON = 1 << 0
SW_SWITCHED_ON = 1 << 1
SW_OPERATION_ENABLED = 1 << 2
SW_FAULT = 1 << 3
SW_VOLTAGE_ENABLED = 1 << 4
SW_QUICK_STOP = 1 << 5          # 1 = quick stop NOT active
SW_SWITCH_ON_DISABLED = 1 << 6
SW_WARNING = 1 << 7
SW_REMOTE = 1 << 9
SW_TARGET_REACHED = 1 << 10
SW_INTERNAL_LIMIT = 1 << 11
SW_FOLLOWS_COMMAND = 1 << 12    # CSP/CST: drive follows the command value
SW_HOMING_ATTAINED = 1 << 12    # homing mode: homing completed (the position is referenced)
SW_HOMING_ERROR = 1 << 13       # homing mode: homing failed

#: Statusword state bits (pattern of CiA 402 table 30) the simulated drive reports per state.
STATE_STATUSWORD = {
    NOT_READY_TO_SWITCH_ON: 0x0000,
    SWITCH_ON_DISABLED: SW_SWITCH_ON_DISABLED,
    READY_TO_SWITCH_ON: SW_QUICK_STOP | SW_READY_TO_SWITCH_ON,
    SWITCHED_ON: SW_QUICK_STOP | SW_SWITCHED_ON | SW_READY_TO_SWITCH_ON,
    OPERATION_ENABLED: SW_QUICK_STOP | SW_OPERATION_ENABLED | SW_SWITCHED_ON | SW_READY_TO_SWITCH_ON,
    QUICK_STOP_ACTIVE: SW_OPERATION_ENABLED | SW_SWITCHED_ON | SW_READY_TO_SWITCH_ON,
    FAULT_REACTION_ACTIVE: SW_FAULT | SW_OPERATION_ENABLED | SW_SWITCHED_ON | SW_READY_TO_SWITCH_ON,
    FAULT: SW_FAULT,
}


def state_from_statusword(statusword: int) -> str:
    """CiA 402 state encoded in a statusword (canopen's State402.SW_MASK patterns)."""
    for state, (mask, value) in State402.SW_MASK.items():
        if statusword & mask == value:
            return state
    return UNKNOWN


def controlword_toward(state: str, target: str, previous_controlword: int) -> int:
    """Controlword for this cycle that moves a drive in `state` one transition toward `target`.

    FAULT -> SWITCH ON DISABLED needs a rising edge of the fault-reset bit: if the previous
    controlword already had it set, this returns a controlword without it first.
    """
    if state == target:
        return HOLD_CONTROLWORD.get(state, CW_DISABLE_VOLTAGE)
    if state in (FAULT_REACTION_ACTIVE, NOT_READY_TO_SWITCH_ON, UNKNOWN):
        return CW_DISABLE_VOLTAGE          # automatic transitions: wait
    if state == FAULT:
        if target in (FAULT,):
            return CW_DISABLE_VOLTAGE
        if previous_controlword & CW_FAULT_RESET_BIT:
            return CW_DISABLE_VOLTAGE
        return CW_FAULT_RESET
    if (state, target) in State402.TRANSITIONTABLE:
        return State402.TRANSITIONTABLE[(state, target)]
    if target == QUICK_STOP_ACTIVE:
        # Quick stop is only defined from OPERATION ENABLED; elsewhere the safe equivalent is
        # to leave the power stage off.
        return CW_DISABLE_VOLTAGE
    step = State402.next_state_indirect(state)
    if target == SWITCH_ON_DISABLED:
        step = SWITCH_ON_DISABLED
    return State402.TRANSITIONTABLE.get((state, step), CW_DISABLE_VOLTAGE)
