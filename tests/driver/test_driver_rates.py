"""Rates and truth in telemetry (issue 12, item 7) against the driver node on python-can's virtual
bus with vsm_sim's simulated rig behind it (test_driver_node's RosBench):

  * the controller in its own process under a StiffnessSetpoint stream of up to 1 kHz (at least 2x its
    command rate; the test catches up in bursts when its sleeps overrun) sends ActuatorCommands
    at its command_rate (100 Hz), no more, and with no gap as long as the driver's command watchdog
    (0.1 s) between the stamps of its commands;
  * RigState's actuator velocities (position differences over the SYNC-dated sample times) through
    a commanded 6 mm step at 0.02 m/s stay within 1.5 x that rate limit (the simulated drives follow
    the driver's ramped setpoint; a wall-clock difference with a TPDO read a cycle late spikes to 2x
    and more), and match the true speed of the simulated actuators (their positions over the step).

Bounds: command count <= rate * duration * 1.05 + 2 (the timer's phase at both ends); the gap bound is
the watchdog itself (a longer gap is what made the driver hold in the issue's run: 163 ms), or, on a
host that stalls the controller that long without any stream, 1.5x its largest gap without it."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from lifecycle_msgs.msg import Transition
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from support.ros_process import wait_for
from test_driver_node import CLIENT, RosBench, _stamped
from vsm_bringup.system import controller_process
from vsm_control import topics
from vsm_interfaces.msg import ActuatorCommand, StiffnessSetpoint

CONTROLLER = "/vsm_controller"
COMMAND_RATE = 100.0         # [Hz] controller.yaml command_rate
WATCHDOG = 0.1               # [s] config/driver.yaml command.watchdog_timeout
STREAM_RATE = 1000.0         # [Hz]
STREAM_SECONDS = 4.0
SPEED = 0.02                 # [m/s] commanded velocity limit of the step
STEP = 6e-3                  # [m]
TIMEOUT = 40.0               # [s]


@pytest.fixture
def ros():
    bench = RosBench()
    try:
        yield bench
    finally:
        bench.close()


def _stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def test_a_1khz_setpoint_stream_leaves_the_command_rate_and_the_watchdog_alone(ros, tmp_path):
    assert ros.configure() and ros.transition(Transition.TRANSITION_ACTIVATE)      # the controller claims
    commands: list[ActuatorCommand] = []
    # KEEP_ALL: DDS keeps every command while this process's executor is starved by the stream.
    ros.probe.create_subscription(ActuatorCommand, topics.ACTUATOR_COMMAND, commands.append,
                                  QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE))
    pub = ros.probe.create_publisher(StiffnessSetpoint, topics.STIFFNESS_SETPOINT, topics.COMMAND_QOS)

    def send(pitch: float) -> None:
        sp = StiffnessSetpoint(pitch=pitch, pitch_stiffness=math.nan, roll_stiffness=math.nan)
        sp.header.stamp = _stamped(ros, 0.0)
        pub.publish(sp)

    controller = controller_process(tmp_path).start()
    try:
        def commanding() -> bool:
            send(0.0)
            return bool(ros.rig_states) and ros.rig_states[-1].command_authority == CONTROLLER \
                and not ros.rig_states[-1].holding
        ros.wait_until(commanding, "the controller commanding", TIMEOUT)
        # Baseline: the gaps between the controller's commands on this host without the stream.
        base = len(commands)
        ros.wait_until(lambda: len(commands) >= base + 1 and _stamp(commands[-1]) - _stamp(commands[base])
                       >= STREAM_SECONDS, "the baseline's commands", 3 * STREAM_SECONDS + TIMEOUT)
        baseline = np.diff([_stamp(c) for c in commands[base:] if c.header.frame_id == CONTROLLER]).max()
        start, states0 = len(commands), len(ros.rig_states)
        t0 = time.monotonic()
        sent = 0
        while time.monotonic() - t0 < STREAM_SECONDS:
            # Every setpoint due by now (a sleep on a loaded host oversleeps: catch up in a burst, which
            # is harder on the controller than an even stream). Two valid poses alternating: each is new.
            while sent < (time.monotonic() - t0) * STREAM_RATE and time.monotonic() - t0 < STREAM_SECONDS:
                send(0.01 * (sent % 2))
                sent += 1
            time.sleep(1.0 / STREAM_RATE)
        elapsed = time.monotonic() - t0
        ros.wait_until(lambda: len(commands) > start + 10, "the commands after the stream")
    finally:
        controller.stop()
    mine = [c for c in commands[start:] if c.header.frame_id == CONTROLLER]
    stamps = np.array([_stamp(c) for c in mine])
    window = stamps[stamps <= stamps[0] + STREAM_SECONDS]
    gaps = np.diff(window)
    held = [s for s in ros.rig_states[states0:] if s.holding and s.enabled]
    print(f"{sent} setpoints in {elapsed:.2f} s ({sent / elapsed:.0f}/s); {len(window)} ActuatorCommands in "
          f"{STREAM_SECONDS:g} s ({len(window) / STREAM_SECONDS:.1f}/s), largest gap {gaps.max() * 1e3:.1f} ms "
          f"(without the stream: {baseline * 1e3:.1f} ms)")
    # In-process with the driver on a loaded host the test reaches a few hundred per second: still
    # several setpoints per control step, which is what made the controller send more before.
    assert sent / elapsed > 2 * COMMAND_RATE, "the test could not produce a stream well above the command rate"
    assert len(window) <= COMMAND_RATE * STREAM_SECONDS * 1.05 + 2
    # No gap as long as the watchdog, unless the host already stalls the controller that long without
    # the stream (a loaded CI host): then the stream must not make it worse than 1.5x.
    assert gaps.max() < WATCHDOG or gaps.max() <= 1.5 * baseline
    # (RigState.holding is not judged here: this driver shares the test's process, whose stream starves
    # its executor; the controller's own command stamps are the measure.)
    if held:
        print(f"the in-process driver held in {len(held)} RigStates (its executor starved by the stream)")


def test_rig_state_velocities_follow_the_true_speed_without_spikes(ros):
    assert ros.configure() and ros.activate()                  # the probe holds the authority (CLIENT)
    q0 = np.array(ros.latest_state().actuator_positions)
    target = q0 + np.array([STEP, -STEP, 0.5 * STEP])
    start = len(ros.rig_states)
    truth: list[tuple[float, np.ndarray]] = []

    def reached() -> bool:
        msg = ActuatorCommand(actuator_lengths=[float(v) for v in target], velocity_limit=SPEED)
        msg.header.stamp, msg.header.frame_id = _stamped(ros, 0.0), CLIENT
        ros.cmd.publish(msg)
        truth.append((time.monotonic(), ros.sim.model.actuator_positions.copy()))
        return np.max(np.abs(np.array(ros.rig_states[-1].actuator_positions) - target)) < 2e-6
    wait_for(reached, TIMEOUT, lambda: time.sleep(0.02), "the step's target")
    states = ros.rig_states[start:]
    v = np.array([s.actuator_velocities for s in states])
    t_true = np.array([t for t, _ in truth])
    q_true = np.array([q for _, q in truth])
    # The true speed of the simulated actuators over >= 50 ms windows of the sampled truth.
    k = max(1, int(math.ceil(0.05 / np.median(np.diff(t_true)))))
    true_speed = np.abs(q_true[k:] - q_true[:-k]) / (t_true[k:] - t_true[:-k])[:, None]
    peak = np.max(np.abs(v), axis=0)
    print(f"{len(states)} RigStates through the step; largest |velocity| per leg {np.round(peak * 1e3, 2)} mm/s; "
          f"true speed up to {np.round(np.max(true_speed, axis=0) * 1e3, 2)} mm/s (limit {SPEED * 1e3:g} mm/s per leg "
          f"scaled to its share of the step)")
    assert np.all(np.isfinite(v))
    assert np.max(np.abs(v)) <= 1.5 * SPEED
    assert np.max(true_speed) <= 1.5 * SPEED
    # The fastest leg really ran at the commanded speed for a while: the velocities saw it.
    assert peak.max() >= 0.5 * np.max(true_speed)
