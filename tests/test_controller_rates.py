"""Rates and truth in telemetry (issue 12, item 7), on the whole rig (simulated rig, driver at 4 ms
on the bridge, controller: separate processes over DDS):

  * a 1 kHz StiffnessSetpoint stream does not make the controller send more ActuatorCommands than
    its command_rate (100 Hz), nor leave a gap between two of them longer than the driver's command
    watchdog (0.1 s), and the driver never holds for lack of commands meanwhile;
  * RigState's actuator velocities, position differences over the SYNC-dated sample times, stay
    within the rate limit the actuators are commanded with (the controller's max_actuator_speed,
    0.02 m/s) plus the servo's following, through a large setpoint step: no spikes.

Bounds: command count <= rate * duration * 1.05 + 2 (timer phase at both ends); the velocity bound
1.5 x max_actuator_speed (the simulated servo overshoots a ramp's start by well under that; the
spikes of a jittered wall-clock difference reached 6x the true speed)."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest

from support.rig_system import rig_system
from vsm_interfaces.msg import RigState, StiffnessSetpoint

pytestmark = pytest.mark.integration

CONTROLLER = "/vsm_controller"
COMMAND_RATE = 100.0         # [Hz] controller.yaml command_rate
WATCHDOG = 0.1               # [s] config/driver.yaml command.watchdog_timeout
MAX_ACTUATOR_SPEED = 0.02    # [m/s] controller.yaml max_actuator_speed
STREAM_RATE = 1000.0         # [Hz]
STREAM_SECONDS = 4.0
VELOCITY_BOUND = 1.5 * MAX_ACTUATOR_SPEED
POSE_TOL = 3e-3              # [rad]
TIMEOUT = 30.0               # [s]


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    with rig_system(tmp_path_factory.mktemp("rates")) as system:
        system.send_load_torque((0.0, 0.0))
        system.send_setpoint_acknowledged(0.0, 0.0)
        system.wait(lambda: system.rig_state.command_authority == CONTROLLER, TIMEOUT, "the controller's claim")
        yield system


def _stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def test_a_1khz_setpoint_stream_leaves_the_command_rate_and_the_watchdog_alone(rig):
    states: list[RigState] = []
    rig.create_subscription(RigState, "vsm/rig_state", states.append, 100)
    start = len(rig.commands)
    t0 = time.monotonic()
    period, next_tick, sent = 1.0 / STREAM_RATE, t0, 0
    while time.monotonic() - t0 < STREAM_SECONDS:
        # Two valid poses alternating: each setpoint is a new one the controller must take.
        rig.send_setpoint(0.01 * (sent % 2), 0.0)
        sent += 1
        next_tick += period
        rig.spin(max(0.0, next_tick - time.monotonic()))
    rig.wait_rig_states(20)
    elapsed = time.monotonic() - t0
    commands = [c for c in rig.commands[start:] if c.header.frame_id == CONTROLLER]
    stamps = np.array([_stamp(c) for c in commands])
    window = stamps[(stamps >= stamps[0]) & (stamps <= stamps[0] + STREAM_SECONDS)]
    gaps = np.diff(stamps)
    print(f"{sent} setpoints in {elapsed:.2f} s ({sent / elapsed:.0f}/s); {len(window)} ActuatorCommands in the "
          f"first {STREAM_SECONDS:g} s ({len(window) / STREAM_SECONDS:.1f}/s), largest gap {gaps.max() * 1e3:.1f} ms")
    assert sent / elapsed > 0.5 * STREAM_RATE, "the test could not produce the stream"
    assert len(window) <= COMMAND_RATE * STREAM_SECONDS * 1.05 + 2
    assert len(window) >= 0.5 * COMMAND_RATE * STREAM_SECONDS
    assert gaps.max() < WATCHDOG
    assert not any(s.holding for s in states), "the driver's command watchdog held during the stream"


def test_rig_state_velocities_have_no_spikes_through_a_setpoint_step(rig):
    rig.send_setpoint_acknowledged(0.0, 0.0)
    rig.wait_pose((0.0, 0.0), POSE_TOL, TIMEOUT)
    states: list[RigState] = []
    rig.create_subscription(RigState, "vsm/rig_state", states.append, 100)
    rig.send_setpoint_acknowledged(0.12, -0.08)
    rig.wait_pose((0.12, -0.08), POSE_TOL, TIMEOUT)
    rig.wait_rig_states(50)
    v = np.array([s.actuator_velocities for s in states])
    q = np.array([s.actuator_positions for s in states])
    t = np.array([_stamp(s) for s in states])
    moved = np.max(np.abs(q[-1] - q[0]))
    # The speed over 50 ms windows of the published positions (the true motion, noise averaged out).
    k = max(1, int(round(0.05 / np.median(np.diff(t)))))
    windowed = np.abs(q[k:] - q[:-k]) / (t[k:] - t[:-k])[:, None]
    print(f"{len(states)} RigStates, legs moved up to {moved * 1e3:.2f} mm; largest |velocity| "
          f"{np.max(np.abs(v)) * 1e3:.2f} mm/s, over 50 ms windows {np.max(windowed) * 1e3:.2f} mm/s "
          f"(commanded limit {MAX_ACTUATOR_SPEED * 1e3:g} mm/s, bound {VELOCITY_BOUND * 1e3:g} mm/s)")
    assert moved > 5e-3, "the step moved too little to judge the velocities"
    assert np.all(np.isfinite(v))
    assert np.max(np.abs(v)) <= VELOCITY_BOUND
    assert np.max(windowed) <= VELOCITY_BOUND
