"""The stiffness experiment on the rig through the driver (ROS 2, separate processes over DDS).

Processes (vsm_bringup.system): the simulated rig (`vsm_sim rig --serve`, dynamic model, sensor
noise, optionally a truth file) and the driver on its python-can-remote bridge, with the rig file
of --params. No controller: the experiment holds the actuator lengths itself (ActuatorCommand,
re-sent every COMMAND_PERIOD under the driver's 0.1 s watchdog) so that K is measured at fixed q_a,
and the control unit applies the torque steps (LoadCommand MODE_TORQUE). Per grid point:
  1. LoadCommand torque 0 (the ankle free), actuators ramped to the plan's lengths at move_speed;
  2. per hold: LoadCommand torque t_j; once the measured torque shows it, settle_time, then
     average_time of RigState readings (by their stamps): their
     mean pose, its standard error, mean q_a, the control unit's measured torque J_lu^T F_lu;
  3. identification (vsm_bringup.experiment.identification).
A driver fault, a rejected command or the drives disabled stop the run (ExperimentFailed).
"""
from __future__ import annotations

import math
import time
from collections import deque
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import rclpy
import yaml
from rclpy.node import Node

from vsm_control import topics
from vsm_control.authority_client import claim as claim_authority
from vsm_control.config import config_path, load_yaml
from vsm_control.model.kinematics import load_unit_jacobian
from vsm_control.model.params import VSMParams
from vsm_interfaces.msg import ActuatorCommand, LoadCommand, RigState
from vsm_interfaces.srv import CommandAuthority

from ..system import (LifecycleClient, NodeSpinner, free_port, remote_rig_driver_process, rig_process,
                      rig_with_driver_process, start_processes, stop_system, wait_until)
from .holds import ExperimentFailed, Hold, StartupFailed
from .plan import GridPoint

COMMAND_PERIOD = 0.02      # [s] ActuatorCommand re-send period (driver watchdog 0.1 s)
RECLAIM_AFTER = 2 * COMMAND_PERIOD   # [s] silent this long: claim the command authority again before commanding
CLAIM_TIMEOUT = 10.0       # [s] for the driver's answer to a command-authority claim
MATCH_TIMEOUT = 10.0       # [s] for the driver's command subscriptions to match ours (a command published
                           # before DDS matched them is lost; RigState does not report the load unit's mode)
ARRIVAL_READINGS = 10      # readings averaged to decide that the commanded torque has arrived
ARRIVAL_TOLERANCE = 0.1    # [-] of the torque step: the measured torque that close to the command
DRAIN = 200                # callbacks taken per loop at most
HOLD_SLACK = 30.0          # [s] a hold's readings must have arrived this long after its end
RAMP_SLACK = 30.0          # [s] beyond distance / speed before a ramp counts as stalled


def _seconds(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


class ExperimentNode(Node):
    def __init__(self):
        super().__init__("vsm_stiffness_experiment")
        self.client_id = self.get_fully_qualified_name()    # the frame_id of its commands (command authority)
        self.actuator_pub = self.create_publisher(ActuatorCommand, topics.ACTUATOR_COMMAND, topics.COMMAND_QOS)
        self.load_pub = self.create_publisher(LoadCommand, topics.LOAD_COMMAND, topics.COMMAND_QOS)
        self.states: deque[RigState] = deque(maxlen=5000)
        self.rig_state: RigState | None = None
        self.create_subscription(RigState, topics.RIG_STATE, self._on_state, topics.MONITOR_QOS)
        self.spin = NodeSpinner(self)

    def _on_state(self, msg: RigState) -> None:
        self.rig_state = msg
        self.states.append(msg)


class Runner:
    def __init__(self, node: ExperimentNode, params: VSMParams, settings, say):
        self.node, self.params, self.settings, self.say = node, params, settings, say
        self.goal: np.ndarray | None = None
        self._last = -math.inf
        self._rejected: int | None = None
        self.torque: list | None = None
        self.last_step = np.zeros(2)

    def _send(self, force: bool = False) -> None:
        now = time.monotonic()
        if self.goal is None or (not force and now - self._last < COMMAND_PERIOD):
            return
        self._authority()
        msg = ActuatorCommand()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.header.frame_id = self.node.client_id
        msg.actuator_lengths = [float(v) for v in self.goal]
        msg.velocity_limit = float(self.settings.move_speed)
        self.node.actuator_pub.publish(msg)
        self._last = now

    def _authority(self) -> None:
        """Hold the command authority of the actuators and the load unit before commanding (as the
        calibration's executor does): a claim lapses when its holder is silent for the driver's
        watchdog, e.g. between grid points."""
        if time.monotonic() - self._last > RECLAIM_AFTER:
            try:
                claim_authority(self.node, self.node.client_id, CommandAuthority.Request.RESOURCE_ALL,
                                self.node.spin, CLAIM_TIMEOUT)
            except (TimeoutError, RuntimeError) as exc:
                raise ExperimentFailed(str(exc)) from None

    def _check(self, msg: RigState) -> None:
        if msg.bus_state == RigState.BUS_FAULT:
            raise ExperimentFailed(f"the driver faulted: {msg.fault_reason}")
        if not msg.enabled:
            raise ExperimentFailed("the drives are not enabled")
        if self._rejected is None:
            self._rejected = msg.commands_rejected
        elif msg.commands_rejected > self._rejected:
            raise ExperimentFailed(f"the driver rejected {msg.commands_rejected - self._rejected} command(s) "
                                   "(see its log)")

    def _states(self):
        self._send()
        self.node.spin(0.005)
        for _ in range(DRAIN):          # every callback that is ready: spin_once takes one
            n = len(self.node.states)
            self.node.spin(0.0)
            if len(self.node.states) == n:
                break
        while self.node.states:
            msg = self.node.states.popleft()
            self._check(msg)
            yield msg

    def load(self, torque) -> None:
        self.torque = [float(v) for v in torque]
        self._authority()
        msg = LoadCommand()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.header.frame_id = self.node.client_id
        msg.mode = LoadCommand.MODE_TORQUE
        msg.torque = self.torque
        self.node.load_pub.publish(msg)

    def ramp(self, target) -> None:
        if self.goal is None:
            self.goal = np.array(self.node.rig_state.actuator_positions, dtype=float)
        start = np.array(self.node.rig_state.actuator_positions, dtype=float)
        self.goal = np.array(target, dtype=float)
        self._send(force=True)
        deadline = time.monotonic() + float(np.max(np.abs(self.goal - start))) / self.settings.move_speed + RAMP_SLACK
        while time.monotonic() < deadline:
            for msg in self._states():
                if np.max(np.abs(np.array(msg.actuator_positions) - self.goal)) < self.settings.arrival_tolerance:
                    return
        rs = self.node.rig_state
        raise ExperimentFailed(f"actuators did not reach {self.goal.tolist()} m "
                               f"(at {[float(v) for v in rs.actuator_positions]} m; "
                               f"holding {rs.holding}, authority {rs.command_authority!r}, "
                               f"rejected {rs.commands_rejected})")

    def wait(self, duration: float, collect: list | None = None) -> None:
        deadline = time.monotonic() + duration
        while time.monotonic() < deadline:
            for msg in self._states():
                if collect is not None:
                    collect.append(msg)

    def _torque(self, msg: RigState) -> np.ndarray:
        """The control unit's torque on the end-effector from its load cells, J_lu^T F_lu [Nm]."""
        return load_unit_jacobian(self.params.load_unit, (msg.pitch, msg.roll)).T @ np.array(msg.load_unit_forces)

    def hold(self, torque) -> Hold:
        """One hold: the torque commanded; once the control unit's measured torque has reached it
        (the mean of ARRIVAL_READINGS readings within ARRIVAL_TOLERANCE of the step: the feedback
        may lag the command on a loaded host), the readings stamped from settle_time after that
        reading for average_time."""
        self.load(torque)
        target = np.array(torque, dtype=float)
        tol = ARRIVAL_TOLERANCE * max(float(np.max(np.abs(target))), float(np.max(self.last_step)))
        recent: deque = deque(maxlen=ARRIVAL_READINGS)
        deadline = time.monotonic() + self.settings.settle_time + self.settings.average_time + HOLD_SLACK
        start = end = None
        msgs: list[RigState] = []
        while True:
            for msg in self._states():
                stamp = _seconds(msg.header.stamp)
                if start is None:
                    recent.append(self._torque(msg))
                    if len(recent) == recent.maxlen and np.max(np.abs(np.mean(recent, axis=0) - target)) <= tol:
                        start = stamp + self.settings.settle_time
                        end = start + self.settings.average_time
                elif stamp >= end:
                    break
                elif stamp >= start:
                    msgs.append(msg)
            else:
                if time.monotonic() > deadline:
                    what = "the commanded torque" if start is None else "the hold's end"
                    raise ExperimentFailed(f"no RigState showing {what} within {HOLD_SLACK} s beyond the hold "
                                           f"(commanded {target.tolist()} Nm)")
                continue
            break
        if len(msgs) < 10:
            raise ExperimentFailed(f"only {len(msgs)} RigState readings in {self.settings.average_time} s")
        pose = np.array([[m.pitch, m.roll] for m in msgs])
        qa = np.array([m.actuator_positions for m in msgs])
        taus = np.array([[*m.load_unit_forces] for m in msgs])
        measured = np.array([load_unit_jacobian(self.params.load_unit, p).T @ f for p, f in zip(pose, taus)])
        # standard error of the mean; a floor of the angle quantum / sqrt(12 n) for a reading that
        # did not change at all (no noise: quantisation alone)
        n = len(msgs)
        sem = np.maximum(pose.std(axis=0, ddof=1) / math.sqrt(n), 1e-7)
        return Hold(np.array(torque, dtype=float), pose.mean(axis=0), sem, qa.mean(axis=0), measured.mean(axis=0),
                    np.array([m.leg_forces for m in msgs]).mean(axis=0), tuple(msgs[-1].homed), n)

    def run_point(self, point: GridPoint) -> list[Hold]:
        self.last_step = np.abs(point.torque_step)
        self.load((0.0, 0.0))
        self.ramp(point.actuator_lengths)
        holds = [self.hold(t) for t in point.torques]
        self.load((0.0, 0.0))
        return holds


def _absolute_eds(node, base: Path) -> None:
    """Every `eds:` path (relative to the bus file's folder) made absolute, for a copy elsewhere."""
    if isinstance(node, dict):
        for key, value in node.items():
            if key == "eds" and isinstance(value, str):
                node[key] = str((base / value).resolve())
            else:
                _absolute_eds(value, base)
    elif isinstance(node, list):
        for item in node:
            _absolute_eds(item, base)


def bus_config_overlay(sdo_timeout: float, path: Path) -> Path:
    """config/can_bus.yaml with the SDO response timeout for the simulated rig's process: on a host
    shared with other work the simulated devices answer an SDO later than a real drive (the physics,
    the devices and the bridge share one interpreter), and homing at activation would fail on it."""
    source = config_path("can_bus.yaml")
    data = load_yaml(source)
    data["sdo"]["response_timeout"] = float(sdo_timeout)
    _absolute_eds(data, source.parent)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("# config/can_bus.yaml with the simulated rig's SDO response timeout (written by the stiffness "
                    "experiment)\n" + yaml.safe_dump(data, sort_keys=False))
    return path


@contextmanager
def rig_session(args, params_path: Path | None, logs: Path, say, settings, params: VSMParams):
    """Start the simulated rig and the driver, activate the driver (which homes the drives), yield a
    Runner; on exit release the load, deactivate and stop every process."""
    overlay = ["-p", f"bus_config:={bus_config_overlay(settings.sdo_response_timeout, logs / 'can_bus_sim.yaml')}"]
    if getattr(args, "rig", "process") == "in-driver":
        processes = [rig_with_driver_process(logs, extra=overlay, truth=args.truth, rig_params=params_path)]
    else:
        port = free_port()
        processes = [rig_process(logs, port, ros=False, truth=args.truth),
                     remote_rig_driver_process(logs, port, rig_params=params_path, extra=overlay)]
    rclpy.init()
    try:
        node = ExperimentNode()
    except BaseException:
        rclpy.try_shutdown()
        raise
    lifecycle = LifecycleClient(node, spin=node.spin)
    active = False
    runner = Runner(node, params, settings, say)
    try:
        try:
            start_processes(processes, args.startup_timeout)
            say("waiting for the driver ...")
            lifecycle.wait_ready(args.startup_timeout)
            if not lifecycle.transition("configure", args.startup_timeout):
                raise StartupFailed(f"driver configure failed (see {logs / 'driver.log'})")
            # homing at activate: SDOs of up to sdo_response_timeout each
            if not lifecycle.transition("activate", args.startup_timeout + 10 * settings.sdo_response_timeout):
                raise StartupFailed(f"driver {_logged(logs / 'driver.log', 'activate failed')}")
        except TimeoutError as exc:
            raise StartupFailed(f"the driver did not come up: {exc}") from None
        active = True

        def enabled() -> bool:
            rs = node.rig_state
            if rs is not None and rs.bus_state == RigState.BUS_FAULT:
                raise ExperimentFailed(f"rig fault after activation: {rs.fault_reason}")
            return rs is not None and rs.enabled
        wait_until(enabled, args.startup_timeout, lambda: node.spin(0.02), "the rig enabled")
        wait_until(lambda: (node.load_pub.get_subscription_count() > 0
                            and node.actuator_pub.get_subscription_count() > 0),
                   MATCH_TIMEOUT, lambda: node.spin(0.02), "the driver's command subscriptions")
        node.states.clear()
        yield runner
    finally:
        try:
            runner.load((0.0, 0.0))
        except (TimeoutError, RuntimeError) as exc:
            say(f"load unit to zero: {exc}")
        stop_system(lifecycle, active, processes, node, say)


def _logged(log: Path, marker: str) -> str:
    try:
        lines = [line for line in log.read_text().splitlines() if marker in line]
    except OSError:
        lines = []
    return lines[-1][lines[-1].index(marker):] if lines else f"{marker} (see {log})"
