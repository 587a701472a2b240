"""The `vsm_driver` LifecycleNode on python-can's in-process virtual bus, with vsm_sim's simulated
rig started by the test on the same channel (the node is the unchanged driver with interface
virtual): lifecycle transitions, RigState / joint_states / diagnostics content, commands through
ROS, a refused bus configuration, and the recover service. Needs the built workspace (vsm_interfaces)."""
from __future__ import annotations

import gc
import itertools
import os
import threading
import time

import can
import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from vsm_control import topics
from vsm_control.canbus import cia402
from vsm_control.canbus.config import load_bus_config
from vsm_control.driver.node import DriverNode
from vsm_control.model.params import load_params
from vsm_interfaces.msg import ActuatorCommand, LoadCommand, RigState
from vsm_interfaces.srv import CommandAuthority
from vsm_sim.devices import SimRig
from vsm_sim.faults import FaultInjector
from vsm_sim.quasistatic_rig import QuasiStaticRig

_ids = itertools.count()
WAIT = 10.0
CLIENT = "driver_test_probe"        # the probe's command-authority client id (its commands' frame_id)


def start_sim_rig(channel: str) -> SimRig:
    """vsm_sim's simulated rig (quasi-static model) on the in-process virtual `channel`."""
    cfg = load_bus_config().with_overrides(interface="virtual", channel=channel)
    return SimRig(cfg, QuasiStaticRig(load_params()), bus=can.Bus(interface="virtual", channel=channel)).start()


class RosBench:
    def __init__(self, **params):
        channel = f"vsm-node-test-{os.getpid()}-{next(_ids)}"
        self.sim = start_sim_rig(channel)
        rclpy.init()
        overrides = [Parameter("interface", value="virtual"), Parameter("channel", value=channel)]
        overrides += [Parameter(k, value=v) for k, v in params.items()]
        self.node = DriverNode(parameter_overrides=overrides)
        self.probe = rclpy.create_node("driver_test_probe")
        self.rig_states: list[RigState] = []
        self.joints: list[JointState] = []
        self.diags: list[DiagnosticArray] = []
        self.probe.create_subscription(RigState, topics.RIG_STATE, self.rig_states.append, topics.MONITOR_QOS)
        self.probe.create_subscription(JointState, topics.JOINT_STATES, self.joints.append, topics.MONITOR_QOS)
        self.probe.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self.diags.append, topics.MONITOR_QOS)
        self.cmd = self.probe.create_publisher(ActuatorCommand, topics.ACTUATOR_COMMAND, topics.COMMAND_QOS)
        self.load = self.probe.create_publisher(LoadCommand, topics.LOAD_COMMAND, topics.COMMAND_QOS)
        self.recover = self.probe.create_client(Trigger, topics.RECOVER)
        self.authority = self.probe.create_client(CommandAuthority, topics.COMMAND_AUTHORITY)
        self.change_state = self.probe.create_client(ChangeState, "/vsm_driver/change_state")
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def close(self):
        try:
            state = self.node._state_machine.current_state[0]
            if state == State.PRIMARY_STATE_ACTIVE:
                self.transition(Transition.TRANSITION_DEACTIVATE)
                state = State.PRIMARY_STATE_INACTIVE
            if state == State.PRIMARY_STATE_INACTIVE:
                self.transition(Transition.TRANSITION_CLEANUP)
        finally:
            self.executor.shutdown()
            self.thread.join(timeout=2.0)
            self.node.safe_stop()
            self.probe.destroy_node()
            self.node.destroy_node()
            rclpy.try_shutdown()
            self.sim.stop()
            # The nodes sit in reference cycles: collected now, their context's DDS participant goes
            # with them (a dozen left to a later full collection and this process's new contexts no
            # longer discover their own services).
            gc.collect()

    def wait_until(self, cond, what: str, timeout: float = WAIT):
        deadline = time.monotonic() + timeout
        while not cond():
            assert time.monotonic() < deadline, f"timed out waiting for {what}"
            time.sleep(0.005)

    def latest_state(self) -> RigState:
        self.wait_until(lambda: self.rig_states, "RigState")
        return self.rig_states[-1]

    def command(self, lengths):
        msg = ActuatorCommand()
        msg.header.stamp = self.probe.get_clock().now().to_msg()
        msg.header.frame_id = CLIENT
        msg.actuator_lengths = [float(v) for v in lengths]
        self.cmd.publish(msg)

    def transition(self, transition_id: int) -> bool:
        """A lifecycle transition through the node's change_state service (as `ros2 lifecycle set`),
        so that it runs in the executor like in operation."""
        assert self.change_state.wait_for_service(timeout_sec=WAIT)
        future = self.change_state.call_async(ChangeState.Request(transition=Transition(id=transition_id)))
        self.wait_until(future.done, f"transition {transition_id}")
        return future.result().success

    def configure(self) -> bool:
        return self.transition(Transition.TRANSITION_CONFIGURE)

    def activate(self) -> bool:
        """Activate, then claim the command authority of the actuators and the load unit as CLIENT."""
        ok = self.transition(Transition.TRANSITION_ACTIVATE)
        if ok:
            answer = self.claim(CLIENT)
            assert answer.success, answer.message
        return ok

    def claim(self, client_id: str, action: int = CommandAuthority.Request.ACTION_CLAIM,
              resources: int = CommandAuthority.Request.RESOURCE_ALL) -> CommandAuthority.Response:
        assert self.authority.wait_for_service(timeout_sec=WAIT)
        future = self.authority.call_async(CommandAuthority.Request(client_id=client_id, action=action,
                                                                    resources=resources))
        self.wait_until(future.done, "command authority answer")
        return future.result()

    def call_recover(self) -> Trigger.Response:
        assert self.recover.wait_for_service(timeout_sec=WAIT)
        future = self.recover.call_async(Trigger.Request())
        self.wait_until(future.done, "recover response")
        return future.result()


@pytest.fixture
def ros():
    bench = RosBench()
    try:
        yield bench
    finally:
        bench.close()


def test_lifecycle_rig_state_and_commands(ros):
    node = ros.node
    assert ros.configure()
    assert node._state_machine.current_state[0] == State.PRIMARY_STATE_INACTIVE
    # Configured: the bus is up, nothing enabled, no state published by inactive lifecycle publishers.
    assert all(d.state == cia402.SWITCH_ON_DISABLED for d in ros.sim.drives)
    assert ros.activate()
    assert node._state_machine.current_state[0] == State.PRIMARY_STATE_ACTIVE
    assert all(d.state == cia402.OPERATION_ENABLED for d in ros.sim.drives)
    ros.latest_state()
    ros.wait_until(lambda: ros.rig_states[-1].enabled and len(ros.rig_states[-1].drives) == 5, "enabled state")
    state = ros.rig_states[-1]
    assert [d.name for d in state.drives] == ["vsm_leg_1", "vsm_leg_2", "vsm_leg_3", "load_leg_1", "load_leg_2"]
    assert all(d.state == 5 for d in state.drives)                    # DriveState.STATE_OPERATION_ENABLED
    q0 = np.array(state.actuator_positions)
    target = q0 + np.array([0.0, 0.0, 0.003])
    deadline = time.monotonic() + WAIT
    while abs(ros.rig_states[-1].actuator_positions[2] - target[2]) > 2e-6:
        assert time.monotonic() < deadline, "target not reached through ROS"
        ros.command(target)
        time.sleep(0.02)
    state = ros.rig_states[-1]
    # RigState carries the spring model's view of the measured forces (eq. 3.15-3.17).
    law = node.limits.params.laws[2]
    assert state.leg_forces[2] > 0.0                                   # extended actuator 3 compresses spring 3
    assert state.spring_deflections[2] == pytest.approx(law.deflection(state.leg_forces[2]), abs=1e-12)
    assert state.chamber_pressures_max[2] == pytest.approx(max(law.pressures(state.spring_deflections[2])))
    # /joint_states is published on its own schedule: wait for one taken after the target was reached.
    ros.wait_until(lambda: ros.joints and abs(ros.joints[-1].position[4] - state.actuator_positions[2]) < 1e-5,
                   "joint_states at the reached target")
    js = ros.joints[-1]
    assert js.name == ["ankle_pitch", "ankle_roll", "leg_1", "leg_2", "leg_3"]
    assert js.position[4] == pytest.approx(state.actuator_positions[2], abs=1e-5)
    ros.wait_until(lambda: ros.diags, "diagnostics")
    names = [s.name for s in ros.diags[-1].status]
    assert "vsm_driver: bus" in names and "vsm_driver: sensor_module" in names and len(names) == 7
    assert ros.transition(Transition.TRANSITION_DEACTIVATE)
    assert all(d.state == cia402.SWITCH_ON_DISABLED for d in ros.sim.drives)
    assert ros.transition(Transition.TRANSITION_CLEANUP)
    assert node.bus is None and node._state_machine.current_state[0] == State.PRIMARY_STATE_UNCONFIGURED


def test_bad_command_through_ros_is_rejected_and_counted(ros):
    assert ros.configure() and ros.activate()
    before = ros.sim.model.actuator_positions.copy()
    ros.command([0.3, float("nan"), 0.3])
    ros.wait_until(lambda: ros.node._rejected >= 1, "rejection")
    assert "non-finite" in ros.node._last_reject
    stale = ActuatorCommand()                                    # header stamp never set
    stale.actuator_lengths = [0.3, 0.3, 0.3]
    ros.cmd.publish(stale)
    ros.wait_until(lambda: ros.node._rejected >= 2, "second rejection")
    assert "header.stamp not set" in ros.node._last_reject
    assert "header: auto" in ros.node._last_reject
    unstamped = LoadCommand(mode=LoadCommand.MODE_LEG_FORCE, leg_targets=[10.0, 10.0])   # the same rule
    unstamped.header.frame_id = CLIENT
    ros.load.publish(unstamped)
    ros.wait_until(lambda: ros.node._rejected >= 3, "third rejection")
    assert ros.node._last_reject.startswith("LoadCommand rejected: header.stamp not set")
    assert "header: auto" in ros.node._last_reject
    assert np.max(np.abs(ros.sim.model.actuator_positions - before)) <= 1.5e-6
    assert all(d.mode == cia402.MODE_CSP for d in ros.sim.load_drives)


def test_load_command_log_line_has_plain_floats(ros, capfd):
    assert ros.configure() and ros.activate()
    msg = LoadCommand(mode=LoadCommand.MODE_LEG_FORCE, leg_targets=[60.0, -40.0])
    msg.header.stamp = ros.probe.get_clock().now().to_msg()
    msg.header.frame_id = CLIENT
    ros.load.publish(msg)
    logged = []
    ros.wait_until(lambda: logged.append(capfd.readouterr().err) or "load unit:" in "".join(logged), "load unit log")
    line = next(s for s in "".join(logged).splitlines() if "load unit:" in s)
    assert line.endswith("load unit: force [60.0, -40.0]"), line


def test_fault_is_reported_everywhere_and_recover_service_clears_it(ros):
    assert ros.configure() and ros.activate()
    faults = FaultInjector(ros.sim, seed=2)
    faults.drive_fault("load_leg_2", emcy_code=0x7121)            # motor blocked
    ros.wait_until(lambda: ros.rig_states and ros.rig_states[-1].bus_state == RigState.BUS_FAULT, "BUS_FAULT")
    state = ros.rig_states[-1]
    assert "load_leg_2" in state.fault_reason and not state.enabled
    ros.wait_until(lambda: ros.diags and ros.diags[-1].status[0].level == DiagnosticStatus.ERROR, "diag ERROR")
    assert "load_leg_2" in ros.diags[-1].status[0].message
    response = ros.call_recover()
    assert response.success, response.message
    ros.wait_until(lambda: ros.rig_states[-1].enabled and ros.rig_states[-1].bus_state != RigState.BUS_FAULT,
                   "re-enabled")
    faults.close()


def test_overloaded_bus_configuration_is_refused():
    bench = RosBench(bitrate=500_000)                 # the same cycle at 500 kbit/s does not fit
    try:
        assert not bench.configure()
        assert bench.node._state_machine.current_state[0] == State.PRIMARY_STATE_UNCONFIGURED
        assert bench.node.bus is None
    finally:
        bench.close()


def test_state_is_published_every_nth_cycle_at_the_configured_rate():
    # rig_state_rate 50 Hz at the 2 ms cycle: every 10th cycle, woken by the cycle (not a timer).
    bench = RosBench(rig_state_rate=50.0)
    try:
        assert bench.configure() and bench.activate()
        bench.wait_until(lambda: len(bench.rig_states) >= 25, "25 RigState messages")
        counters = np.array([m.cycle_counter for m in bench.rig_states[-20:]])
        steps = np.diff(counters)
        assert np.median(steps) == 10
        # Each message is taken about 10 cycles after the previous one: a late publisher thread may
        # take its snapshot a cycle later, and a message the probe missed shows as a multiple.
        assert steps.min() >= 9 and all(s % 10 in (0, 1, 9) for s in steps)
    finally:
        bench.close()


def _stamped(ros, offset: float | None):
    """A stamp `offset` [s] from now on the probe's clock (None: zero)."""
    from builtin_interfaces.msg import Time
    if offset is None:
        return Time()
    ns = ros.probe.get_clock().now().nanoseconds + int(offset * 1e9)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


MAX_AGE = 0.5        # [s] config/driver.yaml command.max_age
BAD_STAMPS = [(None, "header.stamp not set (zero)"), (-3600.0, "stale: stamped 3600"),
              (-(MAX_AGE + 0.3), "stale: stamped"), (3600.0, "s in the future"),
              (MAX_AGE + 0.3, "s in the future")]


@pytest.mark.parametrize("topic", ["ActuatorCommand", "LoadCommand"])
@pytest.mark.parametrize("offset, reason", BAD_STAMPS, ids=["zero", "hour_old", "just_stale", "hour_ahead",
                                                             "just_ahead"])
def test_every_command_topic_rejects_zero_stale_and_future_stamps(ros, topic, offset, reason):
    """The one stamp rule (vsm_control.stamps) on both of the driver's command topics: rejected with
    the reason, counted, nothing moves (actuators within 1.5 um, the load unit still in position mode)."""
    assert ros.configure() and ros.activate()
    before = ros.sim.model.actuator_positions.copy()
    if topic == "ActuatorCommand":
        msg = ActuatorCommand(actuator_lengths=[float(v) for v in before + np.array([0.003, 0.0, 0.0])])
        pub = ros.cmd
    else:
        msg = LoadCommand(mode=LoadCommand.MODE_LEG_FORCE, leg_targets=[60.0, 60.0])
        pub = ros.load
    msg.header.stamp, msg.header.frame_id = _stamped(ros, offset), CLIENT
    pub.publish(msg)
    ros.wait_until(lambda: ros.node._rejected >= 1, f"the {topic} rejection")
    assert ros.node._last_reject.startswith(f"{topic} rejected: "), ros.node._last_reject
    assert reason in ros.node._last_reject, ros.node._last_reject
    ros.wait_until(lambda: ros.rig_states and ros.rig_states[-1].commands_rejected >= 1, "RigState's count")
    seen = len(ros.rig_states)
    ros.wait_until(lambda: len(ros.rig_states) >= seen + 20, "20 more cycles' RigStates (an accepted move would show)")
    assert np.max(np.abs(ros.sim.model.actuator_positions - before)) <= 1.5e-6
    assert all(d.mode == cia402.MODE_CSP for d in ros.sim.load_drives)


def test_commands_from_a_source_without_the_authority_are_rejected_and_counted(ros):
    assert ros.configure() and ros.activate()                    # CLIENT holds both resources
    before = ros.sim.model.actuator_positions.copy()
    refused = ros.claim("intruder")
    assert not refused.success and f"held by '{CLIENT}'" in refused.message
    assert refused.actuators_holder == CLIENT and refused.load_unit_holder == CLIENT
    for bad in (dict(resources=0), dict(resources=4), dict(action=2)):
        answer = ros.claim(CLIENT, **bad)
        assert not answer.success and "unknown" in answer.message, answer.message
    msg = ActuatorCommand(actuator_lengths=[float(v) for v in before + np.array([0.003, 0.0, 0.0])])
    msg.header.stamp, msg.header.frame_id = _stamped(ros, 0.0), "intruder"
    ros.cmd.publish(msg)
    load = LoadCommand(mode=LoadCommand.MODE_LEG_FORCE, leg_targets=[60.0, 60.0])
    load.header.stamp, load.header.frame_id = _stamped(ros, 0.0), "intruder"
    ros.load.publish(load)
    ros.wait_until(lambda: ros.rig_states and ros.rig_states[-1].commands_rejected_authority >= 2,
                   "two rejections for authority in RigState")
    state = ros.rig_states[-1]
    assert state.command_authority == CLIENT and state.load_unit_authority == CLIENT
    assert f"held by '{CLIENT}'" in ros.node._last_reject
    assert np.max(np.abs(ros.sim.model.actuator_positions - before)) <= 1.5e-6
    assert all(d.mode == cia402.MODE_CSP for d in ros.sim.load_drives)
    ros.wait_until(lambda: ros.diags and any(kv.key == "commands_rejected_authority" and int(kv.value) >= 2
                                             for kv in ros.diags[-1].status[0].values), "the count in /diagnostics")
    # Released, the resources are free and the other source gets them; deactivate frees every claim.
    assert ros.claim(CLIENT, action=CommandAuthority.Request.ACTION_RELEASE).success
    assert ros.claim("intruder").success
    assert ros.transition(Transition.TRANSITION_DEACTIVATE)
    assert ros.node.authority.holder("actuators", time.monotonic()) == ""


def test_two_publishers_the_controller_process_holds_the_actuators_until_it_releases(ros, tmp_path):
    """Two command sources in their own processes over DDS against this driver: the controller
    (claims the actuators at start) and support/command_source.py (claims again and again, commands
    leg 1 3 mm away). The second is refused and counted, its commands move nothing; the controller's
    Ctrl-C releases the actuators and the second source gets them and is obeyed."""
    from vsm_bringup.system import controller_process
    from vsm_interfaces.msg import StiffnessSetpoint

    from support.ros_process import python_module, start_process, stop_process

    controller_id, timeout = "/vsm_controller", 40.0
    assert ros.configure() and ros.transition(Transition.TRANSITION_ACTIVATE)       # nobody claims here
    setpoints = ros.probe.create_publisher(StiffnessSetpoint, topics.STIFFNESS_SETPOINT, topics.COMMAND_QOS)
    controller = controller_process(tmp_path).start()
    intruder = None
    try:
        def commanding() -> bool:        # a setpoint at the neutral pose until the controller commands with it
            sp = StiffnessSetpoint(pitch_stiffness=float("nan"), roll_stiffness=float("nan"))
            sp.header.stamp = _stamped(ros, 0.0)
            setpoints.publish(sp)
            return bool(ros.rig_states) and ros.rig_states[-1].command_authority == controller_id \
                and not ros.rig_states[-1].holding
        ros.wait_until(commanding, "the controller holding and commanding the actuators", timeout)
        seen = len(ros.rig_states)
        ros.wait_until(lambda: len(ros.rig_states) >= seen + 50, "50 RigStates")
        q0 = np.array(ros.rig_states[-1].actuator_positions)
        rejected0 = ros.rig_states[-1].commands_rejected_authority
        target = q0 + np.array([0.003, 0.0, 0.0])
        log = tmp_path / "intruder.log"
        intruder = start_process(python_module(
            "support.command_source", "--client-id", "intruder",
            "--resources", str(CommandAuthority.Request.RESOURCE_ACTUATORS),
            "--lengths", *(f"{v:.9f}" for v in target)), log)
        worst = [0.0]

        def rejected() -> bool:
            if ros.rig_states:
                worst[0] = max(worst[0], float(np.max(np.abs(np.array(ros.rig_states[-1].actuator_positions) - q0))))
            return bool(ros.rig_states) and ros.rig_states[-1].commands_rejected_authority - rejected0 >= 100
        ros.wait_until(rejected, "100 of the second source's commands rejected", timeout)
        print(f"second source: {ros.rig_states[-1].commands_rejected_authority - rejected0} commands rejected, "
              f"largest actuator deviation {worst[0] * 1e3:.4f} mm")
        assert worst[0] < 5e-4
        assert ros.rig_states[-1].command_authority == controller_id
        assert f"claim: success=False refused: actuators held by '{controller_id}'" in log.read_text()
        controller.stop()                                   # SIGINT: the controller releases
        assert "command authority released" in (tmp_path / "controller.log").read_text()
        ros.wait_until(lambda: ros.rig_states[-1].command_authority == "intruder", "the second source's claim", timeout)
        ros.wait_until(lambda: abs(ros.rig_states[-1].actuator_positions[0] - target[0]) < 1e-4,
                       "leg 1 at the second source's target", timeout)
    finally:
        if intruder is not None:
            stop_process(intruder)
        controller.stop()
    assert "released: success=True" in log.read_text()
