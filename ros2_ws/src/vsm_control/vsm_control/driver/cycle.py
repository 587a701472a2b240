"""The SYNC-driven driver cycle: its own thread, plain Python (no ROS), usable by tests and benches.

Every period (config/can_bus.yaml bus.cycle_period, 2 ms by default) the cycle thread
  1. sends SYNC at the deadline (waited for by vsm_control.driver.timing; the devices sample and
     answer with their TPDOs; they apply the RPDOs of the previous cycle);
  2. reads the latest TPDO feedback (decoded by the Notifier thread; driver.feedback) and checks it
     (driver.fault_detection: bus errors, heartbeats, EMCY, drive faults, lost feedback; then the
     measured limits of driver.safety: 500 N, 10 bar, strokes, pose, sensor cross-check);
  3. computes each drive's controlword (CiA 402 stepping toward the state driver.states wants, no
     blocking) and target (driver.ramps: rate-limited toward the last valid command, held when stale);
  4. sends the RPDOs (controlword + targets; mode changes as event PDOs), then wakes the
     cycle_listeners due (the node's publisher thread, vsm_control.driver.publishing).
No SDO inside the cycle. Commands are validated on arrival (CommandRejected, nothing moves).

States (driver.states.DriverState): IDLE (no cycle) -> DISABLED -> ENABLING -> RUNNING; FAULT (every
drive quick-stops, then voltage off: stop category 1) until recover(); DISABLING -> DISABLED
(deactivate); the commissioning states HOMING and TARE (driver.commissioning). Drives are only
enabled by enable()/recover(), and only when every incremental drive is homed: before them the
cycle only tracks the measured positions. Feedback is corrected by the rig file's calibration
(driver.corrections) before any check. Thread set-up: driver.realtime; benchmark samples: driver.cycle_stats.
Units SI; drive order: 3 VSM drives (legs 0..2), then the 2 load-unit drives.
"""
from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from typing import Callable

import numpy as np

from vsm_control.canbus import cia402
from vsm_control.canbus.network import RigBus
from vsm_control.canbus.scaling import ScalingError

from .commissioning import CommissioningSteps
from .corrections import SensorCorrection
from .cycle_stats import CycleCpuWindow, TimingSamples
from .limit_guard import LimitGuard, limit_excess
from .fault_detection import DeviceHealth, DriveHealth, FeedbackView, detect_fault
from .feedback import DriveCtl, SensorChannels, TpdoLossCounter
from .ramps import ramp_load, ramp_vsm
from .rpdo_frames import RpdoFrame
from .realtime import ThreadSettings, apply_cycle_thread_settings, restore
from .safety import (CommandRejected, FeedbackMonitor, LoadTarget, Measurement, SafetyLimits,
                     validate_actuator_command, validate_load_command)
from .snapshot import CycleSnapshot, DriveStatus
from .sync_dating import SyncHistory
from .states import DRIVE_FAULTED, DRIVE_OFF, SUPERVISED, DriverFault, DriverState, Event, drive_target, transition
from .timing import DeadlineWaiter, WakeMarginPolicy

logger = logging.getLogger(__name__)

S = DriverState
MODE_RESEND_CYCLES = 10         # event PDO for a mode change repeated until the drive confirms it
REACTION_PENDING = "fault reaction still in progress"

__all__ = ["CycleSnapshot", "DriveStatus", "DriverCycle", "DriverFault", "DriverState"]   # re-exported for callers


class DriverCycle(CommissioningSteps):
    """The cycle thread and the driver's state machine around it."""

    def __init__(self, bus: RigBus, limits: SafetyLimits, clock: Callable[[], float] = time.monotonic,
                 cycle_period: float | None = None):
        if not bus.is_open:
            raise RuntimeError("open (and configure) the RigBus before creating the cycle")
        self.bus = bus
        self.cfg = bus.cfg
        self.limits = limits
        self.clock = clock
        self.period = self.cfg.cycle_period if cycle_period is None else cycle_period
        self.monitor = FeedbackMonitor(limits)
        self.guard = LimitGuard(limits)            # soft limits and slow start (driver.limit_guard)
        self._lock = threading.RLock()
        self._state = S.IDLE
        self._state_changed = threading.Condition(self._lock)
        self._cycle_done = threading.Condition(self._lock)
        self._waiting_for: list[int] = []          # cycle counts wait_cycles() callers wait for
        self.fault_reason = ""
        self.fault_listeners: list[Callable[[str], None]] = []
        #: (every n cycles, callback) run in the cycle thread after the RPDOs are sent, lock held:
        #: only for cheap hand-overs (setting an event), never for work
        self.cycle_listeners: list[tuple[int, Callable[[int], None]]] = []
        self._ctl = [DriveCtl(d, mode_shown=d.mode_of_operation, mode_wanted=d.mode_of_operation)
                     for d in bus.drives]
        self._vsm = self._ctl[:len(bus.vsm_drives)]
        self._load = self._ctl[len(bus.vsm_drives):]
        self._sensors = SensorChannels(bus.module, self.cfg.measuring_module)
        self._rpdo_frames: list[RpdoFrame | None] = [None] * len(self._ctl)   # built on first use
        self._device_health = [(d.name, d.node_id, d.heartbeat, d.emcy) for d in bus.devices]
        self._loss = TpdoLossCounter(bus.devices, self.cfg.feedback_missed_cycles)
        # commands
        self._goal: np.ndarray | None = None
        self._goal_velocity = limits.vsm_velocity_limit
        self._syncs = SyncHistory()          # SYNC send times: feedback dated by its SYNC (velocities)
        self._goal_time = -math.inf
        self._load_target = LoadTarget("hold", None)
        self.holding = True
        # bookkeeping
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._last_sync = -math.inf
        self._phase_start = 0.0
        self._fault_time = 0.0
        self.cycles = 0
        self.overruns = 0
        self._complete_window: deque = deque(maxlen=self.cfg.complete_window)
        self._grace_until = -math.inf
        self.incomplete_cycles = 0
        self._feedback_gap = 0            # consecutive SYNCs with a cyclic TPDO missing
        #: raw timing samples for the benchmark, appended only while attached (record_timing)
        self.timing: TimingSamples | None = None
        #: the cycle thread's CPU time per cycle over the last complete_window cycles (/diagnostics);
        #: its statistics are refreshed at most at the diagnostics rate (sorting is not free)
        self.cpu_window = CycleCpuWindow(self.cfg.complete_window)
        self._cpu_stats = (math.nan, math.nan, math.nan)
        self._cpu_stats_at = -math.inf
        #: what the cycle thread got of cfg's real-time settings (driver.realtime), once it runs
        self.thread_settings: ThreadSettings | None = None
        self._measurement: Measurement | None = None
        self._sensor_age = math.inf
        self._warnings: tuple[str, ...] = ()
        # commissioning (driver.commissioning): sensor corrections, referenced drives, homing, tare
        self._correction = SensorCorrection(limits.params.calibration)
        self._raw_measurement: Measurement | None = None
        self._sample_stamp = -math.inf
        #: per drive (cycle order): its position is referenced (absolute encoder, or homed)
        self.referenced = [not d.cfg.incremental for d in bus.drives]
        self._homing = None
        self._tare = None
        self._tare_monitor = FeedbackMonitor(limits)
        self._tare_blocker = ""
        self.waiter = DeadlineWaiter(WakeMarginPolicy.from_bus_config(self.cfg, self.period), clock=clock)

    # ---- public API (thread-safe) -------------------------------------------------------------
    @property
    def state(self) -> DriverState:
        return self._state

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> None:
        """Start the SYNC cycle (drives stay as they are: the cycle only tracks positions)."""
        if self.running:
            return
        self._stop.clear()
        with self._lock:
            if self._state != S.IDLE:
                self._apply(Event.STOP)
            self._apply(Event.START)
            for c in self._ctl:
                c.resync()
        self._thread = threading.Thread(target=self._run, name="vsm-driver-cycle", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the cycle thread (call disable() first: SYNC stops, drives keep their last RPDO)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._thread = None
        with self._lock:
            self._apply(Event.STOP)

    def enable(self, timeout: float | None = None) -> None:
        """Bring every drive to OPERATION ENABLED with its target synchronised to its measured
        position. Raises DriverFault with the reason when it fails."""
        timeout = timeout or self.limits.enable_timeout
        self.wait_feedback(timeout)
        with self._lock:
            if self._state == S.FAULT:
                raise DriverFault(f"in FAULT ({self.fault_reason}): use recover")
            if self._state in (S.HOMING, S.TARE):
                raise DriverFault(f"driver in {self._state}: finish it first")
            self._check_referenced()
            self.guard.end_limit_recovery()
            self._begin_enable(Event.ENABLE)
        self._wait_for((S.RUNNING,), timeout, "enable")

    def wait_cycles(self, n: int, timeout: float) -> bool:
        """Block until `n` more cycles have run (False on timeout)."""
        deadline = self.clock() + timeout
        with self._lock:
            target = self.cycles + n
            self._waiting_for.append(target)
            try:
                while self.cycles < target:
                    remaining = deadline - self.clock()
                    if remaining <= 0 or not self.running:
                        return False
                    self._cycle_done.wait(min(remaining, self.cfg.stall_grace))
                return True
            finally:
                self._waiting_for.remove(target)

    def disable(self, timeout: float | None = None) -> None:
        """Quick stop, then disable voltage on every drive (deactivate). In FAULT the fault reaction
        does the same; this waits until every drive reports SWITCH ON DISABLED (or FAULT)."""
        timeout = timeout or self.limits.disable_timeout
        with self._lock:
            if self._state == S.TARE:
                self._apply(Event.TARE_DONE)       # drives are off already
            if self._state in (S.IDLE, S.DISABLED):
                return
            faulted = self._state == S.FAULT
            if not faulted:
                self._apply(Event.DISABLE)
                self._phase_start = self.clock()
        if not faulted:
            self._wait_for((S.DISABLED, S.FAULT), timeout, "disable")
            return
        deadline = self.clock() + timeout
        while self.running and self.clock() < deadline:
            with self._lock:
                if all(c.state in DRIVE_OFF and c.stamp > self._fault_time for c in self._ctl):
                    return
            self.wait_cycles(1, timeout)
        raise DriverFault("disable: drives did not report SWITCH ON DISABLED within "
                          f"{timeout:g} s: " + self.drive_states())

    def recover(self, timeout: float | None = None) -> str:
        """Clear a fault and re-enable: only if its causes are gone, with every target re-synchronised
        to the measured position and the old command discarded. Returns a message; raises DriverFault."""
        timeout = timeout or self.limits.enable_timeout
        deadline = self.clock() + timeout
        while True:
            with self._lock:
                if self._state != S.FAULT:
                    raise DriverFault(f"nothing to recover (state {self._state})")
                problem = self._recover_blocker()
                # The quick stop of the fault reaction takes a few cycles: wait for it (bounded)
                # rather than enable on feedback that predates it.
                if not problem or not problem.startswith(REACTION_PENDING) or self.clock() > deadline:
                    break
            self.wait_cycles(1, timeout)
        with self._lock:
            if problem:
                raise DriverFault(f"cannot recover: {problem}")
            previous = self.fault_reason
            beyond = self._measurement is not None and FeedbackMonitor(self.limits).check(
                self._measurement, self.referenced)
            if beyond and self._limit_recoverable(beyond):
                self.guard.begin_limit_recovery(beyond, self._measurement)
            else:
                self.guard.end_limit_recovery()
            for dev in self.bus.devices:
                dev.emcy.clear()
            self.bus.errors.clear()
            self.monitor.reset()
            self.fault_reason = ""
            self._apply(Event.RECOVER)
            self._phase_start = self.clock()
        self._wait_for((S.RUNNING,), timeout, "recover")
        return f"recovered from: {previous}"

    def command_actuators(self, actuator_lengths, velocity_limit: float = 0.0, age: float = 0.0) -> None:
        """A new ActuatorCommand (targets q_a [m], optional velocity limit [m/s], age of its stamp [s])."""
        self._check_age(age)
        targets, velocity = validate_actuator_command(self.limits, actuator_lengths, velocity_limit)
        with self._lock:
            if self._state != S.RUNNING:
                raise CommandRejected(self._not_running_reason())
            self._goal = targets
            self._goal_velocity = velocity
            self._goal_time = self.clock()

    def command_load(self, mode: int, torque=None, leg_targets=None, age: float = 0.0) -> LoadTarget:
        """A new LoadCommand (vsm_interfaces/LoadCommand MODE_*)."""
        if not self._load:
            raise CommandRejected("no load-unit drives configured")
        self._check_age(age)
        pose = None if self._measurement is None else self._measurement.pose
        target = validate_load_command(self.limits, mode, torque, leg_targets, pose)
        if self._state != S.RUNNING:          # before the model check (re-checked under the lock)
            raise CommandRejected(self._not_running_reason())
        q_a = None if self._measurement is None else self._measurement.actuator_positions
        problem = self.guard.check_load(target, q_a, pose)
        if problem:
            raise CommandRejected(problem)
        with self._lock:
            if self._state != S.RUNNING:
                raise CommandRejected(self._not_running_reason())
            self._load_target = target
            for c in self._load:
                if target.mode == "hold":
                    c.setpoint = c.position
            return target

    def inject_fault(self, reason: str) -> None:
        """Put the driver into FAULT from outside (e.g. the ROS side lost the bus)."""
        with self._lock:
            self._fault(reason)

    def wait_state(self, states: tuple[str, ...], timeout: float) -> bool:
        deadline = self.clock() + timeout
        with self._lock:
            while self._state not in states:
                remaining = deadline - self.clock()
                if remaining <= 0:
                    return False
                self._state_changed.wait(remaining)
            return True

    def drive_states(self) -> str:
        """'vsm_leg_1 SWITCH ON DISABLED, ...': each drive's CiA 402 state from its last TPDO."""
        with self._lock:
            return ", ".join(f"{c.drive.name} {c.state}" for c in self._ctl)

    def record_timing(self) -> TimingSamples:
        """Start a new window of raw timing samples (benchmark); the cycle appends to it until
        stop_recording(). Statistics: vsm_control.driver.cycle_stats.timing_stats."""
        self.timing = TimingSamples()
        return self.timing

    def stop_recording(self) -> TimingSamples | None:
        samples, self.timing = self.timing, None
        return samples

    def snapshot(self) -> CycleSnapshot:
        now = self.clock()
        with self._lock:
            drives = tuple(
                DriveStatus(c.drive.name, c.drive.node_id, c.state, c.statusword,
                            c.drive.emcy.last.code if c.drive.emcy.last else 0,
                            c.position, c.velocity,
                            c.force_setpoint if c.mode_shown == cia402.MODE_CST else c.setpoint,
                            c.drive.heartbeat.age(now), c.mode_shown)
                for c in self._ctl)
            window = self._complete_window
            return CycleSnapshot(
                stamp=self._last_sync, cycle_counter=self.cycles, state=self._state,
                fault_reason=self.fault_reason, enabled=self._state == S.RUNNING, holding=self.holding,
                measurement=self._measurement,
                spring=None if self._measurement is None else self.monitor.estimate(self._measurement),
                actuator_velocities=np.array([c.velocity for c in self._vsm]),
                drives=drives, load_mode=self._load_target.mode,
                complete_fraction=(sum(window) / len(window)) if window else 0.0,
                incomplete_cycles=self.incomplete_cycles, cycles=self.cycles, overruns=self.overruns,
                sensor_age=self._sensor_age,
                heartbeat_ages={d.name: d.heartbeat.age(now) for d in self.bus.devices},
                emcy={d.name: d.emcy.last.description for d in self.bus.devices if d.emcy.last is not None},
                error_frames_recent=self.bus.errors.recent(now), error_frames_total=self.bus.errors.total,
                send_errors=self.bus.errors.send_errors,
                bus_load=self.bus.load.load_fraction if self.bus.load else math.nan,
                warnings=self._warnings, homed=tuple(self.referenced),
                cycle_cpu=self._cycle_cpu(now),
                sched_policy=self.thread_settings.policy if self.thread_settings else "",
                soft_clamps=tuple(f"{c.what} {c.quantity}" for c in self.guard.clamps),
                soft_reason=self.guard.describe(), soft_clamp_cycles=self.guard.clamp_cycles)

    def _cycle_cpu(self, now: float) -> tuple[float, float, float]:
        """(median [us], p99 [us], p99 share of the period) of the cycle's CPU time, cached."""
        if now - self._cpu_stats_at >= 1.0 / self.limits.diagnostics_rate:
            self._cpu_stats = self.cpu_window.stats(self.period)
            self._cpu_stats_at = now
        return self._cpu_stats

    # ---- state helpers (lock held) ------------------------------------------------------------
    def _apply(self, event: Event) -> None:
        state = transition(self._state, event)
        if state != self._state:
            logger.info("driver state %s -> %s", self._state, state)
            self._state = state
            self._state_changed.notify_all()

    def _check_age(self, age: float) -> None:
        if not age <= self.limits.max_command_age:
            raise CommandRejected(f"stale command: issued {age:.3f} s ago (max {self.limits.max_command_age:g} s)")

    def _not_running_reason(self) -> str:
        if self._state == S.FAULT:
            return f"driver in FAULT ({self.fault_reason}): command ignored until recover"
        return f"drives not enabled (driver {self._state}): command ignored"

    def _check_referenced(self) -> None:
        missing = [c.drive.name for c, ok in zip(self._ctl, self.referenced) if not ok]
        if missing:
            raise DriverFault(f"not homed: {', '.join(missing)} (incremental encoders count from where the "
                              "spindle stood at power-up; activate homes them, or call vsm/home)")

    def wait_feedback(self, timeout: float | None = None) -> None:
        """Before enabling or homing: every device's cyclic TPDOs must be arriving."""
        timeout = timeout or self.limits.enable_timeout
        if not self.running:
            raise DriverFault("the cycle is not running")
        deadline = self.clock() + timeout
        while True:
            with self._lock:
                stale = self._loss.stale(self.clock(), allowed=0)
                if not stale and self._measurement is not None:
                    return
            if self.clock() > deadline:
                raise DriverFault(f"no feedback before enabling: {stale or 'no sensor feedback'}")
            self.wait_cycles(1, timeout)

    def _wait_for(self, states: tuple[DriverState, ...], timeout: float, what: str) -> None:
        if not self.running:
            raise DriverFault(f"{what}: the cycle is not running")
        ok = self.wait_state(states + (S.FAULT,), timeout)
        with self._lock:
            if self._state == S.FAULT and S.FAULT not in states:
                raise DriverFault(self.fault_reason)
            if not ok or self._state not in states:
                reason = f"{what} did not finish within {timeout:g} s (state {self._state}: {self.drive_states()})"
                self._fault(reason)
                raise DriverFault(reason)

    def _begin_enable(self, event: Event) -> None:
        self._goal = None
        self._goal_time = -math.inf
        self._load_target = LoadTarget("hold", None)
        self.monitor.reset()
        for c in self._ctl:
            c.boot_ups = c.drive.heartbeat.boot_ups
            c.resync()
        self._apply(event)
        self._phase_start = self.clock()

    def _fault(self, reason: str) -> None:
        if self._state == S.FAULT:
            return
        self.fault_reason = reason
        self._fault_time = self.clock()
        self._goal = None
        logger.error("driver FAULT: %s", reason)
        self._apply(Event.FAULT)
        for listener in list(self.fault_listeners):
            try:
                listener(reason)
            except Exception:  # a listener must not break the cycle
                logger.exception("fault listener failed")

    def _limit_recoverable(self, problem: str) -> bool:
        """A measured limit (not a sensor fault) that limit recovery may move out of (driver.limit_guard)."""
        return (self.guard.soft is not None and "implausible" not in problem and "non-finite" not in problem
                and bool(limit_excess(self.limits, self._measurement)))

    def _recover_blocker(self) -> str:
        now = self.clock()
        for dev in self.bus.devices:
            if not dev.heartbeat.alive(self.cfg.heartbeat_timeout, now):
                return f"{dev.name} (node {dev.node_id}) heartbeat missing ({dev.heartbeat.age(now):.2f} s)"
        for c in self._ctl:
            if c.drive.heartbeat.boot_ups != c.boot_ups:
                return f"{c.drive.name} rebooted since configure: deactivate, cleanup and configure again"
        missing = [c.drive.name for c, ok in zip(self._ctl, self.referenced) if not ok]
        if missing:
            return f"not homed: {', '.join(missing)} (deactivate, then activate homes them)"
        if not self.bus.receive_thread_alive():
            return "the bus receive thread died: deactivate, cleanup and configure again"
        if self.bus.errors.bus_off_at is not None and now - self.bus.errors.bus_off_at < self.cfg.error_window:
            return "bus-off less than error_window ago"
        # Feedback must be flowing again (a late frame now and then is not a reason to refuse).
        stale = self._loss.stale(now, allowed=self.cfg.feedback_missed_cycles // 2)
        if stale:
            return stale
        if self._measurement is not None:
            problem = FeedbackMonitor(self.limits).check(self._measurement, self.referenced)
            if problem and "implausible" not in problem and not self._limit_recoverable(problem):
                return problem
        # Every drive must have finished the fault reaction (quick stop, then voltage off) and said
        # so in feedback newer than the fault, or the enable sequence would start on stale states.
        for c in self._ctl:
            if not (c.state in DRIVE_OFF and c.stamp > self._fault_time):
                return f"{REACTION_PENDING}: {c.drive.name} in {c.state}"
        return ""

    # ---- the thread ---------------------------------------------------------------------------
    def _run(self) -> None:
        settings = self.thread_settings = apply_cycle_thread_settings(self.cfg, self.waiter.policy.run_switch_interval)
        clock = self.clock
        thread_ns = time.thread_time_ns
        period = self.period
        waiter = self.waiter
        cpu_window = self.cpu_window
        deadline = clock() + period
        try:
            while not self._stop.is_set():
                waiter.wait(deadline)
                # The cycle's own CPU time: from the deadline to the end of its work (the wait for the
                # GIL and the spin of the waiter are not in it, so host noise does not hide it).
                c0 = thread_ns()
                t_sync = clock()
                complete = self._loss.count(self._last_sync)
                self._send_sync()
                self._syncs.record(t_sync)
                waiter.after_sync()
                previous_sync, self._last_sync = self._last_sync, t_sync
                t0 = clock()
                try:
                    with self._lock:
                        self._cycle(t_sync, t_sync - previous_sync, complete)
                except Exception as exc:  # never let the cycle thread die silently
                    logger.exception("cycle failed")
                    with self._lock:
                        self._fault(f"driver cycle error: {type(exc).__name__}: {exc}")
                cpu_ns = thread_ns() - c0
                cpu_window.add(cpu_ns)
                samples = self.timing
                if samples is not None:
                    samples.add(t_sync - deadline, complete, clock() - t0, waiter.margin, cpu_ns * 1e-9)
                deadline += period
                late = clock() - deadline
                if late > 0:
                    skipped = int(late // period) + 1
                    self.overruns += 1
                    deadline += skipped * period
        finally:
            restore(settings)

    # A failed send is a bus error the next cycle faults on (fault_detection), whatever the
    # interface raised: the cycle thread itself must keep running to quick-stop the drives.
    def _send_sync(self) -> None:
        try:
            self.bus.send_sync()
        except Exception as exc:
            self.bus.errors.note_send_error(exc)

    def _send(self, cob_id: int, data: bytes) -> None:
        try:
            self.bus.send(cob_id, data)
        except Exception as exc:
            self.bus.errors.note_send_error(exc)

    # ---- one cycle (lock held) ------------------------------------------------------------------
    def _cycle(self, now: float, dt: float, complete: bool) -> None:
        self.cycles += 1
        if dt > self.cfg.stall_grace:
            # The driver itself did not run for a while: let the receive thread catch up before
            # judging wall-clock ages (heartbeats).
            self._grace_until = now + self.cfg.stall_grace
        if self.cycles > 1:
            self._complete_window.append(complete)
            if not complete:
                self.incomplete_cycles += 1
        self._feedback_gap = 0 if complete else self._feedback_gap + 1
        self._read_feedback(dt)
        inactive_problem = ""
        if self._state in SUPERVISED:
            reason = self._detect_fault(now)
            if reason:
                self._fault(reason)
        elif self._state in (S.DISABLED, S.TARE):
            # Drives are off: report, do not latch (in FAULT nothing more is checked). TARE: the
            # fixtures make the spring-model cross-check wrong by design (driver.commissioning).
            inactive_problem = self._detect_fault(now, cross_check=self._state != S.TARE)
        self._advance_state(now)
        if inactive_problem:
            self._warnings = self._warnings + (inactive_problem,)
        self._transmit()
        for every, listener in self.cycle_listeners:
            if self.cycles % every == 0:
                try:
                    listener(self.cycles)
                except Exception:  # a listener must not break the cycle
                    logger.exception("cycle listener failed")
        # Wake a waiter only when its cycle count is reached (not every cycle: each wake-up costs
        # the cycle thread a GIL hand-over).
        if self._waiting_for and self.cycles >= min(self._waiting_for):
            self._cycle_done.notify_all()

    def _read_feedback(self, dt: float) -> None:
        for c in self._ctl:
            c.update(dt, self._syncs.dated)
        read = self._sensors.read(self._vsm, self._load)
        if read is None:
            return
        raw, oldest = read
        self._sensor_age = self.clock() - oldest
        self._raw_measurement = raw
        self._measurement = self._correction.apply(raw)
        new_sample, self._sample_stamp = oldest != self._sample_stamp, oldest
        if self._tare is not None or self._state == S.TARE:
            self._watch_tare(raw, new_sample)

    def _observe(self, now: float) -> FeedbackView:
        bus, errors = self.bus, self.bus.errors
        receive_error = None
        if not bus.receive_thread_alive():
            receive_error = str(errors.receive_error or (bus.network.notifier.exception if bus.network else None))
        return FeedbackView(
            bus_off=errors.bus_off_at is not None, receive_error=receive_error, send_error=errors.last_send_error,
            error_frames_recent=errors.recent(now), check_heartbeats=now > self._grace_until,
            devices=tuple([DeviceHealth(name, node_id, hb.age(now), emcy.active)
                           for name, node_id, hb, emcy in self._device_health]),
            drives=tuple([DriveHealth(c.drive.name, c.drive.node_id, c.state, c.statusword,
                                      c.drive.heartbeat.boot_ups != c.boot_ups) for c in self._ctl]),
            stale_feedback=self._loss.stale(now), has_measurement=self._measurement is not None)

    def _detect_fault(self, now: float, cross_check: bool = True) -> str:
        reason = detect_fault(self._observe(now), self.cfg, self._state)
        if reason:
            return reason
        reason = self.monitor.check(self._measurement, self.referenced, cross_check) or ""
        if self.guard.recovery_baseline:
            reason = self.guard.screen(reason, self._measurement)
        return reason

    def _step_drives(self, target_of: Callable[[DriveCtl], str]) -> None:
        for c in self._ctl:
            c.controlword = cia402.controlword_toward(c.state, target_of(c), c.controlword)

    def _advance_state(self, now: float) -> None:
        state = self._state
        warnings: list[str] = []
        if state == S.RUNNING and self._feedback_gap >= self.limits.feedback_hold_cycles:
            # No fresh measurement for the soft limits to predict from: hold until it flows again.
            self.holding = True
            warnings.append(f"feedback missing for {self._feedback_gap} cycles: setpoints held")
            self._step_drives(lambda c: cia402.OPERATION_ENABLED)
        elif state == S.RUNNING:
            old_vsm, old_load = [c.setpoint for c in self._vsm], [c.setpoint for c in self._load]
            old_force = [c.force_setpoint for c in self._load]
            self.holding = ramp_vsm(self._vsm, self._goal, self._goal_velocity, now - self._goal_time,
                                    self.limits, self.period, warnings)
            ramp_load(self._load, self._load_target, self.limits, self.period, warnings)
            switching = any(c.mode_shown != c.mode_wanted for c in self._load)   # bumpless: the measured force
            self.guard.apply(now, self.period, self._vsm, self._load, old_vsm, old_load, self._measurement,
                             self._load_target.mode, None if switching else old_force)
            if self.guard.clamps:
                warnings.append("soft limit: " + self.guard.describe())
            self._step_drives(lambda c: cia402.OPERATION_ENABLED)
        elif state in (S.ENABLING, S.RECOVERING) and not all(c.stamp > self._phase_start for c in self._ctl):
            # Decide only on drive states reported after the request (not on a TPDO from before it).
            for c in self._ctl:
                c.track()
        elif state == S.RECOVERING and any(c.state in DRIVE_FAULTED for c in self._ctl):
            self._step_drives(lambda c: drive_target(state, c.state, False))
            for c in self._ctl:
                c.track()
        elif state in (S.ENABLING, S.RECOVERING):
            if state == S.RECOVERING:
                self._begin_enable(Event.FAULT_CLEARED)
            for c in self._ctl:
                if c.state != cia402.OPERATION_ENABLED:
                    c.track()
            self._step_drives(lambda c: cia402.OPERATION_ENABLED)
            if all(c.state == cia402.OPERATION_ENABLED for c in self._ctl):
                self.holding = True
                self.guard.enabled(now)
                logger.info("drives enabled at their measured positions; load unit in position hold "
                            "(LoadCommand MODE_OFF) until a LoadCommand says otherwise; slow start for %g s",
                            self.limits.soft.start_time if self.limits.soft else 0.0)
                self._apply(Event.DRIVES_ENABLED)
        elif state == S.HOMING:
            self._step_homing(now)
        elif state in (S.FAULT, S.DISABLING):
            since = self._fault_time if state == S.FAULT else self._phase_start
            stopped_long_enough = now - since >= self.cfg.quick_stop_hold
            for c in self._ctl:
                c.track()
            self._step_drives(lambda c: drive_target(state, c.state, stopped_long_enough))
            if state == S.DISABLING and all(c.state in DRIVE_OFF for c in self._ctl):
                self._apply(Event.DRIVES_OFF)
            self.holding = True
        else:  # DISABLED / IDLE: power stages off, targets follow the measurement
            for c in self._ctl:
                c.track()
            self._step_drives(lambda c: drive_target(state, c.state, False))
        self._warnings = tuple(warnings)

    def _transmit(self) -> None:
        frames = self._rpdo_frames
        send = self.bus.network.bus.send
        for i, c in enumerate(self._ctl):
            d = c.drive
            if not math.isfinite(c.setpoint):
                continue            # no feedback yet: nothing sensible to send
            rpdo = frames[i]
            if rpdo is None or rpdo.layout is not d.rpdo:      # the mapping of this configuration
                rpdo = frames[i] = RpdoFrame(d.rpdo, d.position_scale, d.force_scale)
            try:
                frame = rpdo.fill(c.controlword, c.setpoint, c.force_setpoint)
            except ScalingError as exc:
                self._fault(f"{d.name}: target not representable: {exc}")
                continue
            try:
                send(frame)
            except Exception as exc:
                self.bus.errors.note_send_error(exc)
            if d.mode_rpdo is not None and c.mode_shown != c.mode_wanted and self.cycles % MODE_RESEND_CYCLES == 1:
                self._send(d.mode_rpdo.cob_id, d.encode_mode(c.mode_wanted))
