"""No ChangeState request ends the driver process (ros2/rclpy#1209 in rclpy 7.1.6): in every
primary state, every transition id 0..255 (the lifecycle_msgs ids, the internal ones and ids that
do not exist) and every label is sent to the driver process; those not available in that state
are answered success=False and change nothing, the available ones still work (the drives really
enable and disable), and the process is alive at the end. The driver runs as its own process
against vsm_sim's rig process (python-can-remote bridge on 127.0.0.1)."""
from __future__ import annotations

import pytest
import rclpy
from lifecycle_msgs.msg import Transition

from support.driver_process import STARTUP_TIMEOUT, DriverProbe, DriverProcess, RigProcess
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


@pytest.fixture(scope="module")
def ros():
    rclpy.init()
    probe = DriverProbe("lifecycle_guard_probe")
    probe.rig_states = []
    probe.create_subscription(RigState, topics.RIG_STATE, probe.rig_states.append, topics.MONITOR_QOS)
    try:
        yield probe
    finally:
        probe.destroy_node()
        rclpy.shutdown()


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    rig = RigProcess(tmp_path_factory.mktemp("guard_rig"))
    try:
        yield rig
    finally:
        rig.stop()


def _refused_everywhere_else(ros: DriverProbe, driver: DriverProcess, state: str) -> None:
    """Every id and label not available in `state` is refused and leaves the node in `state`."""
    available = AVAILABLE[state]
    for transition_id in range(256):
        if transition_id in available:
            continue
        assert not ros.transition(transition_id), f"transition id {transition_id} accepted in {state}"
    for label in LABELS:
        if label in available.values():
            continue
        assert not ros.transition(label=label), f"label {label!r} accepted in {state}"
    assert ros.state() == state
    assert driver.alive(), driver.text()[-3000:]


def _enabled(ros: DriverProbe, enabled: bool) -> None:
    start = len(ros.rig_states)
    ros.wait(lambda: len(ros.rig_states) > start and ros.rig_states[-1].enabled == enabled, STARTUP_TIMEOUT,
             f"RigState.enabled {enabled}")


def test_every_transition_in_every_state_answers_and_the_driver_survives(ros, rig, tmp_path):
    driver = DriverProcess(tmp_path / "driver.log", rig.channel)
    try:
        assert ros.state() == "unconfigured"
        _refused_everywhere_else(ros, driver, "unconfigured")
        assert ros.transition(T.TRANSITION_CONFIGURE) and ros.state() == "inactive"
        _refused_everywhere_else(ros, driver, "inactive")
        assert ros.transition(T.TRANSITION_CLEANUP) and ros.state() == "unconfigured"
        assert ros.transition(label="configure") and ros.state() == "inactive"
        assert ros.transition(T.TRANSITION_ACTIVATE) and ros.state() == "active"
        _enabled(ros, True)
        _refused_everywhere_else(ros, driver, "active")
        assert ros.transition(label="deactivate") and ros.state() == "inactive"
        assert ros.transition(label="activate") and ros.state() == "active"
        _enabled(ros, True)
        assert ros.transition(T.TRANSITION_DEACTIVATE) and ros.state() == "inactive"
        assert ros.transition(T.TRANSITION_ACTIVATE) and ros.state() == "active"
        assert ros.transition(T.TRANSITION_ACTIVE_SHUTDOWN) and ros.state() == "finalized"
        _refused_everywhere_else(ros, driver, "finalized")
        log = driver.text()
        assert "change_state refused: transition 3 (activate) is not available in state 'active'" in log
        assert "drives quick-stopped and disabled" in log
        assert "Traceback" not in log and "Transition is not registered" not in log
    finally:
        assert driver.stop() == 0, driver.text()[-3000:]


@pytest.mark.parametrize("configure, shutdown", [(False, T.TRANSITION_UNCONFIGURED_SHUTDOWN),
                                                 (True, T.TRANSITION_INACTIVE_SHUTDOWN)])
def test_shutdown_from_unconfigured_and_inactive(ros, rig, tmp_path, configure, shutdown):
    driver = DriverProcess(tmp_path / "driver.log", rig.channel)
    try:
        assert ros.state() == "unconfigured"
        if configure:
            assert ros.transition(label="configure") and ros.state() == "inactive"
        assert not ros.transition(T.TRANSITION_ACTIVE_SHUTDOWN)          # the active state's shutdown
        assert ros.transition(shutdown) and ros.state() == "finalized"
        assert driver.alive()
    finally:
        assert driver.stop() == 0, driver.text()[-3000:]
