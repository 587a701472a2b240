"""Controller benchmark: setpoint -> ActuatorCommand latency across processes, and the sustained
setpoint rate the controller keeps up with.

The controller runs as its own process (`vsm_control controller`, command_rate 1 Hz so that
nearly every command it sends answers a setpoint: a new setpoint triggers a control step at once).
This process publishes StiffnessSetpoints over DDS (loopback) and timestamps the first
ActuatorCommand after each. No rig is needed: without RigState the controller commands open loop.
Latency = receive time of the command - publish time of the setpoint (one clock, one machine).
Sustained rate: the highest publish rate at which at least 99 % of setpoints get their command.
"""
from __future__ import annotations

import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

import rclpy
from rclpy.node import Node

from common import percentile
from vsm_control import topics
from vsm_bringup.system import ManagedProcess, executable, ros_params_file, wait_until
from vsm_interfaces.msg import ActuatorCommand, ControllerState, StiffnessSetpoint

LATENCY_SAMPLES = 400
RATES = (50.0, 100.0, 200.0, 400.0, 800.0, 1600.0)   # [Hz] tried for the sustained rate
RATE_WINDOW = 3.0                                   # [s] per rate


class Probe(Node):
    def __init__(self):
        super().__init__("vsm_controller_bench")
        self.pub = self.create_publisher(StiffnessSetpoint, topics.STIFFNESS_SETPOINT, topics.MONITOR_QOS)
        self.received: list[float] = []
        self.states = 0
        self.create_subscription(ActuatorCommand, topics.ACTUATOR_COMMAND,
                                 lambda _m: self.received.append(time.perf_counter()), topics.MONITOR_QOS)
        self.create_subscription(ControllerState, topics.CONTROLLER_STATE,
                                 lambda _m: setattr(self, "states", self.states + 1), topics.MONITOR_QOS)

    def send(self, k: int) -> float:
        sp = StiffnessSetpoint()
        sp.header.stamp = self.get_clock().now().to_msg()
        # A small pitch sweep inside the work range, stiffness target fixed.
        sp.pitch = 0.05 * math.sin(0.01 * k)
        sp.roll = 0.0
        sp.pitch_stiffness = 400.0
        sp.roll_stiffness = math.nan
        t = time.perf_counter()
        self.pub.publish(sp)
        return t


def _spin(node, timeout=0.0):
    rclpy.spin_once(node, timeout_sec=timeout)


def measure_latency(node: Probe) -> list[float]:
    latencies = []
    for k in range(LATENCY_SAMPLES):
        before = len(node.received)
        t0 = node.send(k)
        wait_until(lambda: len(node.received) > before, 5.0, lambda: _spin(node, 0.001), "ActuatorCommand")
        latencies.append(node.received[before] - t0)
    return latencies


def keeps_up(node: Probe, rate: float) -> tuple[bool, float]:
    before = len(node.received)
    period, sent = 1.0 / rate, 0
    start = time.perf_counter()
    next_t = start
    while time.perf_counter() - start < RATE_WINDOW:
        node.send(100_000 + sent)
        sent += 1
        next_t += period
        while time.perf_counter() < next_t:
            _spin(node, 0.0)
    drain = time.perf_counter()
    while time.perf_counter() - drain < 0.5:
        _spin(node, 0.01)
    got = len(node.received) - before
    return got >= 0.99 * sent, got / sent


def run() -> dict:
    log_dir = Path(tempfile.mkdtemp(prefix="bench_controller_"))
    proc = ManagedProcess("controller", [executable("vsm_control", "controller"), "--ros-args", "--params-file",
                                         ros_params_file("controller.yaml"), "-p", "command_rate:=1.0"],
                          log_dir / "controller.log")
    rclpy.init()
    node = Probe()
    try:
        proc.start()
        wait_until(lambda: node.states > 0 and node.pub.get_subscription_count() > 0, 30.0,
                   lambda: _spin(node, 0.05), "the controller process")
        latencies = measure_latency(node)
        best, fractions = 0.0, {}
        for rate in RATES:
            ok, fraction = keeps_up(node, rate)
            fractions[rate] = fraction
            print(f"  setpoints at {rate:6.0f} Hz: {100 * fraction:5.1f} % answered", file=sys.stderr)
            if not ok:
                break
            best = rate
    finally:
        proc.stop()
        node.destroy_node()
        rclpy.try_shutdown()
    ms = [1e3 * v for v in latencies]
    return {
        "setpoint_to_command_ms_median": statistics.median(ms),
        "setpoint_to_command_ms_p99": percentile(ms, 99),
        "setpoint_to_command_ms_max": max(ms),
        "latency_samples": len(ms),
        "max_setpoint_hz": best,
    }
