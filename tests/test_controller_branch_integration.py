"""The controller node's preload branch switch over DDS (issue #14): the controller as its own
process (`vsm_control controller` with the installed controller.yaml), this test's node publishing
StiffnessSetpoints and reading ControllerState. Without RigState the controller commands open
loop in compliant mode, so the feed-forward torque alone decides the solution: no driver needed.

The weighted fit 800 / 900 Nm/rad at the neutral pose has two tied minima (+-s*); a pitch load the
legs carry makes the other one the global minimum by far, and the controller must move there as a
rate-limited preload ramp, each published step the equilibrium at its commanded preload.

Tolerances: n·tau of the published solution equals preload_command to 1e-6 N (the 'preload' solve
is exact to rounding); the rate bound is checked over the whole ramp from the messages' stamps
with 0.1 s slack on its duration (~1.8 s; the stamps are taken after solves whose duration varies
with the host's load; the per-step bound is exact in test_controller_branch)."""
import numpy as np
import pytest
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from vsm_bringup.system import controller_process, wait_until
from vsm_control import topics
from vsm_control.model import kinematics
from vsm_control.model.params import load_params
from vsm_interfaces.msg import ControllerState, StiffnessSetpoint

pytestmark = pytest.mark.integration

TARGETS = (800.0, 900.0)   # [Nm/rad]
LOAD = 3.0                 # [Nm] pitch load the legs carry: the other branch wins by ~90 % of Phi
RATE = 800.0               # [N/s] branch_preload_rate of controller.yaml
TIMEOUT = 60.0             # [s] generous deadline (the ramp takes ~1.8 s on an idle machine)
RAMP_SLACK = 0.1           # [s] on the ramp's duration from stamps (taken after solves of varying duration)


def _stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


class Probe(Node):
    def __init__(self):
        super().__init__("vsm_branch_test")
        self.pub = self.create_publisher(StiffnessSetpoint, topics.STIFFNESS_SETPOINT, topics.COMMAND_QOS)
        self.states: list[ControllerState] = []
        self.create_subscription(ControllerState, topics.CONTROLLER_STATE, self.states.append, topics.MONITOR_QOS)
        self.torque = (0.0, 0.0)
        self.create_timer(0.1, self.send)  # setpoints are stamped: re-sent within their max age

    def send(self) -> None:
        sp = StiffnessSetpoint()
        sp.header.stamp = self.get_clock().now().to_msg()
        sp.pitch = sp.roll = 0.0
        sp.pitch_stiffness, sp.roll_stiffness = TARGETS
        sp.feedforward_torque = [float(t) for t in self.torque]
        self.pub.publish(sp)

    @property
    def last(self) -> ControllerState | None:
        return self.states[-1] if self.states else None


def test_controller_node_switches_branch_as_a_rate_limited_ramp_of_equilibria(tmp_path):
    params = load_params()
    proc = controller_process(tmp_path)
    rclpy.init()
    node = Probe()
    spin = lambda: rclpy.spin_once(node, timeout_sec=0.01)  # noqa: E731
    try:
        proc.start()

        def settled(torque):
            cs = node.last
            return (cs is not None and cs.status == ControllerState.STATUS_OK and cs.preload_branch != 0
                    and not cs.branch_transition and np.allclose(cs.external_torque, torque, atol=1e-12))
        wait_until(lambda: settled((0.0, 0.0)), TIMEOUT, spin, "the controller on a preload branch")
        cs = node.last
        b0, n0 = cs.preload_branch, cs.branch_switches
        assert abs(cs.preload_command - cs.preload_goal) < 1e-9 and abs(cs.preload_command) > 600.0
        # the legs carry f = (b0 LOAD, 0): the branch of sign -b0 becomes the global minimum
        f = (b0 * LOAD, 0.0)
        start = len(node.states)
        node.torque = f
        wait_until(lambda: settled(f) and node.last.branch_switches == n0 + 1, TIMEOUT, spin,
                   "the switch to the other branch")
        assert node.last.preload_branch == -b0
        states = [m for m in node.states[start:] if np.allclose(m.external_torque, f, atol=1e-12)]
        ramp = [m for m in states if m.branch_transition]
        print(f"switch {b0:+d} -> {-b0:+d}: {len(ramp)} transition states received, preload "
              f"{ramp[0].preload_command:.1f} -> {states[-1].preload_command:.1f} N")
        assert len(ramp) >= 10
        n = kinematics.kernel_direction(params, np.zeros(2))  # the solved pose: the setpoint's
        for m in states:
            assert m.status == ControllerState.STATUS_OK, m.status_text
            # the commanded configuration is the equilibrium at the ramped preload
            assert float(np.dot(n, m.leg_forces)) == pytest.approx(m.preload_command, abs=1e-6)
        # the rate bound over the whole ramp (per step it is exact in the unit tests; here the
        # stamps are taken after the solves, whose duration varies with the host's load)
        ds = abs(ramp[-1].preload_command - states[0].preload_command)
        dt = _stamp(ramp[-1]) - _stamp(states[0])
        print(f"ramp: {ds:.1f} N in {dt:.3f} s of stamps (mean {ds / dt:.1f} N/s, configured {RATE} N/s)")
        assert ds <= RATE * (dt + RAMP_SLACK)
        progress = [m.branch_progress for m in ramp]
        assert all(b >= a for a, b in zip(progress, progress[1:])) and 0.0 <= progress[0] and progress[-1] <= 1.0

        # the parameters: described with units and ranges, a bad value refused, a new rate used
        params_client = AsyncParameterClient(node, topics.CONTROLLER_NODE)
        wait_until(params_client.services_are_ready, TIMEOUT, spin, "the controller's parameter services")

        def call(future):
            wait_until(future.done, TIMEOUT, spin, "a parameter service answer")
            return future.result()
        names = ["branch_preload_rate", "branch_switch_rel_advantage", "branch_switch_abs_advantage"]
        for d in call(params_client.describe_parameters(names)).descriptors:
            assert d.description and d.floating_point_range, d.name
        assert not call(params_client.set_parameters([Parameter(names[0], value=-5.0)])).results[0].successful
        assert call(params_client.set_parameters([Parameter(names[0], value=RATE / 2)])).results[0].successful
        start = len(node.states)
        node.torque = (-f[0], -f[1])  # back to the first branch, at half the rate
        wait_until(lambda: settled(node.torque) and node.last.branch_switches == n0 + 2, TIMEOUT, spin,
                   "the switch back")
        back = [m for m in node.states[start:] if m.branch_transition and np.allclose(m.external_torque, node.torque)]
        ds = abs(back[-1].preload_command - back[0].preload_command)
        dt = _stamp(back[-1]) - _stamp(back[0])
        print(f"switch back at {RATE / 2} N/s: {ds:.1f} N in {dt:.3f} s of stamps over {len(back)} states")
        assert node.last.preload_branch == b0 and ds <= RATE / 2 * (dt + RAMP_SLACK) and dt > 1.0
    finally:
        proc.stop()
        node.destroy_node()
        rclpy.try_shutdown()
