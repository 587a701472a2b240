"""The driver against `vsm_sim rig` as its own process, over python-can-remote's websocket bridge on
127.0.0.1 (interface=remote): same driver code path, only the interface differs. Killing the rig
process (SIGKILL, like a pulled cable) must end in FAULT with the reason."""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vsm_control.driver.bringup import bring_down, bring_up
from vsm_control.driver.cycle import DriverFault

from support.driver_harness import TEST_TIMING, _base_config, default_limits

SRC = Path(__file__).resolve().parents[2] / "ros2_ws" / "src"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def rig_process():
    port = _free_port()
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(SRC / "vsm_control"), str(SRC / "vsm_sim"), env.get("PYTHONPATH", "")])
    proc = subprocess.Popen([sys.executable, "-m", "vsm_sim.rig", "--serve", f"127.0.0.1:{port}"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        line = proc.stdout.readline()
        assert line.startswith("vsm_sim rig ready on remote"), line + proc.stderr.read()
        yield proc, port
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=10)


def test_driver_over_the_remote_bridge_and_a_killed_rig(rig_process):
    proc, port = rig_process
    cfg = _base_config().with_overrides(interface="remote", channel=f"ws://127.0.0.1:{port}/", **TEST_TIMING)
    limits = default_limits()
    session = bring_up(cfg, limits)
    cycle = session.cycle
    try:
        q0 = cycle.snapshot().measurement.actuator_positions.copy()
        target = q0 + np.array([0.001, 0.0, -0.001])
        deadline_cycles = 2000
        while not np.allclose(cycle.snapshot().measurement.actuator_positions, target, atol=1.5e-6):
            assert deadline_cycles > 0, "remote rig did not follow"
            cycle.command_actuators(target)
            cycle.wait_cycles(5, 5.0)
            deadline_cycles -= 5
        assert cycle.state == "RUNNING"
        proc.send_signal(signal.SIGKILL)                       # pulled cable
        assert cycle.wait_state(("FAULT",), 5.0)
        assert cycle.fault_reason.startswith(("bus error", "feedback lost", "heartbeat lost"))
        with pytest.raises(DriverFault, match="cannot recover"):
            cycle.recover()
    finally:
        bring_down(session)
