"""SYNC-dated feedback times: which SYNC a synchronous TPDO answers, so that actuator velocities
are position differences over the time between the SYNCs the drives sampled at, not over the
jittered wall-clock interval between two cycles of the driver (a TPDO read one cycle late would
otherwise put two cycles of motion over one cycle's time: a spike of 2x and more).

A synchronous TPDO (transmission type 1) carries the position the drive latched at the SYNC it
answers, the last SYNC sent before it arrived. Times: the cycle's monotonic clock [s].
"""
from __future__ import annotations

import bisect
import math
from collections import deque

HISTORY = 64                # SYNCs remembered: far more than a TPDO may lag before the driver faults


class SyncHistory:
    """Send times of the recent SYNCs (the cycle thread records, the same thread dates)."""

    def __init__(self, size: int = HISTORY):
        self._times: deque[float] = deque(maxlen=size)

    def record(self, t_sync: float) -> None:
        self._times.append(t_sync)

    def dated(self, stamp: float) -> float:
        """The send time of the last SYNC before a TPDO received at `stamp`; NaN if none is known."""
        i = bisect.bisect_right(self._times, stamp)
        return self._times[i - 1] if i > 0 else math.nan
