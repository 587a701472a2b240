"""The ROS executor: the identification script through the driver, as on the real rig.

Processes (vsm_bringup.system, as the demo starts them): on the simulated rig `vsm_sim rig --serve
... --ros` (the truth, sensor noise, the fixture service) and the driver on its bridge; on the real
bus the driver with driver_rig.yaml (interface/channel overridable). The driver runs with the
nominal rig file (rig_params: no calibration section, so RigState carries raw readings) and with
config/driver.yaml except the sensor cross-check's tolerance (config/calibration.yaml driver,
written to <logs>/driver_calibration.yaml): the uncalibrated spring model is what is being
corrected. The controller does not run: this node commands the actuators itself.

Contract with the driver and the simulated rig (vsm_interfaces, vsm_control.topics):
  ActuatorCommand (vsm/actuator_command)  targets and speed of the VSM actuators, re-sent every
                                          COMMAND_PERIOD (the driver's watchdog holds after 0.1 s)
  LoadCommand (vsm/load_command)          MODE_TORQUE with zero torque = transparent, MODE_OFF = hold
  RigState (vsm/rig_state)                one sample per message (raw: the driver applies no calibration)
  vsm/home (std_srvs/Trigger)             homing, when RigState.homed is not all true after activate
  vsm/tare_state (std_srvs/SetBool)       the driver's tare state: drives off, commands refused, the
                                          spring-model cross-check suspended while the fixtures are set
  vsm/tare (vsm_interfaces/Tare)          the tare state's raw means and stds
  vsm_sim/set_fixture (vsm_interfaces/SetFixture)  simulated rig only: vent_springs, detach_load_unit,
                                          pin_ankle (the tare state); on the real rig the operator
                                          sets it by hand and confirms on the terminal
After configure, before anything is enabled, every service the run needs must be offered, else the
run stops with MissingService naming each missing one (nothing has moved).
"""
from __future__ import annotations

import math
import sys
import time
from collections import deque
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import rclpy
import yaml
from rclpy.node import Node
from std_srvs.srv import SetBool, Trigger

from vsm_control import topics
from vsm_control.authority_client import claim as claim_authority
from vsm_control.calibration.experiment import ExperimentAborted
from vsm_control.calibration.parameters import TareResult
from vsm_control.config import config_path, load_yaml
from vsm_interfaces.msg import ActuatorCommand, LoadCommand, RigState
from vsm_interfaces.srv import CommandAuthority, SetFixture, Tare

from ..system import (LifecycleClient, NodeSpinner, driver_process, free_port, remote_rig_driver_process,
                      rig_process, start_processes, stop_system, wait_until)
from .tool import MissingService

COMMAND_PERIOD = 0.02      # [s] ActuatorCommand re-send period (driver watchdog 0.1 s)
RECLAIM_AFTER = 2 * COMMAND_PERIOD   # [s] silent this long: claim the command authority again before commanding
ARRIVED = 2e-5             # [m] a ramp has arrived when every actuator is this close to its target
RAMP_SLACK = 3.0           # [s] beyond distance / speed before a ramp counts as stalled
SERVICE_TIMEOUT = 30.0     # [s] homing and tare calls
FIXTURE_SETTLE = 0.5       # [s] after a fixture change (springs vent or refill, the pin engages)
SET_FIXTURE = "vsm_sim/set_fixture"
# who offers each service (for the MissingService message)
PROVIDERS = {topics.HOME: "the driver (homing, commissioning work)",
             topics.TARE: "the driver (tare, commissioning work)",
             topics.TARE_STATE: "the driver (tare state, commissioning work)",
             SET_FIXTURE: "the simulated rig `vsm_sim rig --ros` (fixtures, commissioning work)"}


def driver_config_overlay(settings, path: Path) -> Path:
    """config/driver.yaml with the calibration's cross-check tolerance (module docstring)."""
    data = load_yaml(config_path("driver.yaml"))
    data["feedback"]["plausibility_force_tolerance"] = float(settings.plausibility_force_tolerance)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("# config/driver.yaml with the identification's sensor cross-check tolerance "
                    "(written by ./vsm calibrate)\n" + yaml.safe_dump(data, sort_keys=False))
    return path


class CalibrationNode(Node):
    def __init__(self):
        super().__init__("vsm_calibration")
        self.actuator_pub = self.create_publisher(ActuatorCommand, topics.ACTUATOR_COMMAND, topics.COMMAND_QOS)
        self.load_pub = self.create_publisher(LoadCommand, topics.LOAD_COMMAND, topics.COMMAND_QOS)
        self.states: deque[RigState] = deque(maxlen=10000)
        self.rig_state: RigState | None = None
        self.create_subscription(RigState, topics.RIG_STATE, self._on_state, topics.MONITOR_QOS)
        self.home_client = self.create_client(Trigger, topics.HOME)
        self.tare_client = self.create_client(Tare, topics.TARE)
        self.tare_state_client = self.create_client(SetBool, topics.TARE_STATE)
        self.fixture_client = self.create_client(SetFixture, SET_FIXTURE)
        self.spin = NodeSpinner(self)
        self.client_id = self.get_fully_qualified_name()    # the frame_id of its commands (command authority)

    def _on_state(self, msg: RigState) -> None:
        self.rig_state = msg
        self.states.append(msg)

    def stamp(self):
        return self.get_clock().now().to_msg()

    def call(self, client, request, timeout: float):
        future = client.call_async(request)
        wait_until(future.done, timeout, lambda: self.spin(0.02), f"{client.srv_name}")
        return future.result()


def _sample(msg: RigState) -> tuple:
    t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
    return (t, np.array(msg.actuator_positions, dtype=float), np.array(msg.actuator_velocities, dtype=float),
            np.array([msg.pitch, msg.roll]), np.array([*msg.leg_forces, *msg.load_unit_forces], dtype=float))


class RosExecutor:
    """Executor (vsm_control.calibration.experiment) through the driver; see the module docstring."""

    def __init__(self, node: CalibrationNode, simulated: bool, say):
        self.node = node
        self.simulated = simulated
        self.say = say
        self.goal: np.ndarray | None = None
        self.speed = 0.0
        self._last_command = -math.inf
        self._rejected = None

    # ---- helpers ---------------------------------------------------------------------------------
    def _authority(self) -> None:
        """Hold the command authority of the actuators and the load unit before commanding: a claim
        lapses when its holder is silent for the driver's watchdog (homing, tare, fixtures)."""
        if time.monotonic() - self._last_command > RECLAIM_AFTER:
            try:
                claim_authority(self.node, self.node.client_id, CommandAuthority.Request.RESOURCE_ALL,
                                self.node.spin, SERVICE_TIMEOUT)
            except (TimeoutError, RuntimeError) as exc:
                raise ExperimentAborted(str(exc)) from None

    def _send_goal(self, force: bool = False) -> None:
        now = time.monotonic()
        if self.goal is None or (not force and now - self._last_command < COMMAND_PERIOD):
            return
        self._authority()
        msg = ActuatorCommand()
        msg.header.stamp = self.node.stamp()
        msg.header.frame_id = self.node.client_id
        msg.actuator_lengths = [float(v) for v in self.goal]
        msg.velocity_limit = float(self.speed)
        self.node.actuator_pub.publish(msg)
        self._last_command = now

    def _check(self, msg: RigState) -> None:
        if msg.bus_state == RigState.BUS_FAULT:
            raise ExperimentAborted(f"the driver faulted: {msg.fault_reason}")
        if not msg.enabled:
            raise ExperimentAborted("the drives are not enabled")
        if self._rejected is None:
            self._rejected = msg.commands_rejected
        elif msg.commands_rejected > self._rejected:
            raise ExperimentAborted(f"the driver rejected {msg.commands_rejected - self._rejected} command(s) "
                                    f"(see its log)")

    def _flush(self) -> None:
        """Forget the RigStates received so far (e.g. during homing or the tare, when the drives may
        not follow commands): checks and ramps start from the next one; the rejection count too."""
        self.node.spin(0.005)
        self.node.states.clear()
        self._rejected = None

    def _states(self):
        """The RigStates received since the last call, each checked."""
        self._send_goal()
        self.node.spin(0.005)
        while self.node.states:
            msg = self.node.states.popleft()
            self._check(msg)
            yield msg

    # ---- Executor ------------------------------------------------------------------------------------
    def home(self) -> None:
        rs = self.node.rig_state
        if rs is not None and all(rs.homed):
            self.say("drives report homed (referenced at activation)")
            return
        response = self.node.call(self.node.home_client, Trigger.Request(), SERVICE_TIMEOUT)
        if not response.success:
            raise ExperimentAborted(f"homing failed: {response.message}")
        wait_until(lambda: self.node.rig_state is not None and all(self.node.rig_state.homed), SERVICE_TIMEOUT,
                   lambda: self.node.spin(0.02), "RigState.homed after vsm/home")
        self._flush()

    def _fixture(self, on: bool) -> None:
        if self.simulated:
            req = SetFixture.Request()
            req.vent_springs = req.detach_load_unit = req.pin_ankle = bool(on)
            response = self.node.call(self.node.fixture_client, req, SERVICE_TIMEOUT)
            if not response.success:
                raise ExperimentAborted(f"{SET_FIXTURE} refused: {response.message}")
        else:
            what = ("vent the springs, detach the control unit's legs and pin the ankle at its zero pose" if on else
                    "refill the springs, attach the control unit's legs again and remove the pin")
            if not sys.stdin.isatty():
                raise ExperimentAborted(f"the tare state needs the operator ({what}): run on a terminal")
            input(f"[calibrate] {what}, then press Enter ")
        # The drives are off in the tare state: let the fixture settle, nothing to check or command.
        deadline = time.monotonic() + FIXTURE_SETTLE
        while time.monotonic() < deadline:
            self.node.spin(0.02)
        self._flush()

    def _tare_state(self, on: bool) -> None:
        """Enter (drives quick-stopped and off) or leave the driver's tare state; leaving re-enables
        the drives once the sensors agree with the spring model again."""
        response = self.node.call(self.node.tare_state_client, SetBool.Request(data=bool(on)), SERVICE_TIMEOUT)
        if not response.success:
            raise ExperimentAborted(f"{topics.TARE_STATE} {'enter' if on else 'leave'} refused: {response.message}")
        if not on:
            wait_until(lambda: self.node.rig_state is not None and self.node.rig_state.enabled, SERVICE_TIMEOUT,
                       lambda: self.node.spin(0.02), "the drives enabled after the tare state")
        self._flush()

    def tare(self, samples: int) -> TareResult:
        self._tare_state(True)
        try:
            self._fixture(True)
            try:
                req = Tare.Request()
                req.samples, req.forces, req.angles = int(samples), True, True
                response = self.node.call(self.node.tare_client, req, SERVICE_TIMEOUT + samples * 0.02)
            finally:
                self._fixture(False)
        finally:
            self._tare_state(False)
        if not response.success:
            raise ExperimentAborted(f"tare failed: {response.message}")
        return TareResult(force_offsets=list(response.force_offsets), force_std=list(response.force_std),
                          angle_offsets=list(response.angle_offsets), angle_std=list(response.angle_std),
                          samples=int(response.samples))

    def set_load(self, mode: str) -> None:
        msg = LoadCommand()
        msg.header.stamp = self.node.stamp()
        msg.header.frame_id = self.node.client_id
        if mode == "transparent":
            msg.mode, msg.torque = LoadCommand.MODE_TORQUE, [0.0, 0.0]
        elif mode == "hold":
            msg.mode = LoadCommand.MODE_OFF
        else:
            raise ValueError(f"load mode {mode!r}: 'transparent' or 'hold'")
        self._authority()
        self.node.load_pub.publish(msg)
        self._last_command = time.monotonic()

    def ramp(self, target, speed, record, segment, sweep_leg, stop) -> bool:
        if self.goal is None:
            rs = self.node.rig_state
            self.goal = np.array(rs.actuator_positions, dtype=float)
        start = self.goal.copy()
        self.goal, self.speed = np.array(target, dtype=float), float(speed)
        self._send_goal(force=True)
        deadline = time.monotonic() + float(np.max(np.abs(self.goal - start))) / self.speed + RAMP_SLACK
        while True:
            for msg in self._states():
                sample = _sample(msg)
                if record is not None:
                    record.append(*sample, segment, sweep_leg)
                if stop is not None and stop(sample):
                    return True
                if np.max(np.abs(sample[1] - self.goal)) < ARRIVED:
                    return False
            if time.monotonic() > deadline:
                rs = self.node.rig_state
                raise ExperimentAborted(f"actuators did not reach {self.goal.tolist()} m "
                                        f"(at {list(rs.actuator_positions) if rs else '?'} m)")

    def settle(self, duration: float) -> None:
        deadline = time.monotonic() + duration
        while time.monotonic() < deadline:
            for _ in self._states():
                pass

    def finish(self) -> None:
        try:
            self.set_load("transparent")
        except Exception:  # the node may be gone already; the session stops the processes anyway
            pass


def _missing_services(node: CalibrationNode, simulated: bool, timeout: float) -> list[str]:
    """The services the run needs that are not offered within `timeout` [s]."""
    needed = [node.home_client, node.tare_client, node.tare_state_client] + ([node.fixture_client] if simulated else [])
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not all(c.service_is_ready() for c in needed):
        node.spin(0.05)
    return [c.srv_name for c in needed if not c.service_is_ready()]


@contextmanager
def ros_session(args, settings, nominal, logs: Path, say, require_services: bool = True):
    """Start the processes, configure the driver, check the services (unless `require_services` is
    False: a run that neither homes nor tares, e.g. a test of the motion itself), activate; yields a
    RosExecutor; on exit deactivates the driver and stops every process. `args`: the tool's arguments
    (rig, truth, interface, channel, startup_timeout)."""
    simulated = args.rig == "sim"
    overlay = ["-p", f"driver_config:={driver_config_overlay(settings, logs / 'driver_calibration.yaml')}"]
    if simulated:
        port = free_port()
        processes = [rig_process(logs, port, ros=True, truth=args.truth),
                     remote_rig_driver_process(logs, port, rig_params=nominal.source, extra=overlay)]
    else:
        bus = [a for k, v in (("interface", args.interface), ("channel", args.channel)) if v
               for a in ("-p", f"{k}:={v}")]
        processes = [driver_process(logs, "driver_rig.yaml", [*bus, *overlay], rig_params=nominal.source)]
    rclpy.init()
    try:
        node = CalibrationNode()
    except BaseException:
        rclpy.try_shutdown()
        raise
    lifecycle = LifecycleClient(node, spin=node.spin)
    active = False
    try:
        start_processes(processes, args.startup_timeout)
        say("waiting for the driver ...")
        lifecycle.wait_ready(args.startup_timeout)
        if not lifecycle.transition("configure"):
            raise ExperimentAborted(f"driver configure failed (see {logs / 'driver.log'})")
        missing = _missing_services(node, simulated, 5.0) if require_services else []
        if missing:
            raise MissingService("not offered: " + "; ".join(f"{name} ({PROVIDERS.get(name, '?')})" for name in missing)
                                 + ". Nothing was enabled or moved.")
        if not lifecycle.transition("activate"):
            raise ExperimentAborted(f"driver activate failed (see {logs / 'driver.log'})")
        active = True
        wait_until(lambda: node.rig_state is not None and node.rig_state.enabled, args.startup_timeout,
                   lambda: node.spin(0.02), "the rig enabled")
        yield RosExecutor(node, simulated, say)
    finally:
        stop_system(lifecycle, active, processes, node, say)
