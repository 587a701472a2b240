"""Timing samples of the driver cycle for the benchmark (bench/bench_driver.py), and their statistics.

The cycle only appends raw samples, and only while a `TimingSamples` is attached
(DriverCycle.record_timing); the statistics are computed here, outside the cycle thread.
  period error  |actual - ideal SYNC send time| [s]
  complete      every cyclic TPDO of the previous cycle arrived before this SYNC
  compute       the cycle's own work after the SYNC [s]
  margin        the deadline waiter's wake margin [s] (vsm_control.driver.timing)
  cpu           the cycle thread's CPU time for the cycle's work [s] (time.thread_time_ns: feedback
                decoding, checks, state machine, RPDO encoding and the sends; not the wait for the
                deadline nor for the GIL, so host noise does not hide the driver's own cost)

Always on, for /diagnostics: `CycleCpuWindow`, a preallocated ring of the last cycles' CPU times
(one store per cycle, no allocation); its median / p99 are taken on request, outside the cycle thread.
"""
from __future__ import annotations

import math
from array import array
from collections import deque
from dataclasses import dataclass, field

import numpy as np

MAX_SAMPLES = 200_000           # per window (400 s at 500 Hz)


def _window() -> deque:
    return deque(maxlen=MAX_SAMPLES)


@dataclass
class TimingSamples:
    period_errors: deque = field(default_factory=_window)     # signed [s]
    complete: deque = field(default_factory=_window)
    compute: deque = field(default_factory=_window)           # [s]
    margin: deque = field(default_factory=_window)            # [s]
    cpu: deque = field(default_factory=_window)               # [s] thread CPU time of the cycle's work

    def add(self, period_error: float, complete: bool, compute: float, margin: float,
            cpu: float = math.nan) -> None:
        self.period_errors.append(period_error)
        self.complete.append(complete)
        self.compute.append(compute)
        self.margin.append(margin)
        self.cpu.append(cpu)


class CycleCpuWindow:
    """The cycle thread's CPU time [ns] of the last `size` cycles, in a preallocated ring."""

    def __init__(self, size: int):
        if size < 1:
            raise ValueError("CycleCpuWindow: size must be >= 1")
        self._ns = array("q", bytes(8 * size))
        self._size = size
        self._next = 0
        self.count = 0            # cycles recorded in total

    def add(self, ns: int) -> None:
        """Called by the cycle thread once per cycle: one store, no allocation."""
        i = self._next
        self._ns[i] = ns
        self._next = i + 1 if i + 1 < self._size else 0
        self.count += 1

    def stats(self, period: float) -> tuple[float, float, float]:
        """(median [us], p99 [us], p99 / period) over the window; NaN before the first cycle."""
        n = min(self.count, self._size)
        if n == 0:
            return math.nan, math.nan, math.nan
        ordered = sorted(self._ns[:n])
        median = ordered[n // 2] if n % 2 else 0.5 * (ordered[n // 2 - 1] + ordered[n // 2])
        p99 = ordered[min(n - 1, math.ceil(0.99 * n) - 1)]
        return median * 1e-3, p99 * 1e-3, p99 * 1e-9 / period


def timing_stats(samples: TimingSamples, period: float | None = None) -> dict[str, float]:
    """Cycle count, complete-cycle fraction (the first cycle of a window has no predecessor),
    period error median / p99 / max [us], compute median [us], wake margin median / max [us],
    the cycle's CPU time median / p99 [us] and (with the cycle `period` [s]) its p99 share of it."""
    errs = np.abs(np.array(samples.period_errors)) * 1e6
    comp = np.array(samples.complete, dtype=bool)
    if errs.size == 0:
        return {}
    cpu = np.array(samples.cpu, dtype=float) * 1e6
    cpu = cpu[np.isfinite(cpu)]
    cpu_median = float(np.median(cpu)) if cpu.size else math.nan
    cpu_p99 = float(np.percentile(cpu, 99)) if cpu.size else math.nan
    return {"cycle_cpu_us_median": cpu_median, "cycle_cpu_us_p99": cpu_p99,
            "cycle_cpu_share_p99": cpu_p99 * 1e-6 / period if period else math.nan,
            "cycles": int(errs.size), "complete_fraction": float(comp[1:].mean()) if comp.size > 1 else 0.0,
            "period_err_us_median": float(np.median(errs)), "period_err_us_p99": float(np.percentile(errs, 99)),
            "period_err_us_max": float(errs.max()),
            "compute_us_median": float(np.median(samples.compute) * 1e6),
            "wake_margin_us_median": float(np.median(samples.margin) * 1e6),
            "wake_margin_us_max": float(np.max(samples.margin) * 1e6)}
