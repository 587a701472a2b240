"""Waiting for the SYNC deadlines of the driver's cycle thread (monotonic clock, seconds).

Why not a plain sleep: a thread woken from sleep is late by the OS wake-up latency (tens of us on
a busy core, up to ~0.5 ms on an idle vCPU of a VM, which halts until the host runs it again) plus
the wait for Python's GIL, which another thread may hold for up to the switch interval. So the
waiter sleeps until `margin` before the deadline and then spins, holding the GIL, until the
deadline: the SYNC leaves on time if the wake-up was less late than the margin.

The margin adapts: it is the `quantile` of the wake-up lateness over the last `window` wake-ups,
plus `guard`, at least margin_min. On a quiet host it stays near margin_min (little CPU spent
spinning); with slow wake-ups it grows, up to margin_max of busy waiting per period. If even
margin_max would not cover that quantile (a contended host), it drops back to margin_min: spinning
then only takes CPU from the threads that must answer the SYNC.
The spin releases the GIL (sleep(0)) except for its last `hold` seconds, during which the GIL
switch interval is raised to `spin_switch_interval` so that no other thread can force the GIL away
just before the SYNC; `after_sync()` restores `run_switch_interval`.
"""
from __future__ import annotations

import sys
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable

import numpy as np


@dataclass(frozen=True)
class WakeMarginPolicy:
    margin_min: float            # [s]
    margin_max: float            # [s]
    quantile: float              # of the wake-up lateness, in (0, 1]
    guard: float                 # [s] added to that quantile
    window: int                  # wake-ups the quantile is taken over
    update_every: int            # wake-ups between margin updates
    hold: float                  # [s] the last part of the spin, holding the GIL
    spin_switch_interval: float  # [s] sys.setswitchinterval while spinning before the deadline
    run_switch_interval: float   # [s] sys.setswitchinterval for the rest of the cycle

    @classmethod
    def from_bus_config(cls, cfg, period: float | None = None) -> "WakeMarginPolicy":
        """From config/can_bus.yaml cycle.wake (and gil_switch_interval) for a cycle `period` [s]
        (default: the configured one): the margins are capped at max_spin_share of the period,
        so a shorter cycle spins less."""
        period = cfg.cycle_period if period is None else period
        margin_max = min(cfg.wake_margin_max, cfg.wake_max_spin_share * period)
        return cls(margin_min=min(cfg.wake_margin_min, margin_max), margin_max=margin_max,
                   quantile=cfg.wake_margin_quantile, guard=cfg.wake_margin_guard, window=cfg.wake_margin_window,
                   update_every=cfg.wake_margin_update_every, hold=min(cfg.wake_hold, margin_max),
                   spin_switch_interval=cfg.spin_switch_interval, run_switch_interval=cfg.gil_switch_interval)

    def __post_init__(self):
        if not 0.0 <= self.margin_min <= self.margin_max:
            raise ValueError("wake margin: need 0 <= margin_min <= margin_max")
        if not 0.0 < self.quantile <= 1.0:
            raise ValueError("wake margin: quantile must be in (0, 1]")
        if self.guard < 0.0 or self.window < 1 or self.update_every < 1:
            raise ValueError("wake margin: guard >= 0, window >= 1 and update_every >= 1 required")
        if self.spin_switch_interval <= 0.0 or self.run_switch_interval <= 0.0:
            raise ValueError("wake margin: switch intervals must be positive")


class DeadlineWaiter:
    """Sleep-then-spin waits for absolute deadlines, with the adaptive wake margin described above."""

    def __init__(self, policy: WakeMarginPolicy, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep, switch_gil: bool = True):
        self.policy = policy
        self.clock = clock
        self.sleep = sleep
        self.switch_gil = switch_gil
        self.margin = policy.margin_min
        self._lateness: deque = deque(maxlen=policy.window)
        self._since_update = 0
        self.saturated = False       # the lateness quantile exceeded margin_max at the last update

    def wait(self, deadline: float) -> None:
        """Return at `deadline` (or at once if it has passed), holding the GIL from then on."""
        clock = self.clock
        wake_at = deadline - self.margin
        now = clock()
        if wake_at > now:
            self.sleep(wake_at - now)
            now = clock()
            self._note_lateness(now - wake_at)
        hold_from = deadline - self.policy.hold
        while now < hold_from:
            self.sleep(0)           # releases the GIL: the receive threads keep running
            now = clock()
        if self.switch_gil:
            sys.setswitchinterval(self.policy.spin_switch_interval)
        while now < deadline:
            now = clock()

    def after_sync(self) -> None:
        """The time-critical part is over: let the other threads have the GIL as usual."""
        if self.switch_gil:
            sys.setswitchinterval(self.policy.run_switch_interval)

    def _note_lateness(self, late: float) -> None:
        self._lateness.append(late)
        self._since_update += 1
        if self._since_update >= self.policy.update_every:
            self._since_update = 0
            p = self.policy
            wanted = float(np.quantile(np.fromiter(self._lateness, float), p.quantile)) + p.guard
            # A margin that cannot cover the lateness only burns CPU the other threads need (on a
            # contended host that makes it worse): then spin as little as allowed.
            self.margin = max(p.margin_min, wanted) if wanted <= p.margin_max else p.margin_min
            self.saturated = wanted > p.margin_max
