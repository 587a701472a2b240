"""Homing of the drives with incremental encoders (CiA 402-2 homing mode 6), a step before enable.

Why: an incremental drive counts from wherever its spindle stood at power-up, so its position actual
value is off by an unknown offset until it has found its home switch (config/can_bus.yaml: method
0x6098, speeds 0x6099, acceleration 0x609A, search distance, timeout; each device's switch at an
actuator coordinate, `homing.switch_position`, written as home offset 0x607C so that after homing the
counter reads q_a itself). The driver never enables an un-homed incremental drive
(DriverCycle.enable refuses with the reason); drives with `position_sensing: absolute` are never homed.
A drive reports itself homed in homing mode (statusword bit 12, homing attained) until it loses
power, so `home_drives` first asks each drive over SDO and homes only those that are not (activate),
or every incremental drive (`force`, the vsm/home service).

Order, modes and bounds (the motion of homing must stay inside the rig's limits):
  1. the 3 VSM legs, one at a time, with every other drive off. An off drive's brake holds it, so the
     braked control unit (two rigid legs for two DOF) holds the ankle: the pose does not change and the
     homing leg's spring deflects by exactly the leg's travel, q_f = |d_i(x)| - q_a,i (eq. 3.4), with
     no effect on the other two legs. The travel is bounded by homing.search_distance, which the
     driver refuses at configure (`check_search_distance`) if the spring force at that deflection
     from rest, F_i(+-s) (eq. 3.16, each leg's law), exceeds driver.yaml homing.max_force or the
     spring's stroke. With the ankle free instead (the control unit in force mode), the ankle would
     turn and all three springs share the travel, a motion the force sensors alone could not bound.
  2. the 2 control-unit legs, one at a time, with the VSM spindles and the other control-unit leg
     braked: the ankle turns about the braked leg against the VSM's passive stiffness. The VSM legs
     are referenced by then, so the spring-model cross-check of their sensors supervises this motion.
During a search the driver checks every cycle (driver.cycle: HOMING is a supervised state): all
the measured limits of driver.safety (500 N, pressures and strokes from the measured forces, the
referenced drives' positions, the pose, the cross-check of the referenced legs), every measured
force below homing.max_force, the travel below search_distance (relative to the start in the
drive's own frame until it reports homing attained, then from the switch), the drive's homing error
bit 13 and the timeout. Any of them is a fault: every drive quick-stops.
On an ideal rig (no power-up offset: the simulated drives are homed from power-up) homing costs a
few SDO requests per drive and no motion.
Units SI: m, m/s, N, s.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

from vsm_control.canbus import cia402
from vsm_control.canbus.config import HomingConfig
from vsm_control.canbus.errors import CanBusError

from .feedback import DriveCtl
from .safety import Measurement, SafetyLimits
from .states import DriverFault

logger = logging.getLogger(__name__)

CW_HOMING = cia402.CW_ENABLE_OPERATION | cia402.CW_HOMING_START_BIT
FAULT_RESET_WAIT = 1.0          # [s] a drive still in FAULT (reset by the DISABLED cycle) before homing refuses
#: Statuswords of the first cycles after the start request predate it (the drive applies the
#: controlword at the next SYNC and samples its TPDO before that): a search counts as started once
#: bit 10 (target reached) has dropped; a homing error without a start shows after this many cycles.
START_CYCLES = 5


class HomingFault(DriverFault):
    """Homing failed (the cycle is in FAULT with this reason): not a fault to clear by recover, since
    the drive it concerns is not referenced."""


def check_search_distance(homing: HomingConfig, limits: SafetyLimits) -> None:
    """Refuse a search distance whose spring deflection (the ankle held, from rest) would exceed the
    homing force bound or a spring's stroke (module docstring, step 1). ValueError with the reason."""
    s = homing.search_distance
    strokes = limits.params.limits.spring_strokes
    for i, law in enumerate(limits.params.laws):
        if not s < strokes[i]:
            raise ValueError(f"homing.search_distance {s * 1e3:.2f} mm is not below leg {i + 1}'s spring stroke "
                             f"{strokes[i] * 1e3:.2f} mm")
        worst = max(abs(law.force(s)), abs(law.force(-s)))
        if worst > limits.homing_max_force:
            raise ValueError(f"homing.search_distance {s * 1e3:.2f} mm would deflect leg {i + 1}'s spring to "
                             f"{worst:.0f} N with the ankle held (driver.yaml homing.max_force "
                             f"{limits.homing_max_force:.0f} N)")


@dataclass
class HomingRun:
    """One drive's homing as the cycle steps it (cycle thread, lock held). `index` in the cycle's
    drive order (3 VSM drives, then the load-unit drives)."""

    index: int
    name: str
    switch_position: float          # [m]
    search_distance: float          # [m]
    max_force: float                # [N]
    deadline: float                 # monotonic [s]
    begun: float                    # monotonic [s]
    phase: str = "enable"           # enable -> search -> off -> done
    start_position: float = math.nan   # [m] in the drive's frame before referencing
    referenced: bool = False
    travel: float = 0.0             # [m] largest distance from the start (before referencing)
    started: bool = False           # the drive has shown the search in progress (bit 10 dropped)
    search_cycles: int = 0
    peak_force: float = 0.0         # [N] largest |measured force| of any leg during the run
    finished: float = math.nan      # monotonic [s]

    @property
    def done(self) -> bool:
        return self.phase == "done"

    def step(self, ctls: list[DriveCtl], m: Measurement | None, now: float) -> str:
        """Controlwords of every drive for this cycle; a fault reason, or ""."""
        for j, c in enumerate(ctls):
            c.track()
            if j != self.index:
                c.controlword = cia402.controlword_toward(c.state, cia402.SWITCH_ON_DISABLED, c.controlword)
        c = ctls[self.index]
        if m is not None:
            peak = max([abs(float(f)) for f in m.leg_forces] + [abs(float(f)) for f in m.load_forces])
            self.peak_force = max(self.peak_force, peak)
            if peak > self.max_force:
                return (f"homing {self.name}: measured leg force {peak:.1f} N beyond the homing bound "
                        f"{self.max_force:.0f} N (driver.yaml homing.max_force)")
        if now > self.deadline:
            return f"homing {self.name}: not finished within {self.deadline - self.begun:g} s (phase {self.phase})"
        if self.phase == "enable":
            if c.state == cia402.OPERATION_ENABLED:
                self.phase = "search"
                self.start_position = c.position
                c.controlword = CW_HOMING
            else:
                c.controlword = cia402.controlword_toward(c.state, cia402.OPERATION_ENABLED, c.controlword)
        elif self.phase == "search":
            return self._search(c)
        elif self.phase == "off":
            c.controlword = cia402.controlword_toward(c.state, cia402.SWITCH_ON_DISABLED, c.controlword)
            if c.state == cia402.SWITCH_ON_DISABLED:
                self.phase = "done"
                self.finished = now
        return ""

    def _search(self, c: DriveCtl) -> str:
        sw = c.statusword
        c.controlword = CW_HOMING
        self.search_cycles += 1
        if c.state != cia402.OPERATION_ENABLED:
            return f"homing {self.name}: the drive left OPERATION ENABLED (now {c.state})"
        if not sw & cia402.SW_TARGET_REACHED:
            self.started = True
        if sw & cia402.SW_HOMING_ERROR and (self.started or self.search_cycles > START_CYCLES):
            return f"homing {self.name}: the drive reports a homing error (statusword 0x{sw:04X})"
        if not self.started:
            return ""
        if sw & cia402.SW_HOMING_ATTAINED:
            if not self.referenced:
                c.velocity = 0.0          # the counter jumped to the reference: not a motion
                c.samples.clear()
            self.referenced = True
            distance = abs(c.position - self.switch_position)
            if distance > self.search_distance:
                return (f"homing {self.name}: referenced position {c.position:.6f} m is {distance * 1e3:.2f} mm "
                        f"from the switch at {self.switch_position:.6f} m (beyond the search distance)")
            if sw & cia402.SW_TARGET_REACHED:
                self.phase = "off"
                c.controlword = cia402.CW_ENABLE_OPERATION
            return ""
        self.travel = max(self.travel, abs(c.position - self.start_position))
        if self.travel > self.search_distance:
            return (f"homing {self.name}: no home switch within the search distance "
                    f"{self.search_distance * 1e3:.2f} mm (travelled {self.travel * 1e3:.2f} mm)")
        return ""


@dataclass(frozen=True)
class HomingResult:
    name: str
    moved: bool                     # False: already homed (or absolute), nothing moved
    duration: float = 0.0           # [s] enable to switched off again
    travel: float = 0.0             # [m] search travel before the switch edge
    peak_force: float = 0.0         # [N]

    def describe(self) -> str:
        if not self.moved:
            return f"{self.name} already homed"
        return (f"{self.name} homed in {self.duration:.2f} s ({self.travel * 1e3:.2f} mm, peak force "
                f"{self.peak_force:.1f} N)")


def home_drives(bus, cycle, force: bool = False, clock=time.monotonic) -> list[HomingResult]:
    """Home the incremental drives of `bus` one at a time in the order of the module docstring (the
    cycle's drive order), the cycle running in DISABLED. `force`: also the drives that report
    themselves homed. SDO (mode of operation, the homing status) from the caller's thread, never from
    the cycle. Raises DriverFault with the reason (the cycle is then in FAULT if a search failed)."""
    results = []
    cycle.wait_feedback()
    for index, drive in enumerate(bus.drives):
        if not drive.cfg.incremental:
            cycle.set_referenced(index, True)
            continue
        cycle.wait_not_faulted(index, FAULT_RESET_WAIT)
        cycle.set_mode_wanted(index, cia402.MODE_HOMING)
        try:
            result = _home_one(bus.cfg.homing, cycle, drive, index, force, clock)
        except BaseException:
            _restore_mode(cycle, drive, index, quiet=True)
            raise
        _restore_mode(cycle, drive, index)
        results.append(result)
        if result.moved:
            logger.info("%s", result.describe())
    return results


def _home_one(hm: HomingConfig, cycle, drive, index: int, force: bool, clock) -> HomingResult:
    drive.set_mode_sdo(cia402.MODE_HOMING)
    if not force and drive.read_statusword_sdo() & cia402.SW_HOMING_ATTAINED:
        cycle.set_referenced(index, True)
        return HomingResult(drive.name, False)
    cycle.set_referenced(index, False)
    now = clock()
    run = cycle.home_drive(HomingRun(
        index=index, name=drive.name, switch_position=float(drive.cfg.switch_position),
        search_distance=hm.search_distance, max_force=cycle.limits.homing_max_force,
        deadline=now + hm.timeout, begun=now), hm.timeout)
    return HomingResult(drive.name, True, run.finished - run.begun, run.travel, run.peak_force)


def _restore_mode(cycle, drive, index: int, quiet: bool = False) -> None:
    """Back to the drive's configured mode of operation (CSP) after its homing."""
    mode = drive.cfg.modes_of_operation
    cycle.set_mode_wanted(index, mode)
    try:
        drive.set_mode_sdo(mode)
    except CanBusError as exc:
        logger.error("%s: mode of operation %d not restored after homing: %s", drive.name, mode, exc)
        if not quiet:           # a failure already on its way keeps its own reason
            raise DriverFault(f"{drive.name}: mode of operation {mode} not restored after homing: {exc}") from exc
