"""Publishing phase-locked to the driver cycle (no ROS import: the node passes its publish calls).

Why not executor timers: a timer fires at a random phase of the SYNC cycle, and building and
serialising a RigState holds Python's GIL for a few hundred microseconds, so now and then it holds
it just when the cycle thread must send the next SYNC. Here the cycle thread only sets a flag every
`every` cycles, right after it has sent its RPDOs; a publisher thread then does the work in the
part of the cycle that is not time-critical (the pattern of realtime_tools' RealtimePublisher in
ros2_control), and the executor wakes only for commands and services.
"""
from __future__ import annotations

import logging
import math
import threading
from typing import Callable

logger = logging.getLogger(__name__)


def cycles_per_publication(rate: float, cycle_period: float) -> int:
    """Driver cycles between two publications: the fewest that keep the rate at most `rate` [Hz]
    (at least 1: at most once a cycle)."""
    return max(1, math.ceil(1.0 / (rate * cycle_period) - 1e-9))


class CyclePublisher:
    """Runs each registered publish callback in its own thread every `every` driver cycles.

    A callback that is still busy when it is due again is not queued twice (the publication is
    skipped, and counted in `skipped`), so a slow subscriber side never backs up into the cycle.
    """

    def __init__(self, name: str = "vsm-driver-publisher"):
        self._name = name
        self._cond = threading.Condition()
        self._due: dict[str, bool] = {}
        self._callbacks: dict[str, Callable[[], None]] = {}
        self._thread: threading.Thread | None = None
        self._stopping = False
        self._listeners: list[tuple[object, tuple]] = []
        self.published: dict[str, int] = {}
        self.skipped: dict[str, int] = {}

    def add(self, cycle, key: str, every: int, callback: Callable[[], None]) -> None:
        """Publish `callback` every `every` cycles of `cycle` (a DriverCycle)."""
        if every < 1:
            raise ValueError(f"{key}: every must be >= 1 cycle, got {every}")
        self._callbacks[key] = callback
        self._due[key] = False
        self.published[key] = self.skipped[key] = 0
        listener = (every, lambda _n, k=key: self._mark_due(k))
        cycle.cycle_listeners.append(listener)
        self._listeners.append((cycle, listener))

    def start(self) -> "CyclePublisher":
        self._stopping = False
        self._thread = threading.Thread(target=self._run, name=self._name, daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the thread and detach from the cycles (a publication in progress finishes first)."""
        for cycle, listener in self._listeners:
            if listener in cycle.cycle_listeners:
                cycle.cycle_listeners.remove(listener)
        self._listeners = []
        with self._cond:
            self._stopping = True
            self._cond.notify()
        if self._thread is not None:
            self._thread.join(timeout)
        self._thread = None

    def _mark_due(self, key: str) -> None:
        # In the cycle thread: a flag and a notify, nothing else.
        with self._cond:
            if self._due[key]:
                self.skipped[key] += 1
            self._due[key] = True
            self._cond.notify()

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._stopping and not any(self._due.values()):
                    self._cond.wait()
                if self._stopping:
                    return
                keys = [k for k, due in self._due.items() if due]
                for k in keys:
                    self._due[k] = False
            for k in keys:
                try:
                    self._callbacks[k]()
                    self.published[k] += 1
                except Exception:  # publishing must not end the thread
                    logger.exception("publishing %s failed", k)
