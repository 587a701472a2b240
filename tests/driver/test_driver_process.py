"""The driver as a ROS user starts it (its own process, `--probe-args`), against vsm_sim's rig process:
  * SIGINT and SIGTERM stop it cleanly: the drives quick-stopped and disabled, their states
    logged, exit status 0, and every log line reaches /rosout (no "publisher's context is invalid");
  * autostart on a bus that is not there: one error line naming interface, channel and cause,
    exit status 1, no traceback, no activate after the failed configure;
  * `-r __ns:=/rig1`: every driver topic and service moves under /rig1, /diagnostics stays
    absolute, and the namespaced node reads its /**-keyed parameter file.
"""
from __future__ import annotations

import signal

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import GetParameters
from sensor_msgs.msg import JointState

from support.driver_process import STARTUP_TIMEOUT, DriverProcess, free_port
from vsm_control import topics
from vsm_control.config import config_path
from vsm_interfaces.msg import RigState

pytestmark = pytest.mark.integration

DRIVES = ["vsm_leg_1", "vsm_leg_2", "vsm_leg_3", "load_leg_1", "load_leg_2"]
ROSOUT_FAILURE = "Failed to publish log message to rosout"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_stops_the_drives_and_logs_their_state(probe, sim_rig_process, tmp_path, sig):
    states = probe.collect(RigState, topics.RIG_STATE)
    driver = DriverProcess(tmp_path / "driver.log", sim_rig_process.channel, "-p", "autostart:=true")
    try:
        probe.wait(lambda: states and states[-1].enabled, STARTUP_TIMEOUT, "the drives enabled")
    finally:
        code = driver.stop(sig)
    log = driver.text()
    assert code == 0, log[-3000:]
    assert f"{sig.name} received: shutting down" in log
    stopped = [line for line in log.splitlines() if "drives quick-stopped and disabled:" in line]
    assert len(stopped) == 1, log[-3000:]
    for name in DRIVES:
        assert f"{name} SWITCH ON DISABLED" in stopped[0]
    assert ROSOUT_FAILURE not in log and "Traceback" not in log


@pytest.mark.parametrize("interface, channel", [("remote", None), ("socketcan", "can0")])
def test_autostart_without_a_bus_fails_in_one_line_and_exits_1(sim_rig_process, tmp_path, interface, channel):
    channel = channel or f"ws://127.0.0.1:{free_port()}/"          # nothing listens there
    driver = DriverProcess(tmp_path / "driver.log", channel, "-p", f"interface:={interface}",
                           "-p", "autostart:=true")
    code = driver.wait_exit()
    log = driver.text()
    assert code == 1, log[-3000:]
    errors = [line for line in log.splitlines() if line.startswith("[ERROR]")]
    assert any(f"configure failed on {interface}:{channel}: " in line for line in errors), log
    assert any("autostart: configure failed" in line and "exiting with status 1" in line for line in errors), log
    assert "Traceback" not in log and "Transition is not registered" not in log
    assert "activate failed" not in log and ROSOUT_FAILURE not in log


def test_a_namespace_moves_every_topic_and_the_parameter_file_is_read(probe, sim_rig_process, tmp_path):
    rig_states = probe.collect(RigState, "/rig1/" + topics.RIG_STATE)
    joints = probe.collect(JointState, "/rig1/" + topics.JOINT_STATES)
    diagnostics = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
    driver = DriverProcess(tmp_path / "driver.log", sim_rig_process.channel, "-r", "__ns:=/rig1",
                           "-p", "autostart:=true")
    try:
        probe.wait(lambda: rig_states and rig_states[-1].enabled and joints and diagnostics, STARTUP_TIMEOUT,
                 "RigState, joint_states and /diagnostics of the namespaced driver")
        published = {name for name, _ in probe.get_publisher_names_and_types_by_node("vsm_driver", "/rig1")}
        subscribed = {name for name, _ in probe.get_subscriber_names_and_types_by_node("vsm_driver", "/rig1")}
        services = {name for name, _ in probe.get_service_names_and_types_by_node("vsm_driver", "/rig1")}
        assert {"/rig1/vsm/rig_state", "/rig1/joint_states", "/diagnostics"} <= published
        assert not {"/vsm/rig_state", "/joint_states"} & published
        assert {"/rig1/vsm/actuator_command", "/rig1/vsm/load_command"} <= subscribed
        assert {"/rig1/vsm/recover", "/rig1/vsm_driver/change_state", "/rig1/vsm_driver/get_state"} <= services
        # vsm_bringup's driver_sim.yaml (keyed /**) is in force for /rig1/vsm_driver:
        client = probe.create_client(GetParameters, "/rig1/vsm_driver/get_parameters")
        names = ["cycle_period", "feedback_missed_cycles", "heartbeat_timeout", "interface"]
        values = probe._call(client, GetParameters.Request(names=names)).values
        with open(config_path("driver_sim.yaml", package="vsm_bringup")) as f:
            file_params = yaml.safe_load(f)["/**"]["ros__parameters"]
        assert values[0].double_value == pytest.approx(file_params["cycle_period"])
        assert values[1].integer_value == file_params["feedback_missed_cycles"]
        assert values[2].double_value == pytest.approx(file_params["heartbeat_timeout"])
        assert values[3].string_value == file_params["interface"] == "remote"
    finally:
        assert driver.stop() == 0, driver.text()[-3000:]
