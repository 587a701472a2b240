"""No ChangeState request ends the driver process (ros2/rclpy#1209 in rclpy 7.1.6): in every
primary state, every transition id 0..255 (the lifecycle_msgs ids, the internal ones and ids that
do not exist) and every label is sent to the driver process; those not available in that state
are answered success=False and change nothing, the available ones still work (the drives really
enable and disable), and the process is alive at the end. The driver runs as its own process
against vsm_sim's rig process (python-can-remote bridge on 127.0.0.1)."""
from __future__ import annotations

import pytest
from lifecycle_msgs.msg import Transition

from support.driver_process import STARTUP_TIMEOUT, DriverProbe, DriverProcess
from vsm_control import topics
from vsm_interfaces.msg import RigState

pytestmark = pytest.mark.integration

T = Transition
#: The transitions each primary state offers (rcl_lifecycle's default state machine).
AVAILABLE = {
    "unconfigured": {T.TRANSITION_CONFIGURE: "configure", T.TRANSITION_UNCONFIGURED_SHUTDOWN: "shutdown"},
    "inactive": {T.TRANSITION_CLEANUP: "cleanup", T.TRANSITION_ACTIVATE: "activate",
                 T.TRANSITION_INACTIVE_SHUTDOWN: "shutdown"},
    "active": {T.TRANSITION_DEACTIVATE: "deactivate", T.TRANSITION_ACTIVE_SHUTDOWN: "shutdown"},
    "finalized": {},
}
LABELS = ["configure", "cleanup", "activate", "deactivate", "shutdown", "create", "destroy",
          "transition_success", "transition_failure", "transition_error", "on_configure_success", "bogus"]


def _refused_everywhere_else(probe: DriverProbe, driver: DriverProcess, state: str) -> None:
    """Every id and label not available in `state` is refused and leaves the node in `state`."""
    available = AVAILABLE[state]
    for transition_id in range(256):
        if transition_id in available:
            continue
        assert not probe.transition(transition_id), f"transition id {transition_id} accepted in {state}"
    for label in LABELS:
        if label in available.values():
            continue
        assert not probe.transition(label=label), f"label {label!r} accepted in {state}"
    assert probe.state() == state
    assert driver.alive(), driver.text()[-3000:]


def _enabled(probe: DriverProbe, rig_states: list, enabled: bool) -> None:
    start = len(rig_states)
    probe.wait(lambda: len(rig_states) > start and rig_states[-1].enabled == enabled, STARTUP_TIMEOUT,
               f"RigState.enabled {enabled}")


def test_every_transition_in_every_state_answers_and_the_driver_survives(probe, sim_rig_process, tmp_path):
    rig_states = probe.collect(RigState, topics.RIG_STATE)
    driver = DriverProcess(tmp_path / "driver.log", sim_rig_process.channel)
    try:
        assert probe.state() == "unconfigured"
        _refused_everywhere_else(probe, driver, "unconfigured")
        assert probe.transition(T.TRANSITION_CONFIGURE) and probe.state() == "inactive"
        _refused_everywhere_else(probe, driver, "inactive")
        assert probe.transition(T.TRANSITION_CLEANUP) and probe.state() == "unconfigured"
        assert probe.transition(label="configure") and probe.state() == "inactive"
        assert probe.transition(T.TRANSITION_ACTIVATE) and probe.state() == "active"
        _enabled(probe, rig_states, True)
        _refused_everywhere_else(probe, driver, "active")
        assert probe.transition(label="deactivate") and probe.state() == "inactive"
        assert probe.transition(label="activate") and probe.state() == "active"
        _enabled(probe, rig_states, True)
        assert probe.transition(T.TRANSITION_DEACTIVATE) and probe.state() == "inactive"
        assert probe.transition(T.TRANSITION_ACTIVATE) and probe.state() == "active"
        assert probe.transition(T.TRANSITION_ACTIVE_SHUTDOWN) and probe.state() == "finalized"
        _refused_everywhere_else(probe, driver, "finalized")
        log = driver.text()
        assert "change_state refused: transition 3 (activate) is not available in state 'active'" in log
        assert "drives quick-stopped and disabled" in log
        assert "Traceback" not in log and "Transition is not registered" not in log
    finally:
        assert driver.stop() == 0, driver.text()[-3000:]


@pytest.mark.parametrize("configure, shutdown", [(False, T.TRANSITION_UNCONFIGURED_SHUTDOWN),
                                                 (True, T.TRANSITION_INACTIVE_SHUTDOWN)])
def test_shutdown_from_unconfigured_and_inactive(probe, sim_rig_process, tmp_path, configure, shutdown):
    driver = DriverProcess(tmp_path / "driver.log", sim_rig_process.channel)
    try:
        assert probe.state() == "unconfigured"
        if configure:
            assert probe.transition(label="configure") and probe.state() == "inactive"
        assert not probe.transition(T.TRANSITION_ACTIVE_SHUTDOWN)          # the active state's shutdown
        assert probe.transition(shutdown) and probe.state() == "finalized"
        assert driver.alive()
    finally:
        assert driver.stop() == 0, driver.text()[-3000:]
