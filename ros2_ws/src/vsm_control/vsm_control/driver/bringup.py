"""Bringing the driver up on a bus and down again: the one place the sequence is written.

  bring_up    = DriverSession.open     bus-load check, homing search distance against the springs,
                                       connect, SDO configuration of every device (identity,
                                       heartbeat, PDOs, modes, limits, homing), the cycle created
              + DriverSession.activate NMT operational, SYNC cycle started, the incremental drives
                                       not yet homed homed (driver.homing), every drive enabled
  bring_down  = DriverSession.deactivate  quick stop + voltage off, cycle stopped, NMT pre-operational
              + DriverSession.close       cycle stopped if still running, bus closed

The lifecycle node calls the stages from its transitions (configure = open, activate, deactivate,
cleanup = close); tests, benches and scripts use bring_up / bring_down or `driver_session`.
Errors: CanBusError (configuration, bus load, devices), can.CanError and OSError (the interface),
DriverFault (enable); each stage leaves nothing half-open behind it when it raises.
"""
from __future__ import annotations

import contextlib
import logging
import time
from dataclasses import dataclass
from typing import Callable, Iterator

import can

from vsm_control.canbus.config import BusConfig
from vsm_control.canbus.network import RigBus

from .cycle import DriverCycle
from .homing import HomingResult, check_search_distance, home_drives
from .safety import SafetyLimits
from .states import DriverFault

logger = logging.getLogger(__name__)


@dataclass
class DriverSession:
    """An open bus with its configured devices and the driver cycle on it."""

    bus: RigBus
    cycle: DriverCycle
    limits: SafetyLimits

    @classmethod
    def open(cls, cfg: BusConfig, limits: SafetyLimits, *, configure: bool = True, check_load: bool = True,
             clock: Callable[[], float] = time.monotonic) -> "DriverSession":
        """Refuse an overloaded configuration (BusOverloadError), connect, configure every device
        over SDO (unless `configure` is False) and create the cycle (not started). Nothing enabled."""
        check_search_distance(cfg.homing, limits)        # ValueError: homing could overload a spring
        bus = RigBus(cfg, clock=clock, check_load=check_load)
        try:
            bus.open()
            if configure:
                bus.configure(limits.vsm_position_limits, limits.load_position_limits)
            cycle = DriverCycle(bus, limits, clock=clock)
        except BaseException:
            bus.close()
            raise
        return cls(bus, cycle, limits)

    @property
    def cfg(self) -> BusConfig:
        return self.bus.cfg

    def activate(self, enable: bool = True, home: bool | None = None) -> list[HomingResult]:
        """NMT operational, SYNC cycle started, then (with `home`, default can_bus.yaml homing.on_activate)
        the incremental drives that are not homed homed, then (with `enable`) every drive OPERATION
        ENABLED at its measured position (DriverFault with the reason when that fails: an un-homed
        incremental drive is never enabled). Returns the homing results."""
        self.bus.start_nodes()
        self.cycle.start()
        home = self.cfg.homing.on_activate if home is None else home
        results = home_drives(self.bus, self.cycle) if home else []
        if enable:
            self.cycle.enable()
        return results

    def rehome(self) -> list[HomingResult]:
        """Home every incremental drive again (vsm/home): the drives switched off, each homed, then
        enabled again if they were (DriverFault with the reason)."""
        was_running = self.cycle.state == "RUNNING"
        if was_running:
            self.cycle.disable()
        results = home_drives(self.bus, self.cycle, force=True)
        if was_running:
            self.cycle.enable()
        return results

    def deactivate(self) -> tuple[bool, str]:
        """Quick stop, then voltage off on every drive; cycle stopped; NMT pre-operational.
        Returns (every drive reported off, the drives' states or what went wrong); never raises."""
        if not self.cycle.running:
            return True, "cycle not running"
        ok, problem = True, ""
        try:
            self.cycle.disable()
        except DriverFault as exc:
            ok, problem = False, str(exc)
        states = self.cycle.drive_states()
        self.cycle.stop()
        try:
            self.bus.stop_nodes()
        except (can.CanError, OSError) as exc:      # the bus is already gone
            logger.warning("NMT pre-operational not sent: %s: %s", type(exc).__name__, exc)
        return ok, states if ok else f"{problem} ({states})"

    def close(self) -> None:
        """Stop the cycle (if still running: SYNC stops, the drives' own watchdogs take over) and
        close the bus."""
        self.cycle.stop()
        self.bus.close()


def bring_up(cfg: BusConfig, limits: SafetyLimits, *, configure: bool = True, start: bool = True,
             enable: bool = True, home: bool | None = None, check_load: bool = True) -> DriverSession:
    """Open and configure (DriverSession.open), then with `start` activate (`home`: see
    DriverSession.activate; with `enable`: drives enabled). On any error everything opened so far is
    closed again."""
    session = DriverSession.open(cfg, limits, configure=configure, check_load=check_load)
    if start:
        try:
            session.activate(enable=enable, home=home)
        except BaseException:
            bring_down(session)
            raise
    return session


def bring_down(session: DriverSession) -> tuple[bool, str]:
    """The inverse of bring_up: deactivate (drives quick-stopped and disabled), then close.
    Returns DriverSession.deactivate's (ok, drive states)."""
    try:
        return session.deactivate()
    finally:
        session.close()


@contextlib.contextmanager
def driver_session(cfg: BusConfig, limits: SafetyLimits, **options) -> Iterator[DriverSession]:
    """`with driver_session(cfg, limits) as s:` bring_up(**options) ... bring_down."""
    session = bring_up(cfg, limits, **options)
    try:
        yield session
    finally:
        ok, states = bring_down(session)
        if not ok:
            logger.warning("bring-down: %s", states)
