"""The driver as its own process against vsm_sim's rig process, for the driver's process tests
(lifecycle guard, signals, autostart, namespaces).

  rig     `python -m vsm_sim.rig --serve 127.0.0.1:PORT` (quasi-static model): the simulated
          CANopen devices behind a python-can-remote websocket bridge on loopback
  driver  `python -m vsm_control.driver.node --ros-args --params-file vsm_bringup/config/driver_sim.yaml
          -p channel:=ws://127.0.0.1:PORT/ ...` (the `driver` executable's main)
  DriverProbe  the test's ROS participant: lifecycle services of the driver, waits on topics
Every wait is on a condition with a deadline, never a fixed sleep.
"""
from __future__ import annotations

import socket
import subprocess
import time
from pathlib import Path

from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from support.ros_process import python_module, start_process, stop_process, wait_for
from vsm_control import topics
from vsm_control.config import config_path

STARTUP_TIMEOUT = 40.0       # [s] process start + DDS discovery + CANopen configure on a busy host
CALL_TIMEOUT = 15.0          # [s] one service call (a configure takes about a second)
GET_STATE_ATTEMPT = 3.0      # [s] one get_state attempt


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class RigProcess:
    """vsm_sim's rig as its own process, serving the bridge on a free loopback port."""

    def __init__(self, log_dir: Path):
        self.port = free_port()
        self.log = log_dir / "rig.log"
        self.proc = start_process(python_module("vsm_sim.rig", "--serve", f"127.0.0.1:{self.port}"), self.log)
        wait_for(lambda: "vsm_sim rig ready" in self.log.read_text() or self.proc.poll() is not None,
                 STARTUP_TIMEOUT, what="the rig process ready")
        assert self.proc.poll() is None, self.log.read_text()

    @property
    def channel(self) -> str:
        return f"ws://127.0.0.1:{self.port}/"

    def stop(self) -> None:
        stop_process(self.proc)


class DriverProcess:
    """`vsm_control driver` with vsm_bringup's driver_sim.yaml on `channel` plus `ros_args`."""

    def __init__(self, log: Path, channel: str, *ros_args: str, params_file: str | None = None):
        self.log = log
        params_file = params_file or str(config_path("driver_sim.yaml", package="vsm_bringup"))
        self.proc = start_process(python_module("vsm_control.driver.node", "--ros-args", "--params-file", params_file,
                                                "-p", f"channel:={channel}", *ros_args), log)

    def text(self) -> str:
        return self.log.read_text()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def wait_exit(self, timeout: float = STARTUP_TIMEOUT) -> int:
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"driver still running after {timeout} s:\n{self.text()[-3000:]}") from None

    def stop(self, sig=None) -> int:
        return stop_process(self.proc) if sig is None else stop_process(self.proc, sig)


class DriverProbe(Node):
    """The test's node: the driver's lifecycle services (`/<ns>/vsm_driver/...`) and topic waits."""

    def __init__(self, name: str = "driver_probe", driver: str = "/vsm_driver"):
        super().__init__(name)
        self.change = self.create_client(ChangeState, f"{driver}/change_state")
        self.get = self.create_client(GetState, f"{driver}/get_state")
        self._executor = SingleThreadedExecutor()
        self._executor.add_node(self)

    def collect(self, msg_type, topic: str) -> list:
        """Every message on `topic` from now on (appended as they arrive while spinning)."""
        received = []
        self.create_subscription(msg_type, topic, received.append, topics.MONITOR_QOS)
        return received

    def spin(self, timeout: float = 0.01) -> None:
        self._executor.spin_once(timeout_sec=timeout)

    def wait(self, condition, timeout: float, what: str) -> None:
        wait_for(condition, timeout, self.spin, what)

    def _call(self, client, request, timeout: float = CALL_TIMEOUT):
        self.wait(client.service_is_ready, STARTUP_TIMEOUT, f"service {client.srv_name}")
        future = client.call_async(request)
        self.wait(future.done, timeout, f"the answer of {client.srv_name}")
        return future.result()

    def state(self) -> str:
        """The driver's lifecycle state. Retried (get_state is idempotent): just after a driver
        process ended, DDS may still match its service for a moment, and that request is never answered."""
        deadline = time.monotonic() + STARTUP_TIMEOUT
        while True:
            try:
                return self._call(self.get, GetState.Request(), GET_STATE_ATTEMPT).current_state.label
            except TimeoutError:
                if time.monotonic() > deadline:
                    raise

    def transition(self, transition_id: int = 0, label: str = "") -> bool:
        request = ChangeState.Request()
        request.transition.id, request.transition.label = transition_id, label
        return bool(self._call(self.change, request).success)
