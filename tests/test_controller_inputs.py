"""The controller's inputs under abuse (issue 12, items 4, 5, 7), the controller as its own process
over DDS and the test as a second participant (no rig needed: nothing here may command anything):

  * stamps: a StiffnessSetpoint stamped zero, an hour (or just beyond setpoint_max_age) ago, or as
    far in the future is rejected with its reason (vsm_control.stamps), and ControllerState reports
    the setpoint in force, not the rejected one;
  * enums: StiffnessSetpoint.mode / objective and SolveInverse.objective outside their codes are
    refused with the reason;
  * a flood of 60 concurrent SolveInverse requests is answered, every one (success or a refusal
    with its reason), none left hanging."""
from __future__ import annotations

import math
import time

import pytest
import rclpy
from rclpy.node import Node

from support.ros_process import wait_for
from vsm_bringup.system import controller_process
from vsm_control import topics
from vsm_interfaces.msg import ControllerState, StiffnessSetpoint
from vsm_interfaces.srv import SolveInverse

pytestmark = pytest.mark.integration

MAX_AGE = 0.5                # [s] controller.yaml setpoint_max_age
TIMEOUT = 40.0               # [s]
FLOOD = 60                   # concurrent SolveInverse requests
FLOOD_TIMEOUT = 300.0        # [s] all of them answered within this (one solve takes up to ~1 s on a loaded host)
IN_FORCE = (0.02, -0.01)     # [rad] the valid setpoint in force during the bad ones


class Probe(Node):
    def __init__(self):
        super().__init__("controller_input_probe")
        self.states: list[ControllerState] = []
        self.create_subscription(ControllerState, topics.CONTROLLER_STATE, self.states.append, topics.MONITOR_QOS)
        self.setpoint_pub = self.create_publisher(StiffnessSetpoint, topics.STIFFNESS_SETPOINT, topics.COMMAND_QOS)
        self.solve = self.create_client(SolveInverse, topics.SOLVE_INVERSE)

    def spin(self) -> None:
        rclpy.spin_once(self, timeout_sec=0.01)

    def wait(self, cond, what: str, timeout: float = TIMEOUT) -> None:
        wait_for(cond, timeout, self.spin, what)

    def setpoint(self, pitch: float, roll: float, stamp_offset: float | None = 0.0, mode: int = 0,
                 objective: int = 0) -> StiffnessSetpoint:
        sp = StiffnessSetpoint(pitch=pitch, roll=roll, pitch_stiffness=math.nan, roll_stiffness=math.nan,
                               mode=mode, objective=objective)
        if stamp_offset is not None:      # None: the stamp stays zero
            ns = self.get_clock().now().nanoseconds + int(stamp_offset * 1e9)
            sp.header.stamp.sec, sp.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        self.setpoint_pub.publish(sp)
        return sp


@pytest.fixture(scope="module")
def probe(tmp_path_factory):
    log_dir = tmp_path_factory.mktemp("controller_inputs")
    proc = controller_process(log_dir).start()
    rclpy.init()
    node = Probe()
    try:
        node.wait(lambda: node.states, "ControllerState from the controller process")
        node.wait(lambda: _in_force(node), "the valid setpoint in force")
        yield node
    finally:
        node.destroy_node()
        rclpy.shutdown()
        proc.stop()
        print((log_dir / "controller.log").read_text()[-2000:])


def _in_force(node: Probe) -> bool:
    s = node.states[-1].setpoint
    if abs(s.pitch - IN_FORCE[0]) < 1e-12 and abs(s.roll - IN_FORCE[1]) < 1e-12:
        return True
    node.setpoint(*IN_FORCE)                 # the first may have gone out before the match
    return False


BAD_STAMPS = [(None, "header.stamp not set (zero)"), (-3600.0, "stale: stamped 3600"),
              (-(MAX_AGE + 0.3), "stale: stamped"), (3600.0, "in the future"), (MAX_AGE + 0.3, "in the future")]
BAD_ENUMS = [dict(mode=7), dict(mode=255), dict(objective=6), dict(objective=255)]


@pytest.mark.parametrize("offset, reason", BAD_STAMPS)
def test_bad_setpoint_stamps_are_rejected_and_the_setpoint_in_force_is_reported(probe, offset, reason):
    count = probe.states[-1].setpoints_rejected + 1
    probe.setpoint(0.1, 0.05, stamp_offset=offset)
    probe.wait(lambda: probe.states[-1].setpoints_rejected >= count, f"the rejection ({reason})")
    state = next(s for s in probe.states if s.setpoints_rejected >= count)
    assert reason in state.last_rejection, state.last_rejection
    assert state.status == ControllerState.STATUS_INVALID_SETPOINT
    # The message of the rejection and every one after it carry the setpoint in force.
    for s in probe.states[probe.states.index(state):]:
        assert (s.setpoint.pitch, s.setpoint.roll) == pytest.approx(IN_FORCE, abs=1e-12)


@pytest.mark.parametrize("enum", BAD_ENUMS, ids=lambda e: f"{next(iter(e))}={next(iter(e.values()))}")
def test_setpoint_enums_outside_their_codes_are_rejected(probe, enum):
    count = probe.states[-1].setpoints_rejected + 1
    probe.setpoint(0.1, 0.05, **enum)
    probe.wait(lambda: probe.states[-1].setpoints_rejected >= count, f"the rejection of {enum}")
    state = next(s for s in probe.states if s.setpoints_rejected >= count)
    field, value = next(iter(enum.items()))
    assert f"unknown {field}" in state.last_rejection and str(value) in state.last_rejection, state.last_rejection
    assert (state.setpoint.pitch, state.setpoint.roll) == pytest.approx(IN_FORCE, abs=1e-12)


def _request(objective: int = 0, pitch: float = 0.0) -> SolveInverse.Request:
    return SolveInverse.Request(pitch=pitch, roll=0.0, external_torque=[0.0, 0.0], pitch_stiffness=math.nan,
                                roll_stiffness=math.nan, objective=objective)


def test_solve_inverse_objective_outside_its_codes_is_refused(probe):
    probe.wait(probe.solve.service_is_ready, "the SolveInverse service")
    for objective in (6, 255):
        future = probe.solve.call_async(_request(objective))
        probe.wait(future.done, f"the answer to objective {objective}")
        answer = future.result()
        assert not answer.success
        assert f"unknown objective code {objective}" in answer.solution.status_text


def test_a_solve_inverse_flood_is_answered_every_request(probe):
    probe.wait(probe.solve.service_is_ready, "the SolveInverse service")
    # Valid poses across the pitch range, and some refusals (bad objective, outside the work range).
    requests = [_request(0, -0.15 + 0.3 * i / FLOOD) for i in range(FLOOD - 10)]
    requests += [_request(200) for _ in range(5)] + [_request(0, 3.0) for _ in range(5)]
    t0 = time.monotonic()
    futures = [probe.solve.call_async(r) for r in requests]
    probe.wait(lambda: all(f.done() for f in futures),
               f"answers to all {FLOOD} concurrent requests", FLOOD_TIMEOUT)
    answers = [f.result() for f in futures]
    print(f"{FLOOD} concurrent SolveInverse requests answered in {time.monotonic() - t0:.1f} s: "
          f"{sum(a.success for a in answers)} solved, {sum(not a.success for a in answers)} refused")
    assert all(a.success for a in answers[:FLOOD - 10])
    assert all(not a.success and a.solution.status_text for a in answers[FLOOD - 10:])
