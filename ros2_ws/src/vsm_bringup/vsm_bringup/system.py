"""Start and stop the rig's ROS processes (simulated rig, driver, controller) as `ros2 run` would,
and drive the driver's lifecycle. Shared by the gait demo, the integration tests and the benchmarks.

Executables are resolved from the ament index exactly like `ros2 run`:
<prefix of package>/lib/<package>/<executable>.
"""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import rclpy
from ament_index_python.packages import get_package_prefix
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.executors import SingleThreadedExecutor

from vsm_control.config import config_path
from vsm_control.topics import DRIVER_NODE


# The cycle on the loopback bridge between the simulated rig process and the driver. The rig's own
# CAN bus runs 2 ms (config/can_bus.yaml); here four Python processes share 2 cores: the rig (its
# dynamic model alone costs ~0.2 core-s per simulated second), the driver, the controller and a
# test or the demo. At 4-5 ms the rig's receive queue grew to seconds (py-spy; SYNC ages logged in
# the rig), so feedback and SDO answers came late. 100 Hz is the controller's and RigState's rate.
BRIDGE_CYCLE_PERIOD = 0.010  # [s]


def executable(package: str, name: str) -> str:
    path = Path(get_package_prefix(package)) / "lib" / package / name
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f"no executable {name!r} in package {package!r} ({path})")
    return str(path)


def ros_params_file(name: str) -> str:
    """A node's ROS parameter YAML from vsm_bringup's config/ (share/vsm_bringup/config)."""
    return str(config_path(name, package="vsm_bringup"))


@dataclass
class ManagedProcess:
    name: str
    args: list[str]
    log_path: Path
    env: dict = field(default_factory=dict)
    proc: subprocess.Popen | None = None

    def start(self) -> "ManagedProcess":
        env = dict(os.environ)
        env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        env["PYTHONUNBUFFERED"] = "1"
        env.update(self.env)
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        # Append: a restarted process (e.g. after a kill in a test) keeps its predecessor's log.
        self._log = open(self.log_path, "a")
        # Own process group: Ctrl-C in the terminal reaches us only; we stop children in order.
        self.proc = subprocess.Popen(self.args, stdout=self._log, stderr=subprocess.STDOUT, env=env,
                                     start_new_session=True)
        return self

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def stop(self, sig=signal.SIGINT, timeout: float = 10.0) -> int | None:
        """SIGINT (rclpy's clean shutdown), SIGKILL after `timeout` s. Returns the exit code."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                pass
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
        self._log.close()
        return self.proc.returncode

    def kill(self) -> None:
        """SIGKILL: the process dies like a pulled plug."""
        self.stop(signal.SIGKILL, timeout=5)


def _rig_params_args(rig_params: str | os.PathLike | None) -> list[str]:
    """The nodes' rig_params override: a rig.yaml-format file (e.g. a calibrated one), else none."""
    return [] if rig_params is None else ["-p", f"rig_params:={Path(rig_params).resolve()}"]


def driver_process(log_dir: Path, params_file: str = "driver_sim.yaml", extra: list[str] = (),
                   rig_params: str | os.PathLike | None = None) -> ManagedProcess:
    return ManagedProcess("driver", [executable("vsm_control", "driver"), "--ros-args",
                                     "--params-file", ros_params_file(params_file), *_rig_params_args(rig_params),
                                     *extra], log_dir / "driver.log")


def free_port() -> int:
    """A free TCP port on loopback (for the rig process's websocket bridge)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _truth_args(truth: str | os.PathLike | None) -> list[str]:
    return [] if truth is None else ["--truth", str(Path(truth).resolve())]


def rig_process(log_dir: Path, port: int, ros: bool = False, truth: str | os.PathLike | None = None) -> ManagedProcess:
    """The simulated rig as its own process: `vsm_sim rig --serve 127.0.0.1:PORT` (dynamic model,
    sensor noise) behind simulated CANopen devices, hosting a python-can-remote bridge on loopback;
    with `ros` its InjectFault service is up too; `truth`: the rig's own true parameters (vsm_sim
    truth file; default the ideal rig of config/rig.yaml)."""
    return ManagedProcess("rig", [executable("vsm_sim", "rig"), "--serve", f"127.0.0.1:{port}", "--model", "dynamic",
                                  "--sensor-noise", *_truth_args(truth), *(["--ros"] if ros else [])],
                          log_dir / "rig.log")


def remote_rig_driver_process(log_dir: Path, port: int, rig_params: str | os.PathLike | None = None,
                              extra: list[str] = ()) -> ManagedProcess:
    """The driver on the rig process's bridge (interface=remote: the code path of socketcan on the
    rig, only the interface differs), at BRIDGE_CYCLE_PERIOD; `rig_params` as driver_process, `extra`
    more ROS arguments (e.g. -p driver_config:=...)."""
    return driver_process(log_dir, "driver_sim.yaml", [
        "-p", "interface:=remote", "-p", f"channel:=ws://127.0.0.1:{port}/",
        "-p", f"cycle_period:={BRIDGE_CYCLE_PERIOD}", *extra], rig_params=rig_params)


def rig_with_driver_process(log_dir: Path, extra: list[str] = (), truth: str | os.PathLike | None = None,
                            rig_params: str | os.PathLike | None = None) -> ManagedProcess:
    """The simulated rig (dynamic model, sensor noise) and the driver in one process on the
    in-process virtual bus at config/can_bus.yaml's cycle (vsm_bringup.rig_with_driver)."""
    return ManagedProcess("driver", [executable("vsm_bringup", "rig_with_driver"), "--model", "dynamic",
                                     "--sensor-noise", *_truth_args(truth), "--ros-args",
                                     "--params-file", ros_params_file("driver_sim.yaml"),
                                     "-p", "cycle_period:=0.0",          # 0: can_bus.yaml's (the bus is in-process)
                                     *_rig_params_args(rig_params), *extra], log_dir / "driver.log")


def controller_process(log_dir: Path, params_file: str = "controller.yaml", extra: list[str] = (),
                       rig_params: str | os.PathLike | None = None) -> ManagedProcess:
    return ManagedProcess("controller", [executable("vsm_control", "controller"), "--ros-args",
                                         "--params-file", ros_params_file(params_file), *_rig_params_args(rig_params),
                                         *extra], log_dir / "controller.log")


RIG_READY = "vsm_sim rig ready"    # the simulated rig process's line once its devices answer on the bus


def start_processes(processes, timeout: float) -> None:
    """Start `processes` in order; after the simulated rig's ("rig"), wait up to `timeout` [s] for its
    ready line, so that the driver connects to devices that answer."""
    for proc in processes:
        proc.start()
        if proc.name == "rig":
            wait_until(lambda: RIG_READY in proc.log_path.read_text(), timeout, lambda: time.sleep(0.05),
                       "the rig process ready")


def stop_system(lifecycle, active: bool, processes, node, say: Callable[[str], None]) -> None:
    """The end of a tool's session, whatever happened: the driver deactivated when it was active
    (drives quick-stopped and disabled), the processes stopped in reverse order, the tool's node
    destroyed and rclpy shut down (always: a later rclpy.init() in the same process must work)."""
    try:
        if active:
            lifecycle.transition("deactivate")
    except (TimeoutError, RuntimeError) as exc:
        say(f"deactivate: {exc}")
    try:
        for proc in reversed(processes):
            proc.stop()
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


class NodeSpinner:
    """`spinner(timeout)` runs one node's ready callbacks with an executor of its own. Why not
    rclpy.spin_once(node): that adds and removes the node on the global executor at every call,
    which costs more CPU than the callbacks themselves."""

    def __init__(self, node):
        self._executor = SingleThreadedExecutor()
        self._executor.add_node(node)

    def __call__(self, timeout: float) -> None:
        self._executor.spin_once(timeout_sec=timeout)


def wait_until(condition: Callable[[], bool], timeout: float, spin: Callable[[], None], what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return
        spin()
    raise TimeoutError(f"timed out after {timeout:.1f} s waiting for {what}")


class LifecycleClient:
    """Calls a lifecycle node's change_state / get_state services."""

    TRANSITIONS = {"configure": Transition.TRANSITION_CONFIGURE, "activate": Transition.TRANSITION_ACTIVATE,
                   "deactivate": Transition.TRANSITION_DEACTIVATE, "cleanup": Transition.TRANSITION_CLEANUP,
                   "shutdown": Transition.TRANSITION_UNCONFIGURED_SHUTDOWN}

    def __init__(self, node, target: str = DRIVER_NODE, spin: Callable[[float], None] | None = None):
        """`spin(timeout)` runs the node's callbacks (default rclpy.spin_once; pass the node's own
        when it already belongs to an executor)."""
        self.node = node
        self.change = node.create_client(ChangeState, f"/{target}/change_state")
        self.get = node.create_client(GetState, f"/{target}/get_state")
        self._spin_node = spin or (lambda timeout: rclpy.spin_once(node, timeout_sec=timeout))

    def _spin(self):
        self._spin_node(0.02)

    def wait_ready(self, timeout: float) -> None:
        wait_until(lambda: self.change.service_is_ready() and self.get.service_is_ready(), timeout, self._spin,
                   "the driver's lifecycle services")

    def _call(self, client, request, timeout: float):
        future = client.call_async(request)
        wait_until(future.done, timeout, self._spin, f"{client.srv_name}")
        return future.result()

    def state(self, timeout: float = 5.0) -> str:
        return self._call(self.get, GetState.Request(), timeout).current_state.label

    def bring_up(self, timeout: float, attempt_timeout: float = 3.0) -> None:
        """Configure and activate, whatever state the node is in. Each call is retried: after a
        restart, DDS may still match the dead process's services for a while, and a request sent
        there is never answered; get_state is idempotent, so it decides the next transition."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                state = self.state(attempt_timeout)
                if state == "active":
                    return
                step = {"unconfigured": "configure", "inactive": "activate"}.get(state)
                if step is None:
                    raise RuntimeError(f"driver in lifecycle state {state!r}")
                if not self.transition(step, max(attempt_timeout, 10.0)):
                    raise RuntimeError(f"driver {step} failed")
            except TimeoutError:
                continue
        raise TimeoutError(f"driver not active after {timeout:.1f} s")

    def transition(self, name: str, timeout: float = 15.0) -> bool:
        request = ChangeState.Request()
        request.transition.id = self.TRANSITIONS[name]
        return bool(self._call(self.change, request, timeout).success)


PRIMARY_STATES = {State.PRIMARY_STATE_UNCONFIGURED: "unconfigured", State.PRIMARY_STATE_INACTIVE: "inactive",
                  State.PRIMARY_STATE_ACTIVE: "active", State.PRIMARY_STATE_FINALIZED: "finalized"}
