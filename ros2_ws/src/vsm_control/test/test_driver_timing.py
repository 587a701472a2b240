"""The cycle thread's deadline waiter (vsm_control.driver.timing) and the cycle-locked publisher
(vsm_control.driver.publishing), with a simulated clock: times in seconds."""
from __future__ import annotations

import sys
import threading

import pytest

from vsm_control.canbus.config import load_bus_config
from vsm_control.driver.publishing import CyclePublisher, cycles_per_publication
from vsm_control.driver.timing import DeadlineWaiter, WakeMarginPolicy

PERIOD = 0.002              # [s]
SPIN_STEP = 1e-6            # [s] simulated time one clock read takes while spinning


class SimulatedHost:
    """A monotonic clock that advances SPIN_STEP per read, and a sleep that returns `lateness` [s]
    after the requested time (the OS wake-up latency plus the GIL wait of a real host)."""

    def __init__(self, lateness: float = 0.0):
        self.now = 100.0
        self.lateness = lateness
        self.sleeps: list[float] = []

    def clock(self) -> float:
        self.now += SPIN_STEP
        return self.now

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.now += seconds + (self.lateness if seconds > 0 else SPIN_STEP)


def policy(**overrides) -> WakeMarginPolicy:
    values = dict(margin_min=0.0003, margin_max=0.0008, quantile=0.99, guard=0.00005, window=200,
                  update_every=50, hold=0.00015, spin_switch_interval=0.005, run_switch_interval=0.0005)
    values.update(overrides)
    return WakeMarginPolicy(**values)


def run_cycles(waiter: DeadlineWaiter, host: SimulatedHost, n: int) -> list[float]:
    """Wait for n deadlines one PERIOD apart; returns each return time minus its deadline [s]."""
    errors = []
    deadline = host.now + PERIOD
    for _ in range(n):
        waiter.wait(deadline)
        errors.append(host.now - deadline)
        waiter.after_sync()
        deadline += PERIOD
    return errors


def test_on_a_prompt_host_the_margin_stays_at_its_minimum_and_deadlines_are_met():
    host = SimulatedHost(lateness=20e-6)
    waiter = DeadlineWaiter(policy(), clock=host.clock, sleep=host.sleep, switch_gil=False)
    errors = run_cycles(waiter, host, 300)
    assert waiter.margin == pytest.approx(0.0003)
    assert min(errors) >= 0.0 and max(errors) <= 2 * SPIN_STEP
    # It slept every period until `margin` before the deadline (then spun).
    assert max(s for s in host.sleeps if s > 0) == pytest.approx(PERIOD - 0.0003, abs=1e-5)


def test_the_margin_grows_to_cover_slow_wake_ups_and_the_deadline_is_still_met():
    host = SimulatedHost(lateness=500e-6)          # later than margin_min: the first cycles miss
    waiter = DeadlineWaiter(policy(), clock=host.clock, sleep=host.sleep, switch_gil=False)
    errors = run_cycles(waiter, host, 300)
    assert max(errors[:40]) == pytest.approx(500e-6 - 300e-6, abs=5e-6)
    # After one update: quantile of the lateness (500 us) + guard (50 us).
    assert waiter.margin == pytest.approx(550e-6, abs=5e-6)
    assert max(errors[60:]) <= 2 * SPIN_STEP
    assert not waiter.saturated


def test_a_lateness_beyond_margin_max_falls_back_to_the_minimum_margin():
    host = SimulatedHost(lateness=1.2e-3)         # more than margin_max can cover
    waiter = DeadlineWaiter(policy(), clock=host.clock, sleep=host.sleep, switch_gil=False)
    run_cycles(waiter, host, 120)
    assert waiter.saturated
    assert waiter.margin == pytest.approx(0.0003)


def test_a_passed_deadline_returns_at_once_without_sleeping():
    host = SimulatedHost()
    waiter = DeadlineWaiter(policy(), clock=host.clock, sleep=host.sleep, switch_gil=False)
    start = host.now
    waiter.wait(start - 0.01)
    assert host.sleeps == [] and host.now - start <= 2 * SPIN_STEP


def test_the_gil_switch_interval_is_raised_only_around_the_sync():
    previous = sys.getswitchinterval()
    host = SimulatedHost()
    waiter = DeadlineWaiter(policy(), clock=host.clock, sleep=host.sleep, switch_gil=True)
    try:
        waiter.wait(host.now + PERIOD)
        assert sys.getswitchinterval() == pytest.approx(0.005)
        waiter.after_sync()
        assert sys.getswitchinterval() == pytest.approx(0.0005)
    finally:
        sys.setswitchinterval(previous)


@pytest.mark.parametrize("bad", [dict(margin_min=0.001, margin_max=0.0005), dict(quantile=0.0),
                                 dict(window=0), dict(guard=-1e-6), dict(run_switch_interval=0.0)])
def test_inconsistent_policies_are_refused(bad):
    with pytest.raises(ValueError, match="wake margin"):
        policy(**bad)


def test_the_policy_comes_from_the_bus_configuration():
    cfg = load_bus_config()
    p = WakeMarginPolicy.from_bus_config(cfg)
    assert (p.margin_min, p.margin_max, p.hold) == (cfg.wake_margin_min, cfg.wake_margin_max, cfg.wake_hold)
    assert p.run_switch_interval == cfg.gil_switch_interval
    # A shorter cycle caps the margins at max_spin_share of its period.
    fast = WakeMarginPolicy.from_bus_config(cfg, 0.001)
    assert fast.margin_max == pytest.approx(cfg.wake_max_spin_share * 0.001)
    assert fast.margin_min <= fast.margin_max and fast.hold <= fast.margin_max


class FakeCycle:
    def __init__(self):
        self.cycle_listeners = []
        self.cycles = 0

    def run(self, n: int) -> None:
        for _ in range(n):
            self.cycles += 1
            for every, listener in self.cycle_listeners:
                if self.cycles % every == 0:
                    listener(self.cycles)


def test_cycle_publisher_publishes_every_nth_cycle_from_its_own_thread():
    cycle = FakeCycle()
    calls = {"state": [], "diag": []}
    done = threading.Event()

    def record(key):
        def callback():
            calls[key].append(threading.current_thread().name)
            if len(calls["state"]) == 5:
                done.set()
        return callback

    pub = CyclePublisher(name="test-publisher")
    pub.add(cycle, "state", 10, record("state"))
    pub.add(cycle, "diag", 25, record("diag"))
    pub.start()
    try:
        for _ in range(50):         # one cycle at a time, giving the thread the time to publish
            cycle.run(1)
            if cycle.cycles % 10 == 0:
                assert _wait_for(lambda: pub.published["state"] == cycle.cycles // 10)
        assert done.wait(2.0)
        assert _wait_for(lambda: pub.published["diag"] == 2)
    finally:
        pub.stop()
    assert set(calls["state"]) == {"test-publisher"}
    assert len(calls["state"]) == 5 and len(calls["diag"]) == 2
    assert cycle.cycle_listeners == []          # detached on stop


def test_cycle_publisher_skips_rather_than_queues_when_the_callback_is_slow():
    cycle = FakeCycle()
    release = threading.Event()
    started = threading.Event()

    def slow():
        started.set()
        release.wait(2.0)

    pub = CyclePublisher()
    pub.add(cycle, "state", 1, slow)
    pub.start()
    try:
        cycle.run(1)
        assert started.wait(2.0)
        cycle.run(5)                 # due 5 more times while busy: one pending, 4 skipped
        release.set()
        assert _wait_for(lambda: pub.published["state"] == 2)
        assert pub.skipped["state"] == 4
    finally:
        release.set()
        pub.stop()


def test_cycle_publisher_refuses_a_zero_decimation():
    with pytest.raises(ValueError, match="every must be >= 1"):
        CyclePublisher().add(FakeCycle(), "state", 0, lambda: None)


def _wait_for(predicate, timeout: float = 2.0) -> bool:
    done = threading.Event()
    deadline = threading.Timer(timeout, done.set)
    deadline.start()
    try:
        while not done.is_set():
            if predicate():
                return True
            done.wait(0.001)
        return predicate()
    finally:
        deadline.cancel()


@pytest.mark.parametrize("rate, period, every", [(50.0, 0.002, 10), (100.0, 0.002, 5), (100.0, 0.004, 3),
                                                 (500.0, 0.002, 1), (2000.0, 0.002, 1), (2.0, 0.004, 125)])
def test_publication_decimation_never_exceeds_the_requested_rate(rate, period, every):
    assert cycles_per_publication(rate, period) == every
    assert 1.0 / (every * period) <= rate or every == 1
