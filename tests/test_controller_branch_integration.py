"""The controller node's preload branch switch over DDS (issue #14): the controller as its own
process (`vsm_control controller` with the installed controller.yaml), this test's node publishing
StiffnessSetpoints and reading ControllerState. Without RigState the controller commands open
loop in compliant mode, so the feed-forward torque alone decides the solution: no driver needed.

The weighted fit 800 / 900 Nm/rad at the neutral pose has two tied minima (+-s*); a pitch load the
legs carry makes the other one the global minimum by far, and the controller must move there as a
rate-limited preload ramp, each published step the equilibrium at its commanded preload.

Tolerances: n·tau of the published solution equals preload_command to 1e-6 N (the 'preload' solve
is exact to rounding); the ramp bound uses the messages' stamps with 25 ms slack for the timer's
jitter per step (the controller limits by its own monotonic step time, the stamp is taken after
its solves) and 2 % on the mean rate over the whole ramp."""
import numpy as np
import pytest
import rclpy
from rclpy.node import Node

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
STAMP_SLACK = 25e-3        # [s] per step: the stamp is taken after the solves, the controller's dt before
MEAN_RTOL = 0.02           # mean rate over the ramp: the stamps' jitter averages out over ~1.8 s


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
        steps = [(abs(b.preload_command - a.preload_command), _stamp(b) - _stamp(a)) for a, b in zip(states, states[1:])]
        worst = max(ds - RATE * (dt + STAMP_SLACK) for ds, dt in steps)
        print(f"largest preload step beyond the rate bound: {worst:.3f} N (<= 0 required)")
        assert worst <= 0.0
        mean = abs(ramp[-1].preload_command - states[0].preload_command) / (_stamp(ramp[-1]) - _stamp(states[0]))
        print(f"mean preload rate over the ramp {mean:.1f} N/s (configured {RATE} N/s)")
        assert mean <= RATE * (1.0 + MEAN_RTOL)
        progress = [m.branch_progress for m in ramp]
        assert all(b >= a for a, b in zip(progress, progress[1:])) and 0.0 <= progress[0] and progress[-1] <= 1.0
    finally:
        proc.stop()
        node.destroy_node()
        rclpy.try_shutdown()
