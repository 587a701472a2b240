"""The cycle thread's real-time settings (vsm_control.driver.realtime), applied in a thread of their
own as the cycle applies them: what the OS grants is in effect, what it refuses is logged with the
reason and the thread goes on; and the benchmark statistics of raw timing samples (driver.cycle_stats)."""
from __future__ import annotations

import ctypes
import dataclasses
import logging
import os
import sys
import threading

import pytest

from vsm_control.canbus.config import load_bus_config
from vsm_control.driver.cycle_stats import TimingSamples, timing_stats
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
        samples.add((i - 50) * 1e-6, i % 10 != 0, 100e-6 + i * 1e-6, 300e-6)
    stats = timing_stats(samples)
    assert stats["cycles"] == 101
    assert stats["complete_fraction"] == pytest.approx(90 / 100)        # the first cycle has no predecessor
    assert stats["period_err_us_median"] == pytest.approx(25.0)         # median of |-50..50| us
    assert stats["period_err_us_max"] == pytest.approx(50.0)
    assert stats["period_err_us_p99"] == pytest.approx(50.0)
    assert stats["compute_us_median"] == pytest.approx(150.0)
    assert stats["wake_margin_us_median"] == stats["wake_margin_us_max"] == pytest.approx(300.0)
    assert timing_stats(TimingSamples()) == {}
