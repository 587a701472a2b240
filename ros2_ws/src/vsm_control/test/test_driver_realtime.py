"""The cycle thread's real-time settings (vsm_control.driver.realtime), applied in a thread of their
own as the cycle applies them: what the OS grants is in effect, what it refuses is logged with the
reason and the thread goes on; and the benchmark statistics of raw timing samples (driver.cycle_stats)."""
from __future__ import annotations

import ctypes
import dataclasses
import logging
import math
import os
import sys
import threading

import pytest

from vsm_control.canbus.config import load_bus_config
from vsm_control.driver.cycle_stats import CycleCpuWindow, TimingSamples, timing_stats
from vsm_control.driver.realtime import apply_cycle_thread_settings, restore

PR_GET_TIMERSLACK = 30
CFG = load_bus_config()


def _in_thread(cfg, switch_interval: float = 0.0007):
    """Apply the settings in a new thread; return (settings, that thread's timer slack [ns], affinity)."""
    out = {}

    def run():
        settings = apply_cycle_thread_settings(cfg, switch_interval)
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        out["result"] = (settings, libc.prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0), os.sched_getaffinity(0),
                         sys.getswitchinterval())
        restore(settings)

    thread = threading.Thread(target=run)
    thread.start()
    thread.join(10.0)
    return out["result"]


def test_timer_slack_switch_interval_and_affinity_are_applied_and_restored():
    before = sys.getswitchinterval()
    cpu = min(os.sched_getaffinity(0))
    cfg = dataclasses.replace(CFG, timer_slack_ns=2000, cpu_affinity=(cpu,), gc_freeze=False)
    settings, slack, affinity, interval = _in_thread(cfg)
    assert slack == 2000 and affinity == {cpu} and interval == pytest.approx(0.0007)
    assert settings.refused == [] and f"CPU affinity [{cpu}]" in settings.applied
    assert sys.getswitchinterval() == pytest.approx(before)             # restored when the thread ends
    assert len(os.sched_getaffinity(0)) >= 1                            # this thread untouched


def test_gc_freeze_holds_while_the_cycle_runs_and_frozen_garbage_is_collectable_after():
    """gc.freeze() while the cycle thread runs; unfrozen when it ends, so a cycle of objects that
    became garbage meanwhile (a stopped node and its rclpy context) is collected again."""
    import gc
    import weakref

    class Cyclic:
        pass

    garbage = Cyclic()
    garbage.self = garbage
    ref = weakref.ref(garbage)
    del garbage
    out = {}

    def run():
        settings = apply_cycle_thread_settings(dataclasses.replace(CFG, gc_freeze=True), 0.0007)
        out["frozen"] = gc.get_freeze_count()
        restore(settings)

    thread = threading.Thread(target=run)
    thread.start()
    thread.join(10.0)
    assert out["frozen"] > 0 and gc.get_freeze_count() == 0
    gc.collect()
    assert ref() is None


def test_refused_settings_are_logged_with_the_reason_and_the_thread_runs_on(caplog):
    cfg = dataclasses.replace(CFG, cpu_affinity=(4095,), gc_freeze=False)     # no such CPU
    with caplog.at_level(logging.WARNING, logger="vsm_control.driver.realtime"):
        settings, slack, _, _ = _in_thread(cfg)
    assert slack == CFG.timer_slack_ns
    assert len(settings.refused) == 1 and settings.refused[0].startswith("CPU affinity [4095]: OSError")
    assert "cycle thread runs without CPU affinity [4095] (OSError" in caplog.text


def test_sched_fifo_is_applied_or_refused_with_a_reason():
    cfg = dataclasses.replace(CFG, sched_fifo_priority=1, gc_freeze=False)
    policy = {}

    def run():
        s = apply_cycle_thread_settings(cfg, sys.getswitchinterval())
        policy["settings"], policy["policy"] = s, os.sched_getscheduler(0)
        restore(s)

    thread = threading.Thread(target=run)
    thread.start()
    thread.join(10.0)
    settings = policy["settings"]
    if "SCHED_FIFO priority 1" in settings.applied:            # CAP_SYS_NICE: granted
        assert policy["policy"] == os.SCHED_FIFO
    else:                                                       # refused: the reason, default policy kept
        assert settings.refused[0].startswith("SCHED_FIFO priority 1: PermissionError")
        assert policy["policy"] == os.SCHED_OTHER


def test_timing_stats_of_known_samples():
    samples = TimingSamples()
    for i in range(101):                     # period errors -50..50 us, every 10th cycle incomplete
        samples.add((i - 50) * 1e-6, i % 10 != 0, 100e-6 + i * 1e-6, 300e-6, 50e-6 + i * 1e-6)
    stats = timing_stats(samples, 0.002)
    assert stats["cycles"] == 101
    assert stats["complete_fraction"] == pytest.approx(90 / 100)        # the first cycle has no predecessor
    assert stats["period_err_us_median"] == pytest.approx(25.0)         # median of |-50..50| us
    assert stats["period_err_us_max"] == pytest.approx(50.0)
    assert stats["period_err_us_p99"] == pytest.approx(50.0)
    assert stats["compute_us_median"] == pytest.approx(150.0)
    assert stats["wake_margin_us_median"] == stats["wake_margin_us_max"] == pytest.approx(300.0)
    assert stats["cycle_cpu_us_median"] == pytest.approx(100.0)          # 50..150 us
    assert stats["cycle_cpu_us_p99"] == pytest.approx(149.0)             # numpy's linear p99 of 101 values
    assert stats["cycle_cpu_share_p99"] == pytest.approx(149e-6 / 0.002)
    assert timing_stats(TimingSamples()) == {}


def _locked_kb() -> int:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmLck:"))


def test_mlockall_locks_the_process_memory_when_permitted_and_is_undone():
    cfg = dataclasses.replace(CFG, mlockall=True, gc_freeze=False)
    out = {}

    def run():
        s = apply_cycle_thread_settings(cfg, sys.getswitchinterval())
        out["settings"], out["locked_kb"] = s, _locked_kb()
        restore(s)

    thread = threading.Thread(target=run)
    thread.start()
    thread.join(10.0)
    settings = out["settings"]
    assert "mlockall" in settings.applied and settings.refused == []        # root: CAP_IPC_LOCK
    rss_kb = int(open("/proc/self/statm").read().split()[1]) * os.sysconf("SC_PAGE_SIZE") // 1024
    assert out["locked_kb"] >= 0.5 * rss_kb          # the resident pages (and all later ones) were locked
    assert _locked_kb() == 0 and not settings.locked_memory                 # munlockall at the end


def test_sched_fifo_in_force_as_root():
    cfg = dataclasses.replace(CFG, sched_fifo_priority=7, gc_freeze=False)
    out = {}

    def run():
        s = apply_cycle_thread_settings(cfg, sys.getswitchinterval())
        out["settings"], out["param"] = s, os.sched_getparam(0).sched_priority
        restore(s)

    thread = threading.Thread(target=run)
    thread.start()
    thread.join(10.0)
    assert out["settings"].policy == "SCHED_FIFO 7" and out["param"] == 7
    assert os.sched_getscheduler(0) == os.SCHED_OTHER                       # only the cycle thread


# A process without CAP_SYS_NICE / CAP_IPC_LOCK (dropped with capset) and with rtprio 0 and a small
# memlock limit (what /etc/security/limits.conf gives an ordinary user by default): the OS refuses
# SCHED_FIFO and mlockall, and a CPU that does not exist is refused too; the thread runs on without.
UNPRIVILEGED = r"""
import ctypes, dataclasses, json, logging, resource, sys, threading
resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
resource.setrlimit(resource.RLIMIT_MEMLOCK, (65536, 65536))
libc = ctypes.CDLL("libc.so.6", use_errno=True)
header, data = (ctypes.c_uint32 * 2)(0x20080522, 0), (ctypes.c_uint32 * 6)()
assert libc.capget(header, data) == 0
for i in range(6):
    data[i] &= ~((1 << 23) | (1 << 14))                 # CAP_SYS_NICE, CAP_IPC_LOCK
assert libc.capset(header, data) == 0
from vsm_control.canbus.config import load_bus_config
from vsm_control.driver.realtime import apply_cycle_thread_settings, restore
logging.basicConfig(level=logging.WARNING, stream=sys.stdout, format="LOG %(message)s")
cfg = dataclasses.replace(load_bus_config(), sched_fifo_priority=50, mlockall=True, cpu_affinity=(4095,),
                          gc_freeze=False)
out = {}
def run():
    s = apply_cycle_thread_settings(cfg, sys.getswitchinterval())
    out.update(refused=s.refused, applied=s.applied, policy=s.policy)
    restore(s)
t = threading.Thread(target=run); t.start(); t.join(10)
print("RESULT " + json.dumps(out), flush=True)
"""


def test_refused_sched_fifo_mlockall_and_affinity_fall_back_with_the_logged_reason():
    import json
    import subprocess

    proc = subprocess.run([sys.executable, "-c", UNPRIVILEGED], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(next(line for line in proc.stdout.splitlines() if line.startswith("RESULT "))[7:])
    refused = result["refused"]
    assert [r.split(":")[0] for r in refused] == ["SCHED_FIFO priority 50", "CPU affinity [4095]", "mlockall"]
    assert refused[0].startswith("SCHED_FIFO priority 50: PermissionError")
    assert "Cannot allocate memory" in refused[2] or "Operation not permitted" in refused[2]
    assert result["policy"] == "SCHED_OTHER" and result["applied"][0].startswith("timer slack")
    for what in ("SCHED_FIFO priority 50 (PermissionError", "CPU affinity [4095] (OSError", "mlockall (OSError"):
        assert f"LOG cycle thread runs without {what}" in proc.stdout


def test_cycle_cpu_window_ring_statistics():
    window = CycleCpuWindow(100)
    assert all(math.isnan(v) for v in window.stats(0.002))
    for ns in range(1, 251):                     # 250 cycles: the ring keeps 151..250 us
        window.add(ns * 1000)
    median, p99, share = window.stats(0.002)
    assert window.count == 250
    assert median == pytest.approx(200.5) and p99 == pytest.approx(249.0)
    assert share == pytest.approx(249e-6 / 0.002)
    with pytest.raises(ValueError):
        CycleCpuWindow(0)
