"""The whole rig as the integration tests run it: three processes over real DDS and CAN frames.

  rig process     `vsm_sim rig --serve 127.0.0.1:PORT --model dynamic --sensor-noise --ros`: the
                  dynamic rig model behind simulated CANopen devices, hosting a python-can-remote
                  websocket bridge on loopback; its ROS side only injects faults.
  driver process  `vsm_control driver` with interface=remote on that bridge (the same code path as
                  socketcan on the rig: only the interface differs), at a 10 ms cycle
                  (vsm_bringup.system.BRIDGE_CYCLE_PERIOD).
  controller      `vsm_control controller`.
The test process is a fourth ROS participant: it publishes setpoints and load commands, watches
RigState / ControllerState / ActuatorCommand and calls the lifecycle, recover and fault services.
Everything waits on topics and node states, never on fixed sleeps.
"""
from __future__ import annotations

import contextlib
import math
import time
from collections import deque
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
import rclpy
from rclpy.node import Node
from std_srvs.srv import Trigger

from vsm_control import topics
from vsm_control.authority_client import claim as claim_authority
from vsm_bringup.system import (LifecycleClient, NodeSpinner, controller_process, free_port,
                                     remote_rig_driver_process, rig_process, wait_until)
from vsm_interfaces.msg import ActuatorCommand, ControllerState, LoadCommand, RigState, StiffnessSetpoint
from vsm_interfaces.srv import CommandAuthority, InjectFault

STARTUP_TIMEOUT = 40.0      # [s] process start + DDS discovery (0-3 s here) + CANopen configure
SERVICE_TIMEOUT = 20.0      # [s]
DRAIN_LIMIT = 500           # callbacks per spin at most (a flood cannot keep spin from returning)


class RigSystem(Node):
    def __init__(self, log_dir: Path, truth: Path | None = None, rig_params: Path | None = None):
        """`truth`: the simulated rig's own true parameters (vsm_sim truth file; None: ideal);
        `rig_params`: the rig parameters driver and controller use (None: config/rig.yaml)."""
        super().__init__("vsm_integration_test")
        self.log_dir = log_dir
        self.truth, self.rig_params = truth, rig_params
        self.port = free_port()
        self.rig_state: RigState | None = None
        self.controller_state: ControllerState | None = None
        self.commands: list[ActuatorCommand] = []
        self.rig_states_seen = 0
        self._received = 0            # messages received by the callbacks above (spin's drain)
        #: every ControllerState received (bounded): a rejection is reported by one message only
        self.controller_states: deque[ControllerState] = deque(maxlen=2000)
        self.create_subscription(RigState, topics.RIG_STATE, self._on_rig_state, topics.MONITOR_QOS)
        self.create_subscription(ControllerState, topics.CONTROLLER_STATE, self._on_controller_state,
                                 topics.MONITOR_QOS)
        self.create_subscription(ActuatorCommand, topics.ACTUATOR_COMMAND, self._on_command, topics.MONITOR_QOS)
        self.setpoint_pub = self.create_publisher(StiffnessSetpoint, topics.STIFFNESS_SETPOINT, topics.COMMAND_QOS)
        self.load_pub = self.create_publisher(LoadCommand, topics.LOAD_COMMAND, topics.COMMAND_QOS)
        self._spinner = NodeSpinner(self)
        self.client_id = self.get_fully_qualified_name()     # the frame_id of its LoadCommands
        self.lifecycle = LifecycleClient(self, spin=self.spin)
        self.recover_client = self.create_client(Trigger, topics.RECOVER)
        self.fault_client = self.create_client(InjectFault, "vsm_sim/inject_fault")
        self.rig = rig_process(log_dir, self.port, ros=True, truth=truth)
        self.driver = self._driver_process()
        self.controller = self._controller_process()

    def _driver_process(self):
        return remote_rig_driver_process(self.log_dir, self.port, rig_params=self.rig_params)

    def _controller_process(self):
        return controller_process(self.log_dir, rig_params=self.rig_params)

    def _on_controller_state(self, msg: ControllerState) -> None:
        self.controller_state = msg
        self.controller_states.append(msg)
        self._received += 1

    def _on_rig_state(self, msg: RigState) -> None:
        self.rig_state = msg
        self.rig_states_seen += 1
        self._received += 1

    def _on_command(self, msg: ActuatorCommand) -> None:
        self.commands.append(msg)
        self._received += 1

    # -- waiting ---------------------------------------------------------------------------------
    def spin(self, timeout: float = 0.01) -> None:
        """Run the callbacks ready within `timeout` [s], then every message already queued: a wait's
        condition is evaluated once per drain, so the readers never fall behind the publishers
        (one message per condition check did, by over a second, and their KEEP_LAST queues then
        dropped messages)."""
        self._spinner(timeout)
        for _ in range(DRAIN_LIMIT):
            before = self._received
            self._spinner(0.0)
            if self._received == before:
                break

    def wait(self, condition, timeout: float, what: str) -> None:
        wait_until(condition, timeout, self.spin, what)

    def wait_rig_states(self, count: int, timeout: float = 10.0) -> None:
        """Wait for `count` new RigState messages (the state then reflects the present)."""
        start = self.rig_states_seen
        self.wait(lambda: self.rig_states_seen - start >= count, timeout, f"{count} RigState messages")

    def pose(self) -> np.ndarray:
        return np.array([self.rig_state.pitch, self.rig_state.roll])

    def settled_pose(self, samples: int = 50) -> np.ndarray:
        """Mean measured pose over `samples` RigStates [rad] (averages the sensor noise)."""
        poses = []
        start = self.rig_states_seen
        def collect():
            if self.rig_states_seen > start + len(poses):
                poses.append(self.pose())
            return len(poses) >= samples
        self.wait(collect, samples * 0.1 + 10.0, "pose samples")
        return np.mean(poses, axis=0)

    def wait_pose(self, target, tolerance: float, timeout: float) -> None:
        target = np.asarray(target, dtype=float)
        self.wait(lambda: self.rig_state is not None and np.max(np.abs(self.pose() - target)) < tolerance,
                  timeout, f"pose within {tolerance} rad of {target.tolist()}")

    def wait_actuators_at_rest(self, tolerance: float = 2e-5, count: int = 20, timeout: float = 10.0) -> np.ndarray:
        """The actuator positions [m] once `count` consecutive RigStates agree within `tolerance` [m]
        (e.g. after a quick stop has ended)."""
        recent: deque[np.ndarray] = deque(maxlen=count)
        seen = [self.rig_states_seen]
        def at_rest():
            if self.rig_states_seen > seen[0]:
                seen[0] = self.rig_states_seen
                recent.append(np.array(self.rig_state.actuator_positions))
            return len(recent) == count and float(np.ptp(np.array(recent), axis=0).max()) < tolerance
        self.wait(at_rest, timeout, f"actuators at rest within {tolerance} m over {count} RigStates")
        return recent[-1]

    def wait_stationary(self, tolerance: float = 2e-4, window: float = 1.0, timeout: float = 20.0) -> np.ndarray:
        """Wait until the mean pose over consecutive `window`-s windows changes by < tolerance [rad]."""
        deadline = time.monotonic() + timeout
        previous = self.settled_pose(int(window * 100))
        while time.monotonic() < deadline:
            current = self.settled_pose(int(window * 100))
            if np.max(np.abs(current - previous)) < tolerance:
                return current
            previous = current
        raise TimeoutError(f"pose not stationary within {timeout} s (last change {np.abs(current - previous)})")

    # -- commanding ------------------------------------------------------------------------------
    def send_setpoint(self, pitch, roll, pitch_stiffness=math.nan, roll_stiffness=math.nan,
                      torque=(0.0, 0.0), mode=StiffnessSetpoint.MODE_COMPLIANT, objective=0) -> None:
        sp = StiffnessSetpoint()
        sp.header.stamp = self.get_clock().now().to_msg()
        sp.pitch, sp.roll = float(pitch), float(roll)
        sp.pitch_stiffness, sp.roll_stiffness = float(pitch_stiffness), float(roll_stiffness)
        sp.feedforward_torque = [float(t) for t in torque]
        sp.mode, sp.objective = mode, objective
        self.setpoint_pub.publish(sp)

    def send_setpoint_acknowledged(self, pitch, roll, timeout: float = 10.0, **kwargs) -> None:
        """Publish a setpoint until the controller's state shows it in force (a just-restarted
        controller may not have matched our publisher yet: DDS matches endpoints one by one)."""
        self.send_setpoint(pitch, roll, **kwargs)
        last = [time.monotonic()]

        def acknowledged():
            cs = self.controller_state
            if cs is not None and abs(cs.setpoint.pitch - pitch) < 1e-12 and abs(cs.setpoint.roll - roll) < 1e-12:
                return True
            if time.monotonic() - last[0] > 0.5:
                self.send_setpoint(pitch, roll, **kwargs)
                last[0] = time.monotonic()
            return False
        self.wait(acknowledged, timeout, f"the controller acknowledging setpoint ({pitch}, {roll})")

    def send_load_torque(self, torque) -> None:
        """The control unit applies `torque` ON the end-effector [Nm] (the legs then carry -torque).
        Zero torque leaves the ankle free; LoadCommand.MODE_OFF would hold the control unit's legs
        in position, and with them the end-effector. Claims the load unit's command authority first
        (a claim lapses when its holder is silent for the driver's watchdog)."""
        claim_authority(self, self.client_id, CommandAuthority.Request.RESOURCE_LOAD_UNIT, self.spin, SERVICE_TIMEOUT)
        load = LoadCommand()
        load.header.stamp = self.get_clock().now().to_msg()
        load.header.frame_id = self.client_id
        load.mode = LoadCommand.MODE_TORQUE
        load.torque = [float(t) for t in torque]
        self.load_pub.publish(load)

    def call(self, client, request, timeout: float = SERVICE_TIMEOUT):
        self.wait(client.service_is_ready, timeout, f"service {client.srv_name}")
        future = client.call_async(request)
        self.wait(future.done, timeout, f"answer of {client.srv_name}")
        return future.result()

    def inject(self, fault: str, target: str = "", value: float = 0.0, persistent: bool = False):
        answer = self.call(self.fault_client, InjectFault.Request(fault=fault, target=target, value=float(value),
                                                                  persistent=persistent))
        assert answer.success, answer.message
        return answer

    def recover(self):
        return self.call(self.recover_client, Trigger.Request())

    # -- processes -------------------------------------------------------------------------------
    def start_rig(self) -> None:
        self.rig.start()
        self.wait(lambda: "vsm_sim rig ready" in self.rig.log_path.read_text(), STARTUP_TIMEOUT,
                  "the rig process ready")

    def start_driver(self) -> None:
        self.driver = self._driver_process() if self.driver.proc is not None else self.driver
        self.driver.start()
        self.lifecycle.wait_ready(STARTUP_TIMEOUT)
        self.lifecycle.bring_up(STARTUP_TIMEOUT)
        self.wait(lambda: self.rig_state is not None and self.rig_state.enabled, STARTUP_TIMEOUT, "the rig enabled")

    def start_controller(self) -> None:
        if self.controller.proc is not None:
            self.controller = self._controller_process()
        # A ControllerState from the new process means its participant and ours have matched, so a
        # setpoint published now reaches it.
        self.controller_state = None
        self.controller.start()
        self.wait(lambda: self.controller_state is not None, STARTUP_TIMEOUT, "ControllerState")

    def start(self) -> "RigSystem":
        self.start_rig()
        self.start_driver()
        self.start_controller()
        return self

    def stop(self) -> None:
        for proc in (self.controller, self.driver, self.rig):
            if proc.proc is not None:
                proc.stop()

    def logs(self) -> str:
        parts = []
        for proc in (self.rig, self.driver, self.controller):
            if proc.log_path.exists():
                parts.append(f"--- {proc.name} ---\n{proc.log_path.read_text()[-2500:]}")
        return "\n".join(parts)


@contextlib.contextmanager
def rig_system(log_dir: Path, start: Callable[[RigSystem], None] = RigSystem.start, **kwargs) -> Iterator[RigSystem]:
    """rclpy initialised and a RigSystem(log_dir, **kwargs) started by `start(system)` (default: rig,
    driver, controller); on a failure its processes' logs are printed; afterwards every process stopped."""
    rclpy.init()
    try:
        system = RigSystem(log_dir, **kwargs)
        try:
            start(system)
            yield system
        except Exception:
            print(system.logs())
            raise
        finally:
            try:
                system.stop()
            finally:
                system.destroy_node()
    finally:
        rclpy.try_shutdown()      # whatever failed: the next test module inits its own context
