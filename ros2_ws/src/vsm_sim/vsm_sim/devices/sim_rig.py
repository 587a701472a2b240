"""The simulated rig on the bus: the drives and the measuring module fed by a rig model.

SYNC step (in the bus's receive thread), for SYNC n:
  1. sample the rig (its state at t_n) and send every synchronous TPDO;
  2. apply the RPDOs received since SYNC n-1 (controlword, targets) to the CiA 402 state machines;
  3. hand targets and power-stage states to the rig model and advance it by one SYNC period (0x1006)
     per SYNC received since its last step: the rig's clock is the master's SYNC, as a drive's
     interpolation is (a SYNC the host delivered late does not stretch the step its targets were
     computed for, or the drive would see speeds the driver never commanded). The position
     targets are interpolated linearly from the last step's to this one's, as a CSP drive does
     over its interpolation period (0x60C2): on a slow bus (10 ms) a staircase of targets would
     shake a 15 Hz position loop faster than the setpoint moves. A SYNC that waited in the receive
     queue for more than a period (the host starved the process) is answered without a model
     step: the queued SYNCs get their TPDOs first, and the model catches up over all of them in one
     step (at most max_step). One that waited longer than stale_sync_age() (STALE_SYNC_PERIODS,
     at least STALE_SYNC_MIN_AGE) is not answered at all
     (a device answers at once or never), but its period is simulated: a starved simulator loses
     feedback cycles, which the driver counts, instead of building a backlog whose feedback
     arrives seconds late, and loses no time.
So feedback leaves within microseconds of the SYNC, and the model is called from one thread only.

What the devices report of the model's true state, in this order: the truth's transducer errors
(vsm_sim.sensors.transduced: load-cell gain/offset, angle-sensor offset), then the noise model of
sim.yaml (`sensors`, when given), then fault injection (vsm_sim.faults), then the devices' counts.
The truth's encoder offsets live in the drives (vsm_sim.devices.drive: position frame).

Units on the bus are device counts; the scales come from config/can_bus.yaml (vsm_control.canbus).
"""
from __future__ import annotations

import logging
import threading
import time
from typing import Callable

import can
import numpy as np
from canopen.nmt import NMT_STATES

from vsm_control.canbus import cia402
from vsm_control.canbus.config import BusConfig

from ..rig_interface import RigModel
from ..sensors import transduced
from ..truth import Imperfections
from .device import SimDevice
from .drive import SimDrive
from .measuring_module import SimMeasuringModule
from .network import SimNetwork

logger = logging.getLogger(__name__)

# A drive with power on faults after this many missing SYNC periods (0x1006). Generous (0.5 s at
# 500 Hz): the simulator shares its machine, and a starved thread must not look like a lost master.
SYNC_LOSS_CYCLES = 250
EMCY_SYNC_LOSS = 0x8700             # CiA 301 EMCY "monitoring: sync controller"
# [s] the longest model step: a longer backlog is not simulated. The RK4 sub-steps keep any step up
# to it accurate, so a catch-up after a starved period loses no time.
MAX_CATCH_UP_STEP = 0.1
# A SYNC that waited longer than this many periods in the receive queue, and at least
# STALE_SYNC_MIN_AGE, is dropped: a backlog, not the scheduling latency of a loaded host (at 2 ms
# three periods are 6 ms, which a busy machine's scheduler exceeds now and then).
STALE_SYNC_PERIODS = 3.0
STALE_SYNC_MIN_AGE = 0.2     # [s]
MAX_RAMP_STEPS = 50     # interpolation steps of one model step at most (a longer catch-up: coarser)
MAX_QUEUE_LAG = 60.0   # [s] a larger SYNC age means the timestamp is not comparable (not a backlog)


def _lerp(a: tuple, b: tuple, f: float) -> tuple:
    """The targets a fraction f of the way from `a` to `b` (same length)."""
    return tuple(x + (y - x) * f for x, y in zip(a, b))


class SimRig:
    """Simulated drives and measuring module fed by a RigModel, answering on one python-can bus.

    `bus`: an open python-can bus (e.g. can.Bus(interface="virtual", channel=...)); by default one
    is opened from the configuration's interface/channel/bitrate. `max_step` caps the model step
    of a catch-up after a backlog of SYNCs [s] (default MAX_CATCH_UP_STEP). `sensors`: an object with
    `read(model) -> readings` (leg_forces, load_unit_forces, pose, actuator_positions,
    load_unit_positions), e.g. vsm_sim.sensors.RigSensors, adding noise/offset/quantisation on top
    of the model's true state; without it the devices report the true state. Fault injection
    (vsm_sim.faults) acts on top of either. `imperfections` (vsm_sim.truth.Imperfections, default
    ideal): the truth's load-cell and angle-sensor errors (before the noise model) and the drives'
    power-up encoder offsets; the rig model takes the truth's seal friction itself.
    """

    def __init__(self, cfg: BusConfig, model: RigModel, bus: can.BusABC | None = None,
                 max_step: float | None = None, sensors=None, imperfections: Imperfections | None = None):
        self.cfg = cfg
        self.model = model
        self.max_step = MAX_CATCH_UP_STEP if max_step is None else max_step
        self.sensors = sensors
        self.imperfections = Imperfections() if imperfections is None else imperfections
        self._transducers_ideal = self.imperfections.transducers_ideal
        self._own_bus = bus is None
        if bus is None:
            bus = can.Bus(interface=cfg.interface, channel=cfg.channel, bitrate=cfg.bitrate)
        self.network = SimNetwork(bus)
        offsets = self.imperfections.encoder_offset          # 3 VSM drives, then the 2 load-unit drives
        self.vsm_drives = [SimDrive(self.network, d, offsets[d.leg]) for d in cfg.vsm_drives]
        self.load_drives = [SimDrive(self.network, d, offsets[3 + d.leg]) for d in cfg.load_drives]
        self.drives = self.vsm_drives + self.load_drives
        self.module = SimMeasuringModule(self.network, cfg.measuring_module)
        self.devices: list[SimDevice] = [*self.drives, self.module]
        self.network.subscribe(cfg.sync_cob_id, self._on_sync)
        self.network.heartbeats.tick_hooks.append(self._sync_watchdog)
        self._lock = threading.Lock()
        self._last_sync: float | None = None
        self._unsimulated_syncs = 0              # SYNCs received since the last model step
        self.model_steps_deferred = 0            # SYNCs answered without a model step (catching up)
        self.syncs_dropped = 0                   # SYNCs not answered: they waited > stale_sync_age()
        self.sync_count = 0
        self.model_step_s = 0.0           # duration of the last model step (diagnostics)
        self.started = False
        #: SYNC hooks of fault injection, called after the TPDOs of each SYNC.
        self.sync_hooks: list[Callable[[], None]] = []
        self._sent: dict[str, tuple] = {}          # last inputs handed to the model
        self.model_errors = 0
        self.last_model_error = ""
        self._read_model()

    # -- lifecycle --
    def start(self) -> "SimRig":
        """Connect to the bus and power the devices on (boot-up, heartbeats)."""
        if not self.started:
            self.network.connect()
            for dev in self.devices:
                dev.boot()
            with self._lock:
                self.module.sample(self._read_model())
            self.started = True
        return self

    def stop(self) -> None:
        """Power off: heartbeats stop, the bus connection closes (like pulling the cable)."""
        if self.started:
            self.started = False
            for dev in self.devices:
                dev.silent = True
            self.network.disconnect()

    def __enter__(self) -> "SimRig":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def drive(self, name: str) -> SimDrive:
        for d in self.drives:
            if d.name == name:
                return d
        raise KeyError(name)

    # -- SYNC --
    def _read_model(self) -> dict[str, float]:
        m = self.model
        src = m if self._transducers_ideal else transduced(m, self.imperfections)
        src = src if self.sensors is None else self.sensors.read(src)
        q_a = [float(v) for v in src.actuator_positions]
        v_a = [float(v) for v in m.actuator_velocities]
        lu_pos = [float(v) for v in src.load_unit_positions]
        lu_force = [float(v) for v in src.load_unit_forces]
        for d in self.vsm_drives:
            d.update_actual(q_a[d.cfg.leg], None, v_a[d.cfg.leg])
        for d in self.load_drives:
            d.update_actual(lu_pos[d.cfg.leg], lu_force[d.cfg.leg], 0.0)
        forces = [float(v) for v in src.leg_forces]
        pose = [float(v) for v in src.pose]
        values = {}
        for ch in self.module.channels.values():
            if ch.quantity == "vsm_leg_force":
                v = forces[ch.leg]
            elif ch.quantity == "load_leg_force":
                v = lu_force[ch.leg]
            elif ch.quantity == "pitch":
                v = pose[0]
            else:
                v = pose[1]
            values[ch.name] = float(v)
        return values

    def _on_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self._lock:
            now = time.monotonic()
            period = self.sync_period()
            queued = time.time() - timestamp      # bus timestamps are epoch seconds (virtual, socketcan)
            comparable = -period < queued < MAX_QUEUE_LAG
            self.sync_count += 1
            self._last_sync = now
            self._unsimulated_syncs += 1
            if comparable and queued > self.stale_sync_age(period):
                # A backlog (the host starved this process): a device answers a SYNC at once or
                # never, so this one gets no TPDOs; its period is simulated at the next SYNC on time.
                self.syncs_dropped += 1
                return
            # 1. feedback sampled at this SYNC
            self.module.sample(self._read_model())
            for dev in self.devices:
                dev.transmit_sync_tpdos()
            for hook in list(self.sync_hooks):
                hook()
            # 2. RPDOs of the last cycle take effect
            for d in self.drives:
                d.apply_sync()
                d.transmit_event_tpdos()
            # 3. model advances over the SYNC periods since its last step, unless this SYNC waited
            #    in the receive queue longer than a period: then answer the queued SYNCs first and
            #    catch up once the queue is drained, or after STALE_SYNC_PERIODS of them.
            behind = comparable and queued > period
            if behind and self._unsimulated_syncs < STALE_SYNC_PERIODS:
                self.model_steps_deferred += 1
                return
            dt = min(self._unsimulated_syncs * period, self.max_step)
            self._unsimulated_syncs = 0
            t0 = time.perf_counter()
            try:
                self._advance(dt, period)
            except Exception as exc:        # a model refusing an input or diverging: keep the bus alive
                self.model_errors += 1
                self.last_model_error = f"{type(exc).__name__}: {exc}"
                logger.error("rig model: %s", self.last_model_error)
            self.model_step_s = time.perf_counter() - t0

    @staticmethod
    def stale_sync_age(period: float) -> float:
        """[s] the receive-queue wait beyond which a SYNC is dropped (see STALE_SYNC_PERIODS)."""
        return max(STALE_SYNC_PERIODS * period, STALE_SYNC_MIN_AGE)

    def sync_period(self) -> float:
        """The SYNC period the master runs [s]: the drives' communication cycle period 0x1006, which
        the driver writes at configure (on the bridge it runs slower than the rig's own bus config);
        the bus config's cycle_period until it is written."""
        us = self.drives[0].od_raw(cia402.COMMUNICATION_CYCLE_PERIOD) if self.drives else 0
        return us * 1e-6 if us > 0 else self.cfg.cycle_period

    def _sync_watchdog(self) -> None:
        """A drive with its power stage on (OPERATION ENABLED / QUICK STOP ACTIVE) faults when the
        SYNC stops for SYNC_LOSS_CYCLES periods of its 0x1006 (the master is gone: driver process
        killed, cable pulled): CiA 402 fault reaction, EMCY 0x8700."""
        last = self._last_sync
        if last is None:
            return
        now = time.monotonic()
        with self._lock:
            for d in self.drives:
                period = d.od_raw(cia402.COMMUNICATION_CYCLE_PERIOD) * 1e-6
                if period > 0 and d.state in (cia402.OPERATION_ENABLED, cia402.QUICK_STOP_ACTIVE) \
                        and now - last > SYNC_LOSS_CYCLES * period:
                    d.inject_fault(EMCY_SYNC_LOSS)
                    d.clear_fault_condition()          # resettable once the SYNC is back
                    d.state = cia402.FAULT             # no SYNC to finish the reaction: power off now

    def _advance(self, dt: float, period: float) -> None:
        """The model over dt [s], the position targets (VSM drives, load unit in position mode)
        ramped from the ones handed over at the last step to the present ones in steps of the
        model's target_interpolation_step (a model without it, e.g. the quasi-static one: one step).
        A catch-up over several periods is ramped the same way: one target jump of n cycles' travel
        is not what the drive would have followed (its P loop would run it to its speed limit)."""
        new = self._targets()
        old = self._sent.get("ramp_from")
        self._sent["ramp_from"] = new
        step = getattr(self.model, "target_interpolation_step", None)
        n = 1 if step is None else min(MAX_RAMP_STEPS, max(1, round(dt / step)))
        if old is None or n == 1 or old == new or old[0] != new[0]:
            self._command_model(new)
            self.model.step(dt)
            return
        mode, vsm_from, load_from = old
        _, vsm_to, load_to = new
        for j in range(1, n + 1):
            f = j / n
            self._command_model((mode, _lerp(vsm_from, vsm_to, f), _lerp(load_from, load_to, f)))
            self.model.step(dt / n)

    def _targets(self) -> tuple:
        """(load-unit mode, VSM position targets [m], load-unit targets [m] or [N]) at this SYNC."""
        vsm = tuple(d.position_target_m() for d in self.vsm_drives)
        if self.load_drives and all(d.power_stage_following and d.mode == cia402.MODE_CST
                                    for d in self.load_drives):
            return ("force", vsm, tuple(d.force_target_n() for d in self.load_drives))
        # Mixed or position: a drive not in force mode holds/follows its position.
        return ("position", vsm, tuple(d.position_target_m() for d in self.load_drives))

    def _command_model(self, targets: tuple) -> None:
        """Power-stage states and `targets` (SimRig._targets' form) to the model; a setter is only
        called when its input changed (the model validates every call, and at rest nothing changes)."""
        m = self.model
        enabled = tuple([d.power_stage_following for d in self.drives] + [False] * (2 - len(self.load_drives)))
        if enabled != self._sent.get("enabled"):
            m.set_drives_enabled(np.array(enabled, dtype=bool))
            self._sent["enabled"] = enabled
        mode, vsm, load = targets
        if vsm != self._sent.get("targets"):
            m.set_actuator_targets(np.array(vsm))
            self._sent["targets"] = vsm
        if self.load_drives and (mode, load) != self._sent.get("load"):
            m.set_load_unit_targets(np.array(load), mode)
            self._sent["load"] = (mode, load)

    def set_fixture(self, vent_springs: bool, detach_load_unit: bool, pin_ankle: bool) -> dict[str, bool]:
        """The workshop fixtures of commissioning on the rig model (vsm_sim.physics.DynamicRig.set_fixtures:
        vented springs, detached control unit, pinned ankle). ValueError for a model without them."""
        setter = getattr(self.model, "set_fixtures", None)
        if setter is None:
            raise ValueError(f"the {type(self.model).__name__} rig model has no workshop fixtures "
                             "(use the dynamic model: --model dynamic)")
        with self._lock:
            setter(bool(vent_springs), bool(detach_load_unit), bool(pin_ankle))
            return dict(self.model.fixtures)

    def nmt_states(self) -> dict[str, str]:
        return {d.name: NMT_STATES.get(d.node.nmt._state, "?") for d in self.devices}
