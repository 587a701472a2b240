"""The driver cycle's commissioning steps, mixed into vsm_control.driver.cycle.DriverCycle: homing of
one drive (state HOMING, driver.homing), the tare state (TARE) and its raw samples (driver.tare).

Each call comes from a thread other than the cycle's (the node's service or activate callback) and
takes the cycle's lock only to hand work over; the cycle thread then steps the drives. States and
their transitions: vsm_control.driver.states. Units SI.
"""
from __future__ import annotations

from .homing import HomingFault, HomingRun
from .states import DRIVE_FAULTED, DriverFault, DriverState, Event
from .tare import TareSampler

S = DriverState
HOMING_OFF_MARGIN = 1.0     # [s] after a drive's homing deadline: its switching off
TARE_TIMEOUT_MARGIN = 2.0   # [s] beyond samples x period for a tare window


class CommissioningSteps:
    """Homing and tare of DriverCycle (see the module docstring); uses the cycle's lock and state."""

    # ---- referencing ------------------------------------------------------------------------------
    def unreferenced(self) -> list[str]:
        """Names of the drives whose position is not referenced (incremental, not homed)."""
        with self._lock:
            return [c.drive.name for c, ok in zip(self._ctl, self.referenced) if not ok]

    def set_referenced(self, index: int, value: bool) -> None:
        with self._lock:
            self.referenced[index] = bool(value)

    def set_mode_wanted(self, index: int, mode: int) -> None:
        """The mode of operation the cycle keeps a drive in (it resends a differing one by event PDO)."""
        with self._lock:
            self._ctl[index].mode_wanted = mode

    def wait_not_faulted(self, index: int, timeout: float) -> None:
        """Until drive `index` is out of FAULT (the DISABLED cycle resets a resettable fault)."""
        deadline = self.clock() + timeout
        while True:
            with self._lock:
                c = self._ctl[index]
                if c.state not in DRIVE_FAULTED:
                    return
            if self.clock() > deadline:
                raise DriverFault(f"{c.drive.name} stays in {c.state}: cannot home it (recover first)")
            self.wait_cycles(1, timeout)

    # ---- homing -------------------------------------------------------------------------------------
    def home_drive(self, run: HomingRun, timeout: float) -> HomingRun:
        """Run one drive's homing (driver.homing.HomingRun) in state HOMING and return it done; the
        drives must be off (DISABLED). HomingFault with the reason when it fails (then in FAULT)."""
        with self._lock:
            if self._state != S.DISABLED:
                raise DriverFault(f"homing needs every drive off (driver {self._state})")
            self._homing = run
            self.monitor.reset()
            for c in self._ctl:
                c.resync()
            self._apply(Event.HOME)
            self._phase_start = self.clock()
        finished = self.wait_state((S.DISABLED, S.FAULT), timeout + HOMING_OFF_MARGIN)
        with self._lock:
            if self._state == S.FAULT:
                raise HomingFault(self.fault_reason)
            if not finished:
                reason = f"homing {run.name} did not finish (driver {self._state}: {self.drive_states()})"
                self._fault(reason)
                raise HomingFault(reason)
            return run

    def _step_homing(self, now: float) -> None:
        """HOMING, one cycle (lock held): the run steps every drive; done -> DISABLED, problem -> FAULT."""
        run = self._homing
        problem = run.step(self._ctl, self._measurement, now)
        if problem:
            self._fault(problem)
            return
        if run.referenced:
            self.referenced[run.index] = True
        if run.done:
            self._homing = None
            self._apply(Event.HOMING_DONE)

    # ---- tare ---------------------------------------------------------------------------------------
    def enter_tare(self, timeout: float | None = None) -> None:
        """RUNNING or DISABLED -> TARE: the drives quick-stopped and switched off, commands refused,
        the spring-model cross-check not evaluated (the fixtures make it wrong)."""
        with self._lock:
            state = self._state
            if state == S.TARE:
                return
            if state == S.FAULT:
                raise DriverFault(f"in FAULT ({self.fault_reason}): recover first")
            if state not in (S.RUNNING, S.DISABLED):
                raise DriverFault(f"the tare state is entered from RUNNING or DISABLED (driver {state})")
        if state == S.RUNNING:
            self.disable(timeout)
        with self._lock:
            if self._state != S.DISABLED:
                raise DriverFault(f"drives not off: driver {self._state} ({self.fault_reason})")
            self._tare_monitor.reset()
            self._tare_blocker = ""
            self._apply(Event.TARE)

    def leave_tare(self, timeout: float | None = None) -> None:
        """TARE -> DISABLED, only when the full check (the cross-check included) has passed for the
        last plausibility_cycles cycles; DriverFault with what still fails otherwise."""
        with self._lock:
            if self._state != S.TARE:
                raise DriverFault(f"not in the tare state (driver {self._state})")
        n = self.limits.plausibility_cycles + 1
        if not self.wait_cycles(n, timeout or self.limits.enable_timeout):
            raise DriverFault("the cycle stopped")
        with self._lock:
            if self._state != S.TARE:
                raise DriverFault(f"the tare state was left meanwhile (driver {self._state})")
            if self._tare_blocker:
                raise DriverFault(f"cannot leave the tare state: {self._tare_blocker} (fixtures still set?)")
            self._apply(Event.TARE_DONE)

    def tare_samples(self, samples: int) -> list[tuple[float, ...]]:
        """`samples` raw readings (5 forces, then pitch and roll), one per measuring-module sample, taken
        in the TARE state (driver.tare.TareSampler)."""
        with self._lock:
            if self._state != S.TARE:
                raise DriverFault(f"tare needs the tare state (vsm/tare_state; driver {self._state})")
            if self._tare is not None:
                raise DriverFault("a tare is already being taken")
            sampler = self._tare = TareSampler(samples)
        deadline = self.clock() + samples * self.period + TARE_TIMEOUT_MARGIN
        try:
            while not sampler.full:
                if self.clock() > deadline:
                    raise DriverFault(f"tare: {len(sampler.rows)} of {samples} samples in time")
                self.wait_cycles(1, TARE_TIMEOUT_MARGIN)
                with self._lock:
                    if self._state != S.TARE:
                        raise DriverFault(f"the tare state was left during the tare (driver {self._state})")
        finally:
            with self._lock:
                self._tare = None
        return sampler.rows

    def _watch_tare(self, raw, new_sample: bool) -> None:
        """TARE, one cycle (lock held): raw samples to a running tare, and what would still fail."""
        if self._tare is not None and new_sample:
            self._tare.add(raw)
        if self._state == S.TARE and self._measurement is not None:
            self._tare_blocker = self._tare_monitor.check(self._measurement, self.referenced) or ""
