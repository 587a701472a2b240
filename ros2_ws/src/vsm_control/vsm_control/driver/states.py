"""The driver's states and their transitions: plain data and pure functions, no bus, no thread.

  IDLE ──start──> DISABLED ──enable──> ENABLING ──drives_enabled──> RUNNING
  RUNNING / ENABLING / RECOVERING / HOMING ──disable──> DISABLING ──drives_off──> DISABLED
  any state ──fault──> FAULT ──recover──> RECOVERING ──fault_cleared──> ENABLING
  any state ──stop──> IDLE
  DISABLED ──home──> HOMING ──homing_done──> DISABLED           (commissioning: driver.homing)
  DISABLED ──tare──> TARE ──tare_done──> DISABLED               (commissioning: driver.tare)

HOMING: one drive searches its home switch (CiA 402 homing mode), every other drive is off; the
drives may be powered, so a detected problem latches FAULT. TARE: every drive off (as DISABLED), the
rig in its workshop fixtures (vented springs, detached control unit, pinned ankle): the spring-model
cross-check of the sensors is not evaluated (the fixture makes it wrong by design); it is entered and
left explicitly, and left only when the full check passes again.

FAULT is stop category 1: every drive quick-stops, then its voltage is switched off; it is left
only by recover() (the operator's decision), never by itself. The states are str-valued, so
RigState, /diagnostics and log lines show them as before ("RUNNING", ...).

`drive_target` is the CiA 402 state each drive is stepped toward in one cycle of a driver state
(vsm_control.canbus.cia402.controlword_toward computes the controlword of that step).
"""
from __future__ import annotations

from enum import StrEnum

from vsm_control.canbus import cia402


class DriverFault(RuntimeError):
    """The driver is (or went) into FAULT, or a request cannot be carried out; the message is the reason."""


class DriverState(StrEnum):
    IDLE = "IDLE"                  # no cycle thread
    DISABLED = "DISABLED"          # cycle running, power stages off, targets follow the measurement
    ENABLING = "ENABLING"          # stepping every drive to OPERATION ENABLED
    RUNNING = "RUNNING"            # every drive enabled, commands accepted
    DISABLING = "DISABLING"        # quick stop, then voltage off (deactivate)
    FAULT = "FAULT"                # fault reaction (quick stop, voltage off); latched until recover
    RECOVERING = "RECOVERING"      # fault reset of the drives, then the enable sequence
    HOMING = "HOMING"              # one drive homes (CiA 402 homing mode), the others off
    TARE = "TARE"                  # commissioning: drives off, rig in its tare fixtures


class Event(StrEnum):
    START = "start"                      # the cycle thread starts
    STOP = "stop"                        # the cycle thread stops
    ENABLE = "enable"                    # enable() requested
    DRIVES_ENABLED = "drives_enabled"    # every drive reports OPERATION ENABLED
    DISABLE = "disable"                  # disable() requested
    DRIVES_OFF = "drives_off"            # every drive reports SWITCH ON DISABLED (or FAULT)
    FAULT = "fault"                      # a fault was detected or injected
    RECOVER = "recover"                  # recover() accepted (the fault's causes are gone)
    FAULT_CLEARED = "fault_cleared"      # recovering: no drive in FAULT any more
    HOME = "home"                        # a drive's homing started
    HOMING_DONE = "homing_done"          # that drive homed and switched off again
    TARE = "tare"                        # the tare state requested
    TARE_DONE = "tare_done"              # the tare state left


S = DriverState
_RUNNING_OR_STARTING = (S.ENABLING, S.RUNNING, S.RECOVERING)
TRANSITIONS: dict[tuple[DriverState, Event], DriverState] = {
    (S.IDLE, Event.START): S.DISABLED,
    **{(s, Event.STOP): S.IDLE for s in S},
    **{(s, Event.FAULT): S.FAULT for s in S if s != S.FAULT},
    **{(s, Event.ENABLE): S.ENABLING for s in S if s not in (S.IDLE, S.FAULT, S.HOMING, S.TARE)},
    (S.ENABLING, Event.DRIVES_ENABLED): S.RUNNING,
    **{(s, Event.DISABLE): S.DISABLING for s in _RUNNING_OR_STARTING + (S.DISABLING, S.HOMING)},
    (S.DISABLING, Event.DRIVES_OFF): S.DISABLED,
    (S.FAULT, Event.RECOVER): S.RECOVERING,
    (S.RECOVERING, Event.FAULT_CLEARED): S.ENABLING,
    (S.DISABLED, Event.HOME): S.HOMING,
    (S.HOMING, Event.HOMING_DONE): S.DISABLED,
    (S.DISABLED, Event.TARE): S.TARE,
    (S.TARE, Event.TARE_DONE): S.DISABLED,
}

#: States in which the drives may be powered: a detected problem latches FAULT.
SUPERVISED = frozenset((S.ENABLING, S.RUNNING, S.RECOVERING, S.DISABLING, S.HOMING))
#: Drive states in which a drive's power stage is off.
DRIVE_OFF = (cia402.SWITCH_ON_DISABLED, cia402.FAULT)
DRIVE_FAULTED = (cia402.FAULT, cia402.FAULT_REACTION_ACTIVE)


def transition(state: DriverState, event: Event) -> DriverState:
    """The state after `event` in `state`; DriverFault if the event is not allowed there."""
    try:
        return TRANSITIONS[(state, event)]
    except KeyError:
        raise DriverFault(f"{event} not allowed in driver state {state}") from None


def drive_target(state: DriverState, drive_state: str, stopped_long_enough: bool) -> str:
    """The CiA 402 state a drive in `drive_state` is stepped toward in one cycle of `state`.

    ENABLING / RUNNING: OPERATION ENABLED. FAULT / DISABLING: quick stop held for
    `quick_stop_hold` (`stopped_long_enough` once it has passed), then voltage off; a drive that
    faulted by itself stays in FAULT. RECOVERING (drives still faulted): fault reset toward
    SWITCH ON DISABLED. DISABLED / IDLE / TARE: power stage off (HOMING: driver.homing steps its drive)."""
    if state in (S.ENABLING, S.RUNNING):
        return cia402.OPERATION_ENABLED
    if state in (S.FAULT, S.DISABLING):
        if drive_state in (cia402.OPERATION_ENABLED, cia402.QUICK_STOP_ACTIVE) and not stopped_long_enough:
            return cia402.QUICK_STOP_ACTIVE
        if drive_state in DRIVE_FAULTED:
            return drive_state
        return cia402.SWITCH_ON_DISABLED
    return cia402.SWITCH_ON_DISABLED
