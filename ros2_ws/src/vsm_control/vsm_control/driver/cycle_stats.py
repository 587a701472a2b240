"""Timing samples of the driver cycle for the benchmark (bench/bench_driver.py), and their statistics.

The cycle only appends raw samples, and only while a `TimingSamples` is attached
(DriverCycle.record_timing); the statistics are computed here, outside the cycle thread.
  period error  |actual - ideal SYNC send time| [s]
  complete      every cyclic TPDO of the previous cycle arrived before this SYNC
  compute       the cycle's own work after the SYNC [s]
  margin        the deadline waiter's wake margin [s] (vsm_control.driver.timing)
"""
from __future__ import annotations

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

    def add(self, period_error: float, complete: bool, compute: float, margin: float) -> None:
        self.period_errors.append(period_error)
        self.complete.append(complete)
        self.compute.append(compute)
        self.margin.append(margin)


def timing_stats(samples: TimingSamples) -> dict[str, float]:
    """Cycle count, complete-cycle fraction (the first cycle of a window has no predecessor),
    period error median / p99 / max [us], compute median [us], wake margin median / max [us]."""
    errs = np.abs(np.array(samples.period_errors)) * 1e6
    comp = np.array(samples.complete, dtype=bool)
    if errs.size == 0:
        return {}
    return {"cycles": int(errs.size), "complete_fraction": float(comp[1:].mean()) if comp.size > 1 else 0.0,
            "period_err_us_median": float(np.median(errs)), "period_err_us_p99": float(np.percentile(errs, 99)),
            "period_err_us_max": float(errs.max()),
            "compute_us_median": float(np.median(samples.compute) * 1e6),
            "wake_margin_us_median": float(np.median(samples.margin) * 1e6),
            "wake_margin_us_max": float(np.max(samples.margin) * 1e6)}
