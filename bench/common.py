"""Shared timing helpers for the benchmarks: medians and p99 of repeated calls."""
from __future__ import annotations

import statistics
import time
from typing import Callable


def percentile(samples: list[float], q: float) -> float:
    """q in [0, 100]; nearest-rank on the sorted samples."""
    ordered = sorted(samples)
    if not ordered:
        raise ValueError("no samples")
    rank = min(len(ordered) - 1, max(0, int(round(q / 100.0 * (len(ordered) - 1)))))
    return ordered[rank]


def time_calls(fn: Callable[[], object], repeats: int, warmup: int = 10) -> dict[str, float]:
    """Time `fn` `repeats` times; returns median, p99 and max in microseconds."""
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        fn()
        samples.append((time.perf_counter_ns() - t0) / 1e3)
    return {
        "median_us": statistics.median(samples),
        "p99_us": percentile(samples, 99),
        "max_us": max(samples),
        "n": repeats,
    }
