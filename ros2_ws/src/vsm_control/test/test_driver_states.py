"""The driver's state machine as data (vsm_control.driver.states): every transition, the refused
ones, and the CiA 402 state each drive is stepped toward in each driver state. No bus."""
from __future__ import annotations

import itertools

import pytest

from vsm_control.canbus import cia402
from vsm_control.driver.states import DriverFault, DriverState, Event, TRANSITIONS, drive_target, transition

S = DriverState
EXPECTED = {
    (S.IDLE, Event.START): S.DISABLED,
    (S.DISABLED, Event.ENABLE): S.ENABLING, (S.ENABLING, Event.DRIVES_ENABLED): S.RUNNING,
    (S.RUNNING, Event.DISABLE): S.DISABLING, (S.DISABLING, Event.DRIVES_OFF): S.DISABLED,
    (S.RUNNING, Event.FAULT): S.FAULT, (S.FAULT, Event.RECOVER): S.RECOVERING,
    (S.RECOVERING, Event.FAULT_CLEARED): S.ENABLING, (S.RUNNING, Event.STOP): S.IDLE,
    # commissioning: entered from DISABLED only, left back to it (a homing drive may be stopped)
    (S.DISABLED, Event.HOME): S.HOMING, (S.HOMING, Event.HOMING_DONE): S.DISABLED,
    (S.HOMING, Event.DISABLE): S.DISABLING, (S.HOMING, Event.FAULT): S.FAULT,
    (S.DISABLED, Event.TARE): S.TARE, (S.TARE, Event.TARE_DONE): S.DISABLED,
}


def test_states_read_as_the_strings_rigstate_and_diagnostics_show():
    assert [str(s) for s in S] == ["IDLE", "DISABLED", "ENABLING", "RUNNING", "DISABLING", "FAULT", "RECOVERING",
                                   "HOMING", "TARE"]
    assert S.RUNNING == "RUNNING" and f"{S.FAULT}" == "FAULT" and "%s" % S.DISABLED == "DISABLED"


@pytest.mark.parametrize("state, event", sorted(EXPECTED, key=str))
def test_the_operating_sequence(state, event):
    assert transition(state, event) == EXPECTED[(state, event)]


def test_stop_and_fault_from_every_state_and_fault_latches():
    for s in S:
        assert transition(s, Event.STOP) == S.IDLE
        if s != S.FAULT:
            assert transition(s, Event.FAULT) == S.FAULT
    # FAULT is left only by recover (or stopping the cycle): no enable, no disable, no "drives enabled".
    for event in (Event.ENABLE, Event.DISABLE, Event.DRIVES_ENABLED, Event.DRIVES_OFF, Event.START, Event.FAULT):
        with pytest.raises(DriverFault, match=f"{event} not allowed in driver state FAULT"):
            transition(S.FAULT, event)


def test_every_pair_outside_the_table_is_refused():
    refused = 0
    for state, event in itertools.product(S, Event):
        if (state, event) in TRANSITIONS:
            continue
        refused += 1
        with pytest.raises(DriverFault):
            transition(state, event)
    assert refused == len(S) * len(Event) - len(TRANSITIONS) > 0
    assert (S.IDLE, Event.ENABLE) not in TRANSITIONS and (S.DISABLED, Event.DISABLE) not in TRANSITIONS
    # neither commissioning state enables a drive, and neither is entered while drives run
    for state in (S.HOMING, S.TARE):
        assert (state, Event.ENABLE) not in TRANSITIONS
    for event in (Event.HOME, Event.TARE):
        assert (S.RUNNING, event) not in TRANSITIONS and (S.FAULT, event) not in TRANSITIONS


@pytest.mark.parametrize("state", [S.FAULT, S.DISABLING])
def test_stop_category_1_quick_stop_held_then_voltage_off(state):
    # Quick stop first (while quick_stop_hold has not passed), then voltage off; a drive that
    # faulted by itself is left in its fault state.
    assert drive_target(state, cia402.OPERATION_ENABLED, False) == cia402.QUICK_STOP_ACTIVE
    assert drive_target(state, cia402.QUICK_STOP_ACTIVE, False) == cia402.QUICK_STOP_ACTIVE
    assert drive_target(state, cia402.QUICK_STOP_ACTIVE, True) == cia402.SWITCH_ON_DISABLED
    assert drive_target(state, cia402.OPERATION_ENABLED, True) == cia402.SWITCH_ON_DISABLED
    assert drive_target(state, cia402.SWITCHED_ON, False) == cia402.SWITCH_ON_DISABLED
    assert drive_target(state, cia402.FAULT, False) == cia402.FAULT
    assert drive_target(state, cia402.FAULT_REACTION_ACTIVE, True) == cia402.FAULT_REACTION_ACTIVE


def test_drive_targets_of_the_other_states():
    for drive_state in (cia402.SWITCH_ON_DISABLED, cia402.SWITCHED_ON, cia402.OPERATION_ENABLED):
        assert drive_target(S.ENABLING, drive_state, False) == cia402.OPERATION_ENABLED
        assert drive_target(S.RUNNING, drive_state, True) == cia402.OPERATION_ENABLED
        assert drive_target(S.DISABLED, drive_state, False) == cia402.SWITCH_ON_DISABLED
        assert drive_target(S.IDLE, drive_state, False) == cia402.SWITCH_ON_DISABLED
    assert drive_target(S.RECOVERING, cia402.FAULT, False) == cia402.SWITCH_ON_DISABLED     # fault reset
