"""Benchmark of the CANopen driver: sustained SYNC cycle rate, period jitter, feedback completeness,
frames and bits per cycle and the ratio to the bus-limited rate at 1 Mbit/s. Driver and simulated
rig in one process on python-can's virtual bus, with the driver node's ROS side running.

500 Hz (the configured rate): vsm_sim's simulated rig on an in-process virtual channel and the
real `vsm_driver` LifecycleNode on it (interface virtual), configured and activated, publishing
RigState / joint_states at RIG_STATE_RATE (stated explicitly, reported as rig_state_rate_hz) and
/diagnostics; a separate process plays the controller (ActuatorCommand at 100 Hz, a slow sine on
all legs, and a RigState subscription), as vsm_controller does in operation.
1 kHz: the driver refuses that configuration on a real bus (bus load above its limit, see
bus_load_fraction_1khz), so the node cannot be configured; the cycle runs with the bus-load check
off (the virtual bus has no bitrate) and the same ROS publishers, fed from the cycle by the node's
message builders, run next to it.

The 500 Hz run is TRIALS_500 back-to-back windows (VSM_BENCH_DRIVER_TRIALS, default 3, of
VSM_BENCH_DRIVER_SECONDS, default 10 s): each figure is the median over the windows, and
<key>_trials lists the windows. During every window a separate probe process sleeps to the same
period and reports how late it woke (host_wake_late_us_*): the host's scheduling noise at that
time, which on this shared VM changes from minute to minute and bounds what any cycle can do.

Figures (flat keys, merged into bench/results.json as driver.<key>):
  cycle_hz, complete_fraction, period_err_us_{median,p99,max}, frames_per_cycle, bits_per_cycle,
  rig_state_rate_hz (RigState / joint_states rate of both runs), bus_load_fraction, rate_vs_bus_limit
  (achieved rate / bus-limited rate at 1 Mbit/s, worst-case stuffing), cpu_cores (process CPU /
  wall), ros_side (1 if the ROS side ran), the same with _1khz,
  wake_margin_us_{median,max} (the cycle's adaptive wake margin, vsm_control.driver.timing),
  plus the context: timer_baseline_p99_us (the driver's deadline waiter with no work, same run),
  host_wake_late_us_{median,p99,max} (the probe process), loadavg_1min at the start and
  cpu_steal_fraction (the hypervisor's share of the machine's CPU time during the run: this is a
  shared VM). Period error = |actual - ideal SYNC send time|.
The driver's own cost (issue 14), each also per trial:
  cycle_cpu_us_{median,p99}, cycle_cpu_share_p99   the cycle thread's CPU time per cycle
      (time.thread_time_ns from the deadline to the end of its work: feedback decoding, checks,
      state machine, RPDO encoding and the sends; waits for the GIL are not in it)
  waiter_baseline_p99_us   p99 period error of the driver's deadline waiter with no work, run in
      the probe process during the same window; period_err_p99_vs_host = period_err_us_p99 over it
  sched_policy             the cycle thread's policy in force (e.g. SCHED_OTHER, SCHED_FIFO 50)
  *_remote, remote_cycle_hz, complete_fraction_remote   the driver cycle (no ROS side, drives
      enabled and holding) against `vsm_sim rig --serve` in its own process over python-can-remote
      on 127.0.0.1, at the fastest of REMOTE_PERIODS whose scan window is REMOTE_GOAL complete
      (remote_scan_period_complete lists [period, complete fraction] of the scan)
VSM_BENCH_DRIVER_CYCLE (a JSON object of can_bus.yaml `cycle` keys) runs everything with other
real-time settings, e.g. '{"sched_fifo_priority": 50, "mlockall": true, "cpu_affinity": [1]}'.
"""
from __future__ import annotations

import itertools
import logging
import os
import sys
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
for pkg in ("vsm_control", "vsm_sim"):
    path = str(ROOT / "ros2_ws" / "src" / pkg)
    if path not in sys.path:
        sys.path.insert(0, path)

from vsm_control.canbus.busload import compute_bus_load      # noqa: E402
from vsm_control.canbus.config import load_bus_config         # noqa: E402

DURATION_500 = float(os.environ.get("VSM_BENCH_DRIVER_SECONDS", "10"))        # per trial
TRIALS_500 = int(os.environ.get("VSM_BENCH_DRIVER_TRIALS", "3"))
DURATION_1K = float(os.environ.get("VSM_BENCH_DRIVER_SECONDS_1KHZ", "5"))
#: [Hz] RigState / joint_states publication rate of both runs (config/driver.yaml ros.rig_state_rate
#: is 100 Hz; bench/results.json figures before it was set explicitly were taken at 50 Hz)
RIG_STATE_RATE = float(os.environ.get("VSM_BENCH_DRIVER_RIG_STATE_RATE", "100"))
#: devices in their own process (vsm_sim rig behind python-can-remote on 127.0.0.1): the cycle
#: periods [s] tried, fastest first; the first whose scan window is complete to REMOTE_GOAL is measured
REMOTE_PERIODS = tuple(float(v) for v in os.environ.get("VSM_BENCH_DRIVER_REMOTE_PERIODS",
                                                        "0.002,0.0025,0.003,0.004").split(","))
REMOTE_SCAN_SECONDS = float(os.environ.get("VSM_BENCH_DRIVER_REMOTE_SCAN_SECONDS", "3"))
REMOTE_SECONDS = float(os.environ.get("VSM_BENCH_DRIVER_REMOTE_SECONDS", "10"))        # per trial
REMOTE_GOAL = 0.999
#: [s] SDO response timeout of the remote runs (configure and homing only, never in the cycle): the
#: websocket bridge on this loaded 2-core VM sometimes needs more than can_bus.yaml's 0.3 s
REMOTE_SDO_TIMEOUT = 1.0
#: JSON object of config/can_bus.yaml `cycle` keys for this run, e.g.
#: '{"sched_fifo_priority": 50, "mlockall": true, "cpu_affinity": [1]}' (the real-time settings)
CYCLE_OVERRIDES = os.environ.get("VSM_BENCH_DRIVER_CYCLE", "")
COMMAND_RATE = 100.0          # [Hz] the stand-in controller
COMMAND_AMPLITUDE = 0.002     # [m]
COMMAND_FREQUENCY = 0.5       # [Hz]
_channels = itertools.count()

logging.getLogger("canopen").setLevel(logging.WARNING)


def _timer_baseline(cfg, period: float, seconds: float) -> float:
    """p99 period error [us] of the driver's own deadline waiter with no work in between: the
    machine's timing noise as the cycle thread sees it (same wake-margin policy)."""
    from vsm_control.driver.timing import DeadlineWaiter, WakeMarginPolicy

    waiter = DeadlineWaiter(WakeMarginPolicy.from_bus_config(cfg, period))
    errs = []
    deadline = time.monotonic() + period
    end = deadline + seconds
    while deadline < end:
        waiter.wait(deadline)
        now = time.monotonic()
        errs.append(abs(now - deadline))
        waiter.after_sync()
        deadline += period
        if now > deadline:                # missed deadlines are skipped, as the cycle does
            deadline += (int((now - deadline) // period) + 1) * period
    return float(np.percentile(np.array(errs) * 1e6, 99))


HOST_PROBE_PROCESS = r"""
import sys, time
sys.path[:0] = sys.argv[3:]
from vsm_control.canbus.config import load_bus_config
from vsm_control.driver.timing import DeadlineWaiter, WakeMarginPolicy
period, seconds = float(sys.argv[1]), float(sys.argv[2])
waiter = DeadlineWaiter(WakeMarginPolicy.from_bus_config(load_bus_config(), period))
late, errs = [], []
sleep = time.sleep
def timed_sleep(dt):
    start = time.monotonic()
    sleep(dt)
    if dt > 0:
        late.append(time.monotonic() - start - dt)
waiter.sleep = timed_sleep
deadline = time.monotonic() + period
end = deadline + seconds
while deadline < end:
    waiter.wait(deadline)
    now = time.monotonic()
    errs.append(abs(now - deadline))
    waiter.after_sync()
    deadline += period
    if now > deadline:                    # missed deadlines are skipped, as the cycle does
        deadline += (int((now - deadline) // period) + 1) * period
late.sort(); errs.sort()
q = lambda v, f: v[min(len(v) - 1, int(f * (len(v) - 1)))] * 1e6
print(q(late, 0.5), q(late, 0.99), late[-1] * 1e6, q(errs, 0.99), flush=True)
"""


def _start_host_probe(period: float, seconds: float):
    """A separate process (no GIL shared with the driver) running the driver's own deadline waiter
    (same policy, no work) for `seconds`: how late its sleeps woke (the host's scheduling noise,
    which on this VM ranges from tens of microseconds to milliseconds) and the p99 period error
    of the waiter alone, during the same window as the cycle it is compared with."""
    import subprocess

    paths = [str(ROOT / "ros2_ws" / "src" / pkg) for pkg in ("vsm_control", "vsm_sim")]
    return subprocess.Popen([sys.executable, "-c", HOST_PROBE_PROCESS, str(period), str(seconds), *paths],
                            stdout=subprocess.PIPE, text=True)


def _host_probe_figures(proc, suffix: str) -> dict:
    out, _ = proc.communicate(timeout=60)
    median, p99, worst, waiter_p99 = (float(v) for v in out.split())
    return {f"host_wake_late_us_median{suffix}": median, f"host_wake_late_us_p99{suffix}": p99,
            f"host_wake_late_us_max{suffix}": worst, f"waiter_baseline_p99_us{suffix}": waiter_p99}


def _cpu_ticks() -> list[int]:
    """Machine-wide /proc/stat cpu line: user nice system idle iowait irq softirq steal ..."""
    with open("/proc/stat") as f:
        return [int(v) for v in f.readline().split()[1:]]


def _steal_fraction(before: list[int], after: list[int]) -> float:
    """Share of the machine's CPU time the hypervisor gave to others (steal) between two samples."""
    d = [b - a for a, b in zip(before, after)]
    total = sum(d[:8])
    return d[7] / total if total > 0 else float("nan")


def _cpu_seconds() -> float:
    t = os.times()
    return t.user + t.system


def _figures(cycle, seconds: float, cpu: float, suffix: str) -> dict:
    from vsm_control.driver.cycle_stats import timing_stats

    stats = timing_stats(cycle.stop_recording(), cycle.period)
    return {
        f"cycle_cpu_us_median{suffix}": stats["cycle_cpu_us_median"],
        f"cycle_cpu_us_p99{suffix}": stats["cycle_cpu_us_p99"],
        f"cycle_cpu_share_p99{suffix}": stats["cycle_cpu_share_p99"],
        f"sched_policy{suffix}": cycle.thread_settings.policy if cycle.thread_settings else "",
        f"cycle_hz{suffix}": stats["cycles"] / seconds,
        f"complete_fraction{suffix}": stats["complete_fraction"],
        f"period_err_us_median{suffix}": stats["period_err_us_median"],
        f"period_err_us_p99{suffix}": stats["period_err_us_p99"],
        f"period_err_us_max{suffix}": stats["period_err_us_max"],
        f"cpu_cores{suffix}": cpu / seconds,
        f"overruns{suffix}": cycle.overruns,
        f"wake_margin_us_median{suffix}": stats["wake_margin_us_median"],
        f"wake_margin_us_max{suffix}": stats["wake_margin_us_max"],
    }


CONTROLLER_PROCESS = r"""
import math, sys, time
import rclpy
from vsm_control import topics
from vsm_interfaces.msg import ActuatorCommand, RigState
q0 = [float(v) for v in sys.argv[1:4]]; seconds = float(sys.argv[4]); rate, amp, freq = map(float, sys.argv[5:8])
rclpy.init()
node = rclpy.create_node("bench_controller")
pub = node.create_publisher(ActuatorCommand, topics.ACTUATOR_COMMAND, topics.COMMAND_QOS)
if sys.argv[8] == "claim":   # the vsm_driver node's command authority (the 1 kHz stand-in has none)
    from vsm_control.authority_client import claim
    claim(node, "bench_controller", 1, lambda s: rclpy.spin_once(node, timeout_sec=s), 30.0)   # the actuators
received = []
node.create_subscription(RigState, topics.RIG_STATE, lambda m: received.append(m.cycle_counter), topics.MONITOR_QOS)
t0 = time.monotonic()
def tick():
    t = time.monotonic() - t0
    s = amp * math.sin(2 * math.pi * freq * t)
    msg = ActuatorCommand()
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.header.frame_id = "bench_controller"
    msg.actuator_lengths = [q0[0] + s, q0[1] - s, q0[2] + 0.5 * s]
    pub.publish(msg)
node.create_timer(1.0 / rate, tick)
print("ready", flush=True)
while time.monotonic() - t0 < seconds:
    rclpy.spin_once(node, timeout_sec=0.05)
print(len(received), flush=True)
"""


def _start_controller_process(q0, seconds: float, claim: bool = True):
    """The controller stand-in in its own process (as in operation: vsm_controller is a separate
    node), so that the driver process carries only the driver's ROS side."""
    import subprocess

    args = [sys.executable, "-c", CONTROLLER_PROCESS, *(f"{v:.9f}" for v in q0), f"{seconds:.3f}",
            str(COMMAND_RATE), str(COMMAND_AMPLITUDE), str(COMMAND_FREQUENCY), "claim" if claim else "no-claim"]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, text=True)
    if proc.stdout.readline().strip() != "ready":
        raise RuntimeError("bench controller process did not start")
    return proc


def _controller_messages(proc) -> int:
    out, _ = proc.communicate(timeout=30)
    lines = [line for line in out.split() if line.strip()]
    return int(lines[-1]) if lines else 0


def _combine_trials(trials: list[dict]) -> dict:
    """Median over the trials for every figure, and each trial's value as <key>_trials."""
    out = {}
    for key in trials[0]:
        values = [t[key] for t in trials]
        if isinstance(values[0], str):           # e.g. sched_policy: what was in force
            out[key] = values[0] if len(set(values)) == 1 else " / ".join(values)
            if len(trials) > 1:
                out[f"{key}_trials"] = values
            continue
        out[key] = float(np.median(values))
        if len(trials) > 1:
            out[f"{key}_trials"] = [round(float(v), 6) for v in values]
    out["trials"] = len(trials)
    return out


def _bus_config_file() -> str | None:
    """With VSM_BENCH_DRIVER_CYCLE: a copy of config/can_bus.yaml with those `cycle` keys (EDS paths
    made absolute), for the bench's own cycles and the driver node's bus_config parameter."""
    if not CYCLE_OVERRIDES:
        return None
    import json
    import tempfile

    import yaml

    from vsm_control.canbus.config import default_config_path

    source = default_config_path()
    raw = yaml.safe_load(source.read_text())
    raw["cycle"].update(json.loads(CYCLE_OVERRIDES))
    for dev in raw["devices"]:
        dev["eds"] = str((source.parent / dev["eds"]).resolve())
    out = tempfile.NamedTemporaryFile("w", suffix=".yaml", prefix="bench_can_bus_", delete=False)
    with out:
        yaml.safe_dump(raw, out)
    return out.name


def _run_500(cfg) -> dict:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from vsm_control.driver.node import DriverNode

    channel = f"bench-driver-{os.getpid()}-{next(_channels)}"
    sim = _start_sim(cfg.with_overrides(interface="virtual", channel=channel))
    rclpy.init()
    node = DriverNode(parameter_overrides=[Parameter("interface", value="virtual"), Parameter("channel", value=channel),
                                           Parameter("rig_state_rate", value=RIG_STATE_RATE),
                                           Parameter("bus_config", value=str(cfg.source or ""))])
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spin = threading.Thread(target=executor.spin, daemon=True)
    try:
        node.trigger_configure()
        if node.cycle is None:
            raise RuntimeError("vsm_driver did not configure")
        spin.start()
        node.trigger_activate()
        if node.cycle.state != "RUNNING":
            raise RuntimeError(f"vsm_driver did not activate: {node.cycle.fault_reason}")
        q0 = node.cycle.snapshot().measurement.actuator_positions.copy()
        controller = _start_controller_process(q0, TRIALS_500 * (DURATION_500 + 1.0) + 3.0)
        node.cycle.wait_cycles(500, 5.0)
        trials = []
        for _ in range(TRIALS_500):
            probe = _start_host_probe(cfg.cycle_period, DURATION_500)
            node.cycle.record_timing()
            cpu0, t0, ticks0 = _cpu_seconds(), time.monotonic(), _cpu_ticks()
            node.cycle.wait_cycles(int(DURATION_500 / cfg.cycle_period), DURATION_500 * 3)
            seconds, cpu = time.monotonic() - t0, _cpu_seconds() - cpu0
            trial = _figures(node.cycle, seconds, cpu, "")
            trial["cpu_steal_fraction"] = _steal_fraction(ticks0, _cpu_ticks())
            trial.update(_host_probe_figures(probe, ""))
            trial["period_err_p99_vs_host"] = trial["period_err_us_p99"] / trial["waiter_baseline_p99_us"]
            trials.append(trial)
        out = _combine_trials(trials)
        out["ros_side"] = 1
        out["rig_state_msgs_received"] = _controller_messages(controller)
        out["commands_rejected"] = node._rejected
        out["driver_state_after"] = str(node.cycle.state)
        out["fault_reason"] = node.cycle.fault_reason
        node.trigger_deactivate()
        return out
    finally:
        executor.shutdown()
        if spin.is_alive():
            spin.join(timeout=2.0)
        node.safe_stop()
        node.destroy_node()
        rclpy.shutdown()
        sim.stop()


def _start_sim(cfg):
    """vsm_sim's simulated rig (quasi-static model) on cfg's in-process virtual channel."""
    import can

    from vsm_control.driver.safety import load_safety_limits
    from vsm_sim.devices import SimRig
    from vsm_sim.quasistatic_rig import QuasiStaticRig

    bus = can.Bus(interface="virtual", channel=cfg.channel)
    return SimRig(cfg, QuasiStaticRig(load_safety_limits().params), bus=bus).start()


def _run_1khz(cfg) -> dict:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    from vsm_control import topics
    from vsm_control.driver.bringup import bring_down, bring_up
    from vsm_control.driver.diagnostics import build_diagnostics
    from vsm_control.driver.messages import build_joint_state, build_rig_state
    from vsm_control.driver.publishing import CyclePublisher, cycles_per_publication
    from vsm_control.driver.safety import CommandRejected, load_safety_limits
    from vsm_interfaces.msg import ActuatorCommand, RigState

    channel = f"bench-driver-1k-{os.getpid()}-{next(_channels)}"
    fast = cfg.with_overrides(channel=channel, cycle_period=0.001)
    limits = load_safety_limits()
    sim = _start_sim(fast)
    rclpy.init()
    node = rclpy.create_node("vsm_driver_1khz")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spin = threading.Thread(target=executor.spin, daemon=True)
    session = None
    publisher = None
    try:
        session = bring_up(fast, limits, check_load=False)
        cycle, bus = session.cycle, session.bus
        rig_pub = node.create_publisher(RigState, topics.RIG_STATE, topics.STATE_QOS)
        joint_pub = node.create_publisher(JointState, topics.JOINT_STATES, topics.STATE_QOS)
        diag_pub = node.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, topics.STATE_QOS)

        def on_command(msg):
            try:
                cycle.command_actuators(list(msg.actuator_lengths), msg.velocity_limit)
            except CommandRejected:
                pass

        def publish_state():
            snap = cycle.snapshot()
            now = node.get_clock().now().to_msg()
            rig_pub.publish(build_rig_state(snap, now))
            js = build_joint_state(snap, now)
            if js is not None:
                joint_pub.publish(js)

        def publish_diag():
            arr = DiagnosticArray()
            arr.status = build_diagnostics(cycle.snapshot(), bus.cfg, bus.load, limits)
            diag_pub.publish(arr)

        node.create_subscription(ActuatorCommand, topics.ACTUATOR_COMMAND, on_command, topics.COMMAND_QOS)
        publisher = CyclePublisher()
        publisher.add(cycle, "rig_state", cycles_per_publication(RIG_STATE_RATE, fast.cycle_period),
                      publish_state)
        publisher.add(cycle, "diagnostics", cycles_per_publication(limits.diagnostics_rate, fast.cycle_period),
                      publish_diag)
        publisher.start()
        q0 = cycle.snapshot().measurement.actuator_positions.copy()
        spin.start()
        controller = _start_controller_process(q0, DURATION_1K + 4.0, claim=False)
        cycle.wait_cycles(1000, 5.0)
        probe = _start_host_probe(fast.cycle_period, DURATION_1K)
        cycle.record_timing()
        cpu0, t0, ticks0 = _cpu_seconds(), time.monotonic(), _cpu_ticks()
        cycle.wait_cycles(int(DURATION_1K / fast.cycle_period), DURATION_1K * 3)
        seconds, cpu = time.monotonic() - t0, _cpu_seconds() - cpu0
        out = _figures(cycle, seconds, cpu, "_1khz")
        out["cpu_steal_fraction_1khz"] = _steal_fraction(ticks0, _cpu_ticks())
        out.update(_host_probe_figures(probe, "_1khz"))
        out["period_err_p99_vs_host_1khz"] = out["period_err_us_p99_1khz"] / out["waiter_baseline_p99_us_1khz"]
        out["ros_side_1khz"] = 1
        out["rig_state_msgs_received_1khz"] = _controller_messages(controller)
        out["driver_state_after_1khz"] = str(cycle.state)
        return out
    finally:
        executor.shutdown()
        if spin.is_alive():
            spin.join(timeout=2.0)
        if publisher is not None:
            publisher.stop()
        if session is not None:
            bring_down(session)
        sim.stop()
        node.destroy_node()
        rclpy.shutdown()


def _start_rig_process():
    """`vsm_sim rig --serve 127.0.0.1:PORT` as its own process (as tests/driver/test_driver_remote_rig.py):
    the simulated devices answer from that process, so they share no GIL with the driver."""
    import socket
    import subprocess

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "ros2_ws" / "src" / p) for p in ("vsm_control", "vsm_sim")]
                                        + [env.get("PYTHONPATH", "")])
    proc = subprocess.Popen([sys.executable, "-m", "vsm_sim.rig", "--serve", f"127.0.0.1:{port}"],
                            stdout=subprocess.PIPE, text=True, env=env)
    line = proc.stdout.readline()
    if not line.startswith("vsm_sim rig ready on remote"):
        proc.kill()
        raise RuntimeError(f"vsm_sim rig process did not start: {line!r}")
    return proc, port


def _remote_window(cycle, seconds: float) -> dict:
    cycle.record_timing()
    cpu0, t0 = _cpu_seconds(), time.monotonic()
    cycle.wait_cycles(int(seconds / cycle.period), seconds * 3)
    elapsed, cpu = time.monotonic() - t0, _cpu_seconds() - cpu0
    fig = _figures(cycle, elapsed, cpu, "_remote")
    fig["remote_cycle_hz"] = fig.pop("cycle_hz_remote")
    return fig


def _run_remote(cfg) -> dict:
    """The driver cycle (no ROS side) against the devices in their own process over python-can-remote
    on 127.0.0.1, at the highest rate of REMOTE_PERIODS whose scan window is REMOTE_GOAL complete
    (the drives enabled and holding)."""
    from vsm_control.driver.bringup import bring_down, bring_up
    from vsm_control.driver.safety import load_safety_limits

    limits = load_safety_limits()
    proc, port = _start_rig_process()
    scan = []
    out: dict = {}
    try:
        for period in REMOTE_PERIODS:
            remote = cfg.with_overrides(interface="remote", channel=f"ws://127.0.0.1:{port}/", cycle_period=period,
                                        sdo_timeout=REMOTE_SDO_TIMEOUT)
            session = bring_up(remote, limits)
            try:
                session.cycle.wait_cycles(int(1.0 / period), 5.0)
                probe = _remote_window(session.cycle, REMOTE_SCAN_SECONDS)
                scan.append([period, round(probe["complete_fraction_remote"], 5)])
                if probe["complete_fraction_remote"] < REMOTE_GOAL and period != REMOTE_PERIODS[-1]:
                    continue
                trials = []
                for _ in range(TRIALS_500):
                    host = _start_host_probe(period, REMOTE_SECONDS)
                    trial = _remote_window(session.cycle, REMOTE_SECONDS)
                    host_fig = _host_probe_figures(host, "_remote")
                    trial["waiter_baseline_p99_us_remote"] = host_fig["waiter_baseline_p99_us_remote"]
                    trial["host_wake_late_us_p99_remote"] = host_fig["host_wake_late_us_p99_remote"]
                    trial["period_err_p99_vs_host_remote"] = (trial["period_err_us_p99_remote"]
                                                              / host_fig["waiter_baseline_p99_us_remote"])
                    trials.append(trial)
                out = _combine_trials(trials)
                out.pop("trials", None)
                out["remote_cycle_period_s"] = period
                out["driver_state_after_remote"] = str(session.cycle.state)
                out["fault_reason_remote"] = session.cycle.fault_reason
                break
            finally:
                bring_down(session)
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    out["remote_scan_period_complete"] = scan
    return out


def run() -> dict:
    cfg = load_bus_config(_bus_config_file())
    load = compute_bus_load(cfg)
    load_1k = compute_bus_load(cfg, cycle_period=0.001)
    out = {
        "loadavg_1min": os.getloadavg()[0],
        "rig_state_rate_hz": RIG_STATE_RATE,
        "frames_per_cycle": load.cyclic_frames,
        "bits_per_cycle": load.cyclic_bits,
        "bits_per_cycle_unstuffed": load.cyclic_bits_nominal,
        "bus_load_fraction": load.load_fraction,
        "worst_cycle_fraction": load.worst_cycle_fraction,
        "bus_limited_rate_hz": load.max_cycle_rate,
        "bus_load_fraction_1khz": load_1k.load_fraction,
        "timer_baseline_p99_us": _timer_baseline(cfg, cfg.cycle_period, 2.0),
    }
    # A part that fails (e.g. the driver does not activate) is reported with its reason and the
    # other parts still run.
    for name, part in (("500hz", _run_500), ("1khz", _run_1khz), ("remote", _run_remote)):
        if name == "1khz":
            out["timer_baseline_p99_us_1khz"] = _timer_baseline(cfg, 0.001, 2.0)
        try:
            out.update(part(cfg))
        except Exception as exc:  # noqa: BLE001 - the reason goes into the results
            out[f"error_{name}"] = f"{type(exc).__name__}: {exc}"
    if "cycle_hz" in out:
        out["rate_vs_bus_limit"] = out["cycle_hz"] / load.max_cycle_rate
    if "cycle_hz_1khz" in out:
        out["rate_vs_bus_limit_1khz"] = out["cycle_hz_1khz"] / load.max_cycle_rate
    return out


if __name__ == "__main__":
    for key, value in run().items():
        print(f"{key:36s} {value}")
