"""The ROS-free layers mirror message constants (they must not import the generated messages):
each mirror is pinned here to the constant rosidl generated from vsm_interfaces, so a renumbered
.msg field fails this test instead of silently changing what a code means on the wire."""

from vsm_control.canbus import cia402
from vsm_control.controller import logic
from vsm_control.driver import safety
from vsm_interfaces.msg import ControllerState, DriveState, LoadCommand, StiffnessSetpoint


def _message_constants(cls, prefix: str) -> dict[str, int]:
    return {name: getattr(cls, name) for name in dir(cls) if name.startswith(prefix) and name.isupper()}


def test_controller_status_codes_match_controller_state():
    msg = _message_constants(ControllerState, "STATUS_")
    mirrored = {name: getattr(logic, name) for name in dir(logic) if name.startswith("STATUS_") and name.isupper()}
    assert mirrored == msg


def test_controller_modes_and_objectives_match_stiffness_setpoint():
    assert logic.MODE_COMPLIANT == StiffnessSetpoint.MODE_COMPLIANT
    assert logic.MODE_HOLD_POSE == StiffnessSetpoint.MODE_HOLD_POSE
    codes = _message_constants(StiffnessSetpoint, "OBJECTIVE_")
    expected = {code: name[len("OBJECTIVE_"):].lower() for name, code in codes.items() if name != "OBJECTIVE_DEFAULT"}
    assert logic.OBJECTIVES == expected
    assert StiffnessSetpoint.OBJECTIVE_DEFAULT not in logic.OBJECTIVES


def test_load_modes_match_load_command():
    msg = _message_constants(LoadCommand, "MODE_")
    mirrored = {name[len("LOAD_"):]: getattr(safety, name) for name in dir(safety)
                if name.startswith("LOAD_MODE_") and name.isupper()}
    assert mirrored == msg
    assert sorted(safety.LOAD_MODES) == sorted(msg.values())


def test_drive_state_codes_match_drive_state():
    msg = _message_constants(DriveState, "STATE_")
    by_code = {code: name for name, code in msg.items()}
    assert sorted(cia402.STATE_CODES.values()) == sorted(by_code)
    for state, code in cia402.STATE_CODES.items():
        assert by_code[code] == "STATE_" + state.replace(" ", "_")
