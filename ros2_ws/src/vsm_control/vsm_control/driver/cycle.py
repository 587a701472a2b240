"""The SYNC-driven driver cycle: its own thread, plain Python (no ROS), usable by tests and benches.

Every period (config/can_bus.yaml bus.cycle_period, 2 ms by default) the cycle thread
  1. sends SYNC at the deadline (waited for by vsm_control.driver.timing; the devices sample and
     answer with their TPDOs; they apply the RPDOs of the previous cycle);
  2. reads the latest TPDO feedback (decoded by the Notifier thread) and checks it: heartbeats
     (local monotonic stamps), EMCY, drive faults, bus errors, feedback freshness, and the
     measured limits of vsm_control.driver.safety (500 N, 10 bar, strokes, pose, sensor cross-check);
  3. computes each drive's controlword (CiA 402 stepping toward the wanted state, no blocking) and
     target: rate-limited toward the last valid command, held when the command is stale;
  4. sends the RPDOs (controlword + targets; mode changes as event PDOs), then wakes the
     cycle_listeners due (the node's publisher thread, vsm_control.driver.publishing).
No SDO inside the cycle. Commands are validated on arrival (CommandRejected, nothing moves).

States: IDLE (no cycle) -> ENABLING -> RUNNING; FAULT (every drive quick-stops, then voltage off:
stop category 1) until recover(); DISABLING -> DISABLED (deactivate). Drives are only enabled by
enable()/recover(): before them the cycle only tracks the measured positions.
Units SI; drive order: 3 VSM drives (legs 0..2), then the 2 load-unit drives.
"""
from __future__ import annotations

import ctypes
import gc
import logging
import math
import os
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from vsm_control.canbus import cia402
from vsm_control.canbus.devices import RemoteDrive
from vsm_control.canbus.network import RigBus
from vsm_control.canbus.scaling import INT16_RANGE, ScalingError, to_counts

from .safety import (CommandRejected, FeedbackMonitor, LoadTarget, Measurement, SafetyLimits, SpringEstimate,
                     step_toward, validate_actuator_command, validate_load_command)
from .timing import DeadlineWaiter, WakeMarginPolicy

logger = logging.getLogger(__name__)

IDLE = "IDLE"
ENABLING = "ENABLING"
RUNNING = "RUNNING"
FAULT = "FAULT"
RECOVERING = "RECOVERING"
DISABLING = "DISABLING"
DISABLED = "DISABLED"

PR_SET_TIMERSLACK = 29
MODE_RESEND_CYCLES = 10         # event PDO for a mode change repeated until the drive confirms it
TIMING_SAMPLES = 200_000        # period errors kept for the benchmark
REACTION_PENDING = "fault reaction still in progress"


class DriverFault(RuntimeError):
    """The driver is (or went) into FAULT; the message is the reason."""


@dataclass(frozen=True)
class DriveStatus:
    name: str
    node_id: int
    state: str
    statusword: int
    last_emcy_code: int
    position: float              # [m]
    velocity: float              # [m/s]
    target: float                # [m] or [N] in force mode
    heartbeat_age: float         # [s]
    mode: int


@dataclass(frozen=True)
class CycleSnapshot:
    """What the ROS side publishes; built on request from the cycle's latest values."""

    stamp: float                          # monotonic time of the cycle
    cycle_counter: int
    state: str
    fault_reason: str
    enabled: bool
    holding: bool
    measurement: Measurement | None
    spring: SpringEstimate | None
    actuator_velocities: np.ndarray
    drives: tuple[DriveStatus, ...]
    load_mode: str
    complete_fraction: float
    incomplete_cycles: int
    cycles: int
    overruns: int
    sensor_age: float                     # [s] age of the oldest measuring-module TPDO
    heartbeat_ages: dict[str, float]
    emcy: dict[str, str]
    error_frames_recent: int
    error_frames_total: int
    send_errors: int
    bus_load: float
    warnings: tuple[str, ...] = ()


@dataclass
class _DriveCtl:
    drive: RemoteDrive
    setpoint: float = math.nan           # position target [m]
    force_setpoint: float = 0.0          # [N]
    controlword: int = cia402.CW_DISABLE_VOLTAGE
    state: str = cia402.UNKNOWN
    statusword: int = 0
    position: float = math.nan
    force: float | None = None
    stamp: float = -math.inf
    velocity: float = 0.0
    mode_shown: int = cia402.MODE_CSP
    mode_wanted: int = cia402.MODE_CSP
    boot_ups: int = 0


@dataclass
class _Timing:
    period_errors: deque = field(default_factory=lambda: deque(maxlen=TIMING_SAMPLES))
    complete: deque = field(default_factory=lambda: deque(maxlen=TIMING_SAMPLES))
    compute: deque = field(default_factory=lambda: deque(maxlen=TIMING_SAMPLES))
    margin: deque = field(default_factory=lambda: deque(maxlen=TIMING_SAMPLES))


class DriverCycle:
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
        self._lock = threading.RLock()
        self._state = IDLE
        self._state_changed = threading.Condition(self._lock)
        self._cycle_done = threading.Condition(self._lock)
        self._waiting_for: list[int] = []          # cycle counts wait_cycles() callers wait for
        self.fault_reason = ""
        self.fault_listeners: list[Callable[[str], None]] = []
        #: (every n cycles, callback) run in the cycle thread after the RPDOs are sent, lock held:
        #: only for cheap hand-overs (setting an event), never for work
        self.cycle_listeners: list[tuple[int, Callable[[int], None]]] = []
        self._ctl = [_DriveCtl(d, mode_shown=d.mode_of_operation, mode_wanted=d.mode_of_operation)
                     for d in bus.drives]
        self._vsm = self._ctl[:len(bus.vsm_drives)]
        self._load = self._ctl[len(bus.vsm_drives):]
        names = self._channel_names()
        slots = {slot.channel.name: slot for slot in bus.module.slots}
        #: (feedback, position in the TPDO, SI per count) of: VSM leg forces, load leg forces, pitch, roll
        self._channel_slots = [(slots[n].feedback, slots[n].position, slots[n].channel.si_per_count)
                               for n in names["required"]]
        self._n_channels = (len(names["vsm_leg_force"]), len(names["load_leg_force"]))
        # commands
        self._goal: np.ndarray | None = None
        self._goal_velocity = limits.vsm_velocity_limit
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
        pairs = [(dev, fb) for dev in bus.devices for fb in dev.cyclic_feedback]
        self._cyclic_feedback = [fb for _, fb in pairs]
        self._device_of = {fb: dev for dev, fb in pairs}
        self._missed = dict.fromkeys(self._cyclic_feedback, 0)                # consecutive SYNCs unanswered
        self._missed_stamp = dict.fromkeys(self._cyclic_feedback, -math.inf)  # TPDO stamp when counted
        self._grace_until = -math.inf
        self.incomplete_cycles = 0
        self.timing = _Timing()
        self.record_timing = False
        self._measurement: Measurement | None = None
        self._sensor_age = math.inf
        self._warnings: tuple[str, ...] = ()
        self._prev_switch_interval: float | None = None
        self.waiter = DeadlineWaiter(WakeMarginPolicy.from_bus_config(self.cfg, self.period), clock=clock)

    # ---- public API (thread-safe) -------------------------------------------------------------
    @property
    def state(self) -> str:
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
            self._set_state(DISABLED)
            self._sync_setpoints_to_measured(all_drives=True)
        self._thread = threading.Thread(target=self._run, name="vsm-driver-cycle", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the cycle thread (call disable() first: SYNC stops, drives keep their last RPDO)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._thread = None
        with self._lock:
            self._set_state(IDLE)

    def enable(self, timeout: float | None = None) -> None:
        """Bring every drive to OPERATION ENABLED with its target synchronised to its measured
        position. Raises DriverFault with the reason when it fails."""
        timeout = timeout or self.limits.enable_timeout
        self._wait_feedback(timeout)
        with self._lock:
            if self._state == FAULT:
                raise DriverFault(f"in FAULT ({self.fault_reason}): use recover")
            self._begin_enable()
        self._wait_for((RUNNING,), timeout, "enable")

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

    def _wait_feedback(self, timeout: float) -> None:
        """Before enabling: every device's cyclic TPDOs must be arriving."""
        if not self.running:
            raise DriverFault("the cycle is not running")
        deadline = self.clock() + timeout
        while True:
            with self._lock:
                stale = self._stale_feedback(self.clock(), allowed=0)
                if not stale and self._measurement is not None:
                    return
            if self.clock() > deadline:
                raise DriverFault(f"no feedback before enabling: {stale or 'no sensor feedback'}")
            self.wait_cycles(1, timeout)

    def disable(self, timeout: float | None = None) -> None:
        """Quick stop, then disable voltage on every drive (deactivate). In FAULT the fault reaction
        does the same; this waits until every drive reports SWITCH ON DISABLED (or FAULT)."""
        timeout = timeout or self.limits.disable_timeout
        with self._lock:
            if self._state in (IDLE, DISABLED):
                return
            faulted = self._state == FAULT
            if not faulted:
                self._set_state(DISABLING)
                self._phase_start = self.clock()
        if not faulted:
            self._wait_for((DISABLED, FAULT), timeout, "disable")
            return
        off = (cia402.SWITCH_ON_DISABLED, cia402.FAULT)
        deadline = self.clock() + timeout
        while self.running and self.clock() < deadline:
            with self._lock:
                if all(c.state in off and c.stamp > self._fault_time for c in self._ctl):
                    return
            self.wait_cycles(1, timeout)
        raise DriverFault("disable: drives did not report SWITCH ON DISABLED within "
                          f"{timeout:g} s: " + ", ".join(f"{c.drive.name} {c.state}" for c in self._ctl))

    def recover(self, timeout: float | None = None) -> str:
        """Clear a fault and re-enable: only if its causes are gone, with every target re-synchronised
        to the measured position and the old command discarded. Returns a message; raises DriverFault."""
        timeout = timeout or self.limits.enable_timeout
        deadline = self.clock() + timeout
        while True:
            with self._lock:
                if self._state != FAULT:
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
            for dev in self.bus.devices:
                dev.emcy.clear()
            self.bus.errors.clear()
            self.monitor.reset()
            self.fault_reason = ""
            self._set_state(RECOVERING)
            self._phase_start = self.clock()
        self._wait_for((RUNNING,), timeout, "recover")
        return f"recovered from: {previous}"

    def command_actuators(self, actuator_lengths, velocity_limit: float = 0.0, age: float = 0.0) -> None:
        """A new ActuatorCommand (targets q_a [m], optional velocity limit [m/s], age of its stamp [s])."""
        if not age <= self.limits.max_command_age:
            raise CommandRejected(f"stale command: issued {age:.3f} s ago (max {self.limits.max_command_age:g} s)")
        targets, velocity = validate_actuator_command(self.limits, actuator_lengths, velocity_limit)
        with self._lock:
            if self._state != RUNNING:
                raise CommandRejected(self._not_running_reason())
            self._goal = targets
            self._goal_velocity = velocity
            self._goal_time = self.clock()

    def command_load(self, mode: int, torque=None, leg_targets=None, age: float = 0.0) -> LoadTarget:
        """A new LoadCommand (vsm_interfaces/LoadCommand MODE_*)."""
        if not self._load:
            raise CommandRejected("no load-unit drives configured")
        if not age <= self.limits.max_command_age:
            raise CommandRejected(f"stale command: issued {age:.3f} s ago (max {self.limits.max_command_age:g} s)")
        pose = None if self._measurement is None else self._measurement.pose
        target = validate_load_command(self.limits, mode, torque, leg_targets, pose)
        with self._lock:
            if self._state != RUNNING:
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
                fault_reason=self.fault_reason, enabled=self._state == RUNNING, holding=self.holding,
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
                warnings=self._warnings)

    # ---- state helpers (lock held) ------------------------------------------------------------
    def _set_state(self, state: str) -> None:
        if state != self._state:
            logger.info("driver state %s -> %s", self._state, state)
            self._state = state
            self._state_changed.notify_all()

    def _not_running_reason(self) -> str:
        if self._state == FAULT:
            return f"driver in FAULT ({self.fault_reason}): command ignored until recover"
        return f"drives not enabled (driver {self._state}): command ignored"

    def _wait_for(self, states: tuple[str, ...], timeout: float, what: str) -> None:
        if not self.running:
            raise DriverFault(f"{what}: the cycle is not running")
        ok = self.wait_state(states + (FAULT,), timeout)
        with self._lock:
            if self._state == FAULT and FAULT not in states:
                raise DriverFault(self.fault_reason)
            if not ok or self._state not in states:
                reason = f"{what} did not finish within {timeout:g} s (state {self._state}: " + \
                         ", ".join(f"{c.drive.name} {c.state}" for c in self._ctl) + ")"
                self._fault(reason)
                raise DriverFault(reason)

    def _begin_enable(self) -> None:
        self._goal = None
        self._goal_time = -math.inf
        self._load_target = LoadTarget("hold", None)
        self.monitor.reset()
        for c in self._ctl:
            c.boot_ups = c.drive.heartbeat.boot_ups
        self._sync_setpoints_to_measured(all_drives=True)
        self._set_state(ENABLING)
        self._phase_start = self.clock()

    def _sync_setpoints_to_measured(self, all_drives: bool) -> None:
        for c in self._ctl:
            if all_drives or c.state != cia402.OPERATION_ENABLED:
                fb = c.drive.decode_feedback()
                if fb is not None:
                    c.statusword, c.position, c.force, c.stamp = fb
                c.setpoint = c.position
                c.force_setpoint = c.force if c.force is not None else 0.0

    def _fault(self, reason: str) -> None:
        if self._state == FAULT:
            return
        self.fault_reason = reason
        self._fault_time = self.clock()
        self._goal = None
        logger.error("driver FAULT: %s", reason)
        self._set_state(FAULT)
        for listener in list(self.fault_listeners):
            try:
                listener(reason)
            except Exception:  # a listener must not break the cycle
                logger.exception("fault listener failed")

    def _recover_blocker(self) -> str:
        now = self.clock()
        for dev in self.bus.devices:
            if not dev.heartbeat.alive(self.cfg.heartbeat_timeout, now):
                return f"{dev.name} (node {dev.node_id}) heartbeat missing ({dev.heartbeat.age(now):.2f} s)"
        for c in self._ctl:
            if c.drive.heartbeat.boot_ups != c.boot_ups:
                return f"{c.drive.name} rebooted since configure: deactivate, cleanup and configure again"
        if not self.bus.receive_thread_alive():
            return "the bus receive thread died: deactivate, cleanup and configure again"
        if self.bus.errors.bus_off_at is not None and now - self.bus.errors.bus_off_at < self.cfg.error_window:
            return "bus-off less than error_window ago"
        # Feedback must be flowing again (a late frame now and then is not a reason to refuse).
        stale = self._stale_feedback(now, allowed=self.cfg.feedback_missed_cycles // 2)
        if stale:
            return stale
        if self._measurement is not None:
            problem = FeedbackMonitor(self.limits).check(self._measurement)
            if problem and "implausible" not in problem:
                return problem
        # Every drive must have finished the fault reaction (quick stop, then voltage off) and said
        # so in feedback newer than the fault, or the enable sequence would start on stale states.
        off = (cia402.SWITCH_ON_DISABLED, cia402.FAULT)
        for c in self._ctl:
            if not (c.state in off and c.stamp > self._fault_time):
                return f"{REACTION_PENDING}: {c.drive.name} in {c.state}"
        return ""

    # ---- the thread ---------------------------------------------------------------------------
    def _setup_thread(self) -> None:
        try:
            libc = ctypes.CDLL("libc.so.6", use_errno=True)
            libc.prctl(PR_SET_TIMERSLACK, ctypes.c_ulong(self.cfg.timer_slack_ns), 0, 0, 0)
        except (OSError, AttributeError):
            pass
        if self.cfg.sched_fifo_priority > 0:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.cfg.sched_fifo_priority))
            except (PermissionError, OSError, AttributeError) as exc:
                logger.warning("SCHED_FIFO not available: %s", exc)
        self._prev_switch_interval = sys.getswitchinterval()
        sys.setswitchinterval(self.waiter.policy.run_switch_interval)
        if self.cfg.gc_freeze:
            gc.freeze()

    def _run(self) -> None:
        self._setup_thread()
        clock = self.clock
        period = self.period
        waiter = self.waiter
        deadline = clock() + period
        try:
            while not self._stop.is_set():
                waiter.wait(deadline)
                t_sync = clock()
                complete = self._feedback_complete()
                self._send_sync()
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
                if self.record_timing:
                    self.timing.period_errors.append(t_sync - deadline)
                    self.timing.complete.append(complete)
                    self.timing.compute.append(clock() - t0)
                    self.timing.margin.append(waiter.margin)
                deadline += period
                late = clock() - deadline
                if late > 0:
                    skipped = int(late // period) + 1
                    self.overruns += 1
                    deadline += skipped * period
        finally:
            if self._prev_switch_interval is not None:
                sys.setswitchinterval(self._prev_switch_interval)

    def _feedback_complete(self) -> bool:
        """Before the next SYNC: did every cyclic TPDO arrive since the last one? Counts, per TPDO,
        the consecutive SYNCs without an answer."""
        since = self._last_sync
        complete = True
        missed = self._missed
        seen = self._missed_stamp
        for fb in self._cyclic_feedback:
            stamp = fb.stamp
            seen[fb] = stamp
            if stamp > since:
                missed[fb] = 0
            else:
                missed[fb] += 1
                complete = False
        return complete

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
        self._read_feedback(dt)
        inactive_problem = ""
        if self._state in (ENABLING, RUNNING, RECOVERING, DISABLING):
            reason = self._detect_fault(now)
            if reason:
                self._fault(reason)
        else:
            # Drives are off (DISABLED) or already faulted: report, do not latch.
            inactive_problem = self._detect_fault(now) if self._state == DISABLED else ""
        self._advance_state(now, dt)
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
            fb = c.drive.decode_feedback()
            if fb is None:
                continue
            sw, pos, force, stamp = fb
            if stamp != c.stamp:
                if math.isfinite(c.position) and dt > 0 and math.isfinite(dt):
                    c.velocity = (pos - c.position) / dt
                c.statusword, c.position, c.force, c.stamp = sw, pos, force, stamp
                c.state = cia402.state_from_statusword(sw)
            shown = c.drive.mode_display
            if shown is not None:
                c.mode_shown = shown
        values = []
        oldest = math.inf
        for feedback, position, scale in self._channel_slots:
            latest = feedback.latest
            if latest is None:
                return
            values.append(latest[0][position] * scale)
            if latest[1] < oldest:
                oldest = latest[1]
        self._sensor_age = self.clock() - oldest
        n_vsm, n_load = self._n_channels
        self._measurement = Measurement(
            actuator_positions=np.array([c.position for c in self._vsm]),
            leg_forces=np.array(values[:n_vsm]),
            pose=np.array(values[n_vsm + n_load:n_vsm + n_load + 2]),
            load_positions=np.array([c.position for c in self._load]),
            load_forces=np.array(values[n_vsm:n_vsm + n_load]),
        )

    def _channel_names(self) -> dict:
        chans = self.cfg.measuring_module.channels
        by = {q: sorted((c for c in chans if c.quantity == q), key=lambda c: c.leg or 0)
              for q in ("vsm_leg_force", "load_leg_force", "pitch", "roll")}
        names = {"vsm_leg_force": [c.name for c in by["vsm_leg_force"]],
                 "load_leg_force": [c.name for c in by["load_leg_force"]],
                 "pitch": by["pitch"][0].name, "roll": by["roll"][0].name}
        names["required"] = names["vsm_leg_force"] + names["load_leg_force"] + [names["pitch"], names["roll"]]
        return names

    def _stale_feedback(self, now: float, allowed: int | None = None) -> str:
        """A cyclic TPDO missing for more than `allowed` consecutive SYNCs (default: the configured limit)."""
        allowed = self.cfg.feedback_missed_cycles if allowed is None else allowed
        for fb in self._cyclic_feedback:
            if fb.stamp > self._missed_stamp[fb]:
                continue                # a frame arrived after the count was taken: flowing again
            missed = self._missed[fb]
            if missed > allowed or (allowed == 0 and not math.isfinite(fb.stamp)):
                dev = self._device_of[fb]
                what = "never received" if not math.isfinite(fb.stamp) else \
                    f"last {(now - fb.stamp) * 1e3:.1f} ms ago"
                return (f"feedback lost: {dev.name} (node {dev.node_id}) TPDO 0x{fb.layout.cob_id:X} missing "
                        f"for {missed} consecutive SYNCs ({what}, limit {self.cfg.feedback_missed_cycles})")
        return ""

    def _detect_fault(self, now: float) -> str:
        errors = self.bus.errors
        if errors.bus_off_at is not None:
            return "bus error: bus-off reported by the CAN controller"
        if not self.bus.receive_thread_alive():
            exc = errors.receive_error or (self.bus.network.notifier.exception if self.bus.network else None)
            return f"bus error: receive thread stopped ({exc})"
        if errors.last_send_error:
            return f"bus error: send failed ({errors.last_send_error})"
        recent = errors.recent(now)
        if recent >= self.cfg.error_frames_fault:
            return f"bus error: {recent} error frames within {self.cfg.error_window:g} s"
        for dev in self.bus.devices:
            if now > self._grace_until and not dev.heartbeat.alive(self.cfg.heartbeat_timeout, now):
                return (f"heartbeat lost: {dev.name} (node {dev.node_id}) silent for "
                        f"{dev.heartbeat.age(now):.3f} s (timeout {self.cfg.heartbeat_timeout:g} s)")
            if dev.emcy.active is not None:
                e = dev.emcy.active
                return f"EMCY from {dev.name} (node {dev.node_id}): {e.description}, error register 0x{e.register:02X}"
        for c in self._ctl:
            if c.drive.heartbeat.boot_ups != c.boot_ups and self._state in (RUNNING, ENABLING, RECOVERING):
                return f"{c.drive.name} (node {c.drive.node_id}) rebooted (boot-up message)"
            if c.state in (cia402.FAULT, cia402.FAULT_REACTION_ACTIVE) and self._state != RECOVERING:
                return f"drive fault: {c.drive.name} (node {c.drive.node_id}) in {c.state}, statusword 0x{c.statusword:04X}"
            if self._state == RUNNING and c.state != cia402.OPERATION_ENABLED:
                return f"drive {c.drive.name} left OPERATION ENABLED (now {c.state})"
        stale = self._stale_feedback(now)
        if stale:
            return stale
        if self._measurement is None:
            return "no sensor feedback"
        return self.monitor.check(self._measurement) or ""

    def _advance_state(self, now: float, dt: float) -> None:
        state = self._state
        warnings = []
        if state == RUNNING:
            self._run_targets(now, warnings)
        elif state in (ENABLING, RECOVERING) and not all(c.stamp > self._phase_start for c in self._ctl):
            # Decide only on drive states reported after the request (not on a TPDO from before it).
            for c in self._ctl:
                self._track(c)
        elif state in (ENABLING, RECOVERING):
            if state == RECOVERING and any(c.state in (cia402.FAULT, cia402.FAULT_REACTION_ACTIVE) for c in self._ctl):
                for c in self._ctl:
                    c.controlword = cia402.controlword_toward(c.state, cia402.SWITCH_ON_DISABLED, c.controlword)
                    self._track(c)
            else:
                if state == RECOVERING:
                    self._begin_enable()
                for c in self._ctl:
                    if c.state != cia402.OPERATION_ENABLED:
                        self._track(c)
                    c.controlword = cia402.controlword_toward(c.state, cia402.OPERATION_ENABLED, c.controlword)
                if all(c.state == cia402.OPERATION_ENABLED for c in self._ctl):
                    self.holding = True
                    self._set_state(RUNNING)
        elif state in (FAULT, DISABLING):
            since = self._fault_time if state == FAULT else self._phase_start
            stopped_long_enough = now - since >= self.cfg.quick_stop_hold
            for c in self._ctl:
                self._track(c)
                if c.state == cia402.OPERATION_ENABLED and not stopped_long_enough:
                    target = cia402.QUICK_STOP_ACTIVE
                elif c.state == cia402.QUICK_STOP_ACTIVE and not stopped_long_enough:
                    target = cia402.QUICK_STOP_ACTIVE
                elif c.state in (cia402.FAULT, cia402.FAULT_REACTION_ACTIVE):
                    target = c.state
                else:
                    target = cia402.SWITCH_ON_DISABLED
                c.controlword = cia402.controlword_toward(c.state, target, c.controlword)
            if state == DISABLING and all(c.state in (cia402.SWITCH_ON_DISABLED, cia402.FAULT) for c in self._ctl):
                self._set_state(DISABLED)
            self.holding = True
        else:  # DISABLED / IDLE: power stages off, targets follow the measurement
            for c in self._ctl:
                self._track(c)
                c.controlword = cia402.controlword_toward(c.state, cia402.SWITCH_ON_DISABLED, c.controlword)
        self._warnings = tuple(warnings)

    def _track(self, c: _DriveCtl) -> None:
        if math.isfinite(c.position):
            c.setpoint = c.position
        c.force_setpoint = c.force if c.force is not None else 0.0

    def _run_targets(self, now: float, warnings: list) -> None:
        dt = self.period
        if self._goal is not None and now - self._goal_time <= self.limits.watchdog_timeout:
            self.holding = False
            step = self._goal_velocity * dt
            for c, goal in zip(self._vsm, self._goal):
                c.setpoint = step_toward(c.setpoint, float(goal), step)
        else:
            self.holding = True
            if self._goal is not None:
                warnings.append(f"command watchdog: no ActuatorCommand for {now - self._goal_time:.3f} s, holding")
        target = self._load_target
        for j, c in enumerate(self._load):
            c.mode_wanted = cia402.MODE_CST if target.mode == "force" else cia402.MODE_CSP
            if c.mode_shown != c.mode_wanted:
                # switching: hold the position, keep the force setpoint at the measured force (bumpless)
                self._track(c)
                warnings.append(f"{c.drive.name}: switching to mode {c.mode_wanted}")
            elif target.mode == "position":
                c.setpoint = step_toward(c.setpoint, float(target.values[j]), self.limits.load_velocity_limit * dt)
            elif target.mode == "force":
                c.force_setpoint = step_toward(c.force_setpoint, float(target.values[j]),
                                               self.limits.load_force_rate_limit * dt)
                if math.isfinite(c.position):
                    c.setpoint = c.position
        for c in self._ctl:
            c.controlword = cia402.controlword_toward(c.state, cia402.OPERATION_ENABLED, c.controlword)

    def _transmit(self) -> None:
        for c in self._ctl:
            d = c.drive
            if not math.isfinite(c.setpoint):
                continue            # no feedback yet: nothing sensible to send
            try:
                target = to_counts(c.setpoint, d.position_scale)
                torque = to_counts(c.force_setpoint, d.force_scale, INT16_RANGE) if d.force_scale else 0
            except ScalingError as exc:
                self._fault(f"{d.name}: target not representable: {exc}")
                continue
            self._send(d.rpdo.cob_id, d.encode_rpdo(c.controlword, target, torque))
            if d.mode_rpdo is not None and c.mode_shown != c.mode_wanted and self.cycles % MODE_RESEND_CYCLES == 1:
                self._send(d.mode_rpdo.cob_id, d.encode_mode(c.mode_wanted))

    # ---- benchmark helpers --------------------------------------------------------------------
    def reset_timing(self) -> None:
        """Start a new window of timing samples (record_timing decides whether they are taken)."""
        self.timing = _Timing()

    def timing_stats(self) -> dict[str, float]:
        errs = np.abs(np.array(self.timing.period_errors)) * 1e6
        comp = np.array(self.timing.complete, dtype=bool)
        if errs.size == 0:
            return {}
        return {"cycles": int(errs.size), "complete_fraction": float(comp[1:].mean()) if comp.size > 1 else 0.0,
                "period_err_us_median": float(np.median(errs)), "period_err_us_p99": float(np.percentile(errs, 99)),
                "period_err_us_max": float(errs.max()),
                "compute_us_median": float(np.median(self.timing.compute) * 1e6),
                "wake_margin_us_median": float(np.median(self.timing.margin) * 1e6),
                "wake_margin_us_max": float(np.max(self.timing.margin) * 1e6)}
