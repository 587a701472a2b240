"""Test harness: the driver (vsm_control.driver.bringup: RigBus + DriverCycle) against vsm_sim's
simulated rig on python-can's in-process virtual bus, each test on its own channel. Real frames,
real canopen stack.

Synchronisation is by conditions with timeouts (`wait_until`, counted in driver cycles), never
by fixed sleeps.
"""
from __future__ import annotations

import contextlib
import functools
import itertools
import logging
import os
import time
from dataclasses import dataclass
from typing import Callable

import can
import numpy as np

from vsm_control.canbus.config import BusConfig, load_bus_config
from vsm_control.canbus.network import RigBus
from vsm_control.driver.bringup import bring_down, bring_up
from vsm_control.driver.cycle import DriverCycle
from vsm_control.driver.safety import SafetyLimits, load_safety_limits
from vsm_sim.devices import SimRig
from vsm_sim.faults import FaultInjector
from vsm_sim.quasistatic_rig import QuasiStaticRig

logging.getLogger("canopen").setLevel(logging.WARNING)
_channels = itertools.count()

#: Generous bound for anything the tests wait for [s]; the conditions are normally met in ms.
WAIT = 5.0
TEST_TIMING = {"feedback_missed_cycles": 50, "heartbeat_timeout": 0.5}


@dataclass
class Harness:
    """The driver cycle and the simulated rig of one test; `model` holds the rig's true state."""

    cfg: BusConfig
    limits: SafetyLimits
    rig: SimRig
    model: QuasiStaticRig
    faults: FaultInjector
    bus: RigBus
    cycle: DriverCycle

    def wait_until(self, condition: Callable[[], bool], timeout: float = WAIT, what: str = "condition") -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out waiting for {what} (driver {self.cycle.state}: "
                                     f"{self.cycle.fault_reason})")
            self.cycle.wait_cycles(1, timeout)

    def wait_cycles(self, n: int) -> None:
        assert self.cycle.wait_cycles(n, WAIT + n * self.cfg.cycle_period), "cycle stopped"

    def wait_fault(self, timeout: float = WAIT) -> str:
        self.wait_until(lambda: self.cycle.state == "FAULT", timeout, "FAULT")
        return self.cycle.fault_reason

    def wait_feedback_flowing(self) -> None:
        """Until every device's cyclic TPDOs have arrived again after this call."""
        since = time.monotonic()
        self.wait_until(lambda: all(fb.stamp > since for dev in self.bus.devices for fb in dev.cyclic_feedback),
                        what="feedback from every device")

    def measured(self):
        return self.cycle.snapshot().measurement

    def sim_states(self) -> list[str]:
        return [d.state for d in self.rig.drives]

    def command_toward(self, targets, until: Callable[[], bool], what: str, velocity: float = 0.0,
                       timeout: float = WAIT) -> None:
        """Keep sending a fresh ActuatorCommand (as a controller would) until `until()` holds."""
        deadline = time.monotonic() + timeout
        while not until():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out: {what} (driver {self.cycle.state}: {self.cycle.fault_reason})")
            if self.cycle.state == "RUNNING":
                self.cycle.command_actuators(targets, velocity)
            self.cycle.wait_cycles(5, timeout)


def home_actuator_positions(limits: SafetyLimits) -> np.ndarray:
    """q_a of the zero pose with every spring at zero force (each leg's own law, eq. 3.4)."""
    return limits.params.zero_pose_lengths - np.array([law.deflection(0.0) for law in limits.params.laws])


@functools.lru_cache(maxsize=None)
def _base_config() -> BusConfig:
    return load_bus_config()


@functools.lru_cache(maxsize=None)
def default_limits() -> SafetyLimits:
    return load_safety_limits()


@functools.lru_cache(maxsize=None)
def _sim_velocity_limits() -> tuple[float, float]:
    from vsm_sim.physics import load_sim_config
    sim = load_sim_config()
    return float(sim["vsm_drives"]["velocity_limit"]), float(sim["load_unit"]["velocity_limit"])


@contextlib.contextmanager
def rig_and_driver(enable: bool = True, limits: SafetyLimits | None = None, model=None,
                   configure: bool = True, start_cycle: bool = True, home: bool | None = None,
                   truth=None, sensors=None, bus_config: BusConfig | None = None, **bus_overrides):
    """`truth` (vsm_sim.truth.Truth): the simulated rig's own parameters and imperfections (default model
    then the dynamic rig of the truth; the drives start with its encoder offsets); `sensors`: a sensor
    noise model (vsm_sim.sensors.RigSensors); `bus_config`: instead of config/can_bus.yaml; `home`:
    DriverSession.activate's (default can_bus.yaml homing.on_activate)."""
    channel = f"vsm-test-{os.getpid()}-{next(_channels)}"
    # The shared test machine preempts single threads for tens of ms at times; the loss limits
    # are widened so that only injected faults trip them (the tests read the limits from cfg).
    overrides = dict(TEST_TIMING)
    overrides.update(bus_overrides)
    cfg = (bus_config or _base_config()).with_overrides(interface="virtual", channel=channel, **overrides)
    limits = default_limits() if limits is None else limits
    if model is None and truth is not None:
        from vsm_sim.physics import DynamicRig
        model = DynamicRig(truth.params, imperfections=truth.imperfections)
    model = QuasiStaticRig(limits.params, *_sim_velocity_limits()) if model is None else model
    rig = SimRig(cfg, model, bus=can.Bus(interface="virtual", channel=channel), sensors=sensors,
                 imperfections=None if truth is None else truth.imperfections).start()
    faults = FaultInjector(rig, seed=1)
    session = None
    try:
        session = bring_up(cfg, limits, configure=configure, start=start_cycle, enable=enable, home=home)
        # After every enable the driver moves slowly for soft_limits.start_time (driver.limit_guard);
        # the harness hands over a rig at full speed (the slow start has its own tests).
        cycle = session.cycle
        if cycle is not None and enable:
            deadline = time.monotonic() + 10.0
            while cycle.guard.slow(cycle.clock()) and time.monotonic() < deadline:
                cycle.wait_cycles(10, 1.0)
        yield Harness(cfg, limits, rig, model, faults, session.bus, session.cycle)
    finally:
        if session is not None:
            bring_down(session)
        faults.close()
        rig.stop()
