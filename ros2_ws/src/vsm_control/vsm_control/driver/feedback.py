"""Decoding the cycle's feedback: each drive's TPDO, the measuring module's channels, and the
count of SYNCs a cyclic TPDO went unanswered. Plain Python, read by the cycle thread only.

The TPDOs are decoded into immutable (values, monotonic stamp) tuples by python-can's Notifier
thread (vsm_control.canbus.devices); here they are turned into SI values once per cycle.
Units SI: positions [m], forces [N], angles [rad], times [s].
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from vsm_control.canbus import cia402
from vsm_control.canbus.config import DeviceConfig
from vsm_control.canbus.devices import RemoteDrive, RemoteMeasuringModule

from .safety import Measurement

#: TPDOs an actuator velocity is taken over: a TPDO dated one SYNC late (it arrived after the next
#: SYNC) then errs by at most 1/VELOCITY_SAMPLES of the interval instead of doubling it.
VELOCITY_SAMPLES = 4


@dataclass
class DriveCtl:
    """One drive as the cycle sees it: the last decoded feedback and what the cycle sends it."""

    drive: RemoteDrive
    setpoint: float = math.nan           # position target [m]
    force_setpoint: float = 0.0          # [N]
    controlword: int = cia402.CW_DISABLE_VOLTAGE
    state: str = cia402.UNKNOWN
    statusword: int = 0
    position: float = math.nan           # [m]
    force: float | None = None           # [N]
    stamp: float = -math.inf             # monotonic time of the TPDO
    velocity: float = 0.0                # [m/s] over the last VELOCITY_SAMPLES TPDOs, SYNC-dated (driver.sync_dating)
    samples: deque = field(default_factory=lambda: deque(maxlen=VELOCITY_SAMPLES + 1))   # (SYNC time, position)
    mode_shown: int = cia402.MODE_CSP
    mode_wanted: int = cia402.MODE_CSP
    boot_ups: int = 0                    # boot-up messages seen when last enabled

    def update(self, dt: float, dated=None) -> None:
        """Take the drive's last TPDO and its mode display. A new TPDO's velocity: the position
        difference over the last VELOCITY_SAMPLES samples divided by the time between the SYNCs
        they answer (`dated(stamp)`, driver.sync_dating); without `dated`, over `dt` [s]."""
        fb = self.drive.decode_feedback()
        if fb is not None:
            sw, pos, force, stamp = fb
            if stamp != self.stamp:
                t_sample = dated(stamp) if dated is not None else math.nan
                if math.isfinite(t_sample) and math.isfinite(pos):
                    if self.samples and t_sample <= self.samples[-1][0]:
                        self.samples.clear()       # two TPDOs dated to one SYNC: start over
                    self.samples.append((t_sample, pos))
                    (t0, p0), (t1, p1) = self.samples[0], self.samples[-1]
                    if t1 > t0:
                        self.velocity = (p1 - p0) / (t1 - t0)
                elif math.isfinite(self.position) and dt > 0 and math.isfinite(dt):
                    self.velocity = (pos - self.position) / dt
                self.statusword, self.position, self.force, self.stamp = sw, pos, force, stamp
                self.state = cia402.state_from_statusword(sw)
        shown = self.drive.mode_display
        if shown is not None:
            self.mode_shown = shown

    def resync(self) -> None:
        """Re-read the last TPDO (state not re-derived) and put both setpoints at the measurement."""
        fb = self.drive.decode_feedback()
        if fb is not None:
            self.statusword, self.position, self.force, self.stamp = fb
        self.setpoint = self.position
        self.force_setpoint = self.force if self.force is not None else 0.0

    def track(self) -> None:
        """Setpoints follow the measurement (drive not commanded: no jump when it is enabled)."""
        if math.isfinite(self.position):
            self.setpoint = self.position
        self.force_setpoint = self.force if self.force is not None else 0.0


def _channels_by_quantity(module_cfg: DeviceConfig) -> list[str]:
    """Channel names in Measurement order: VSM leg forces (leg 0..2), load leg forces, pitch, roll."""
    by = {q: sorted((c for c in module_cfg.channels if c.quantity == q), key=lambda c: c.leg or 0)
          for q in ("vsm_leg_force", "load_leg_force", "pitch", "roll")}
    return [c.name for q in ("vsm_leg_force", "load_leg_force") for c in by[q]] + \
        [by["pitch"][0].name, by["roll"][0].name]


class SensorChannels:
    """The measuring module's channels of one cycle as a Measurement (forces [N], pose [rad])."""

    def __init__(self, module: RemoteMeasuringModule, module_cfg: DeviceConfig):
        slots = {slot.channel.name: slot for slot in module.slots}
        #: (feedback, position in the TPDO, SI per count) in Measurement order
        self._slots = [(slots[n].feedback, slots[n].position, slots[n].channel.si_per_count)
                       for n in _channels_by_quantity(module_cfg)]
        self._n_vsm = sum(c.quantity == "vsm_leg_force" for c in module_cfg.channels)
        self._n_load = sum(c.quantity == "load_leg_force" for c in module_cfg.channels)

    def read(self, vsm: list[DriveCtl], load: list[DriveCtl]) -> tuple[Measurement, float] | None:
        """(measurement, monotonic stamp of its oldest TPDO), or None while a channel has no data."""
        values = []
        oldest = math.inf
        for feedback, position, scale in self._slots:
            latest = feedback.latest
            if latest is None:
                return None
            values.append(latest[0][position] * scale)
            if latest[1] < oldest:
                oldest = latest[1]
        n_vsm, n_load = self._n_vsm, self._n_load
        return Measurement(
            actuator_positions=np.array([c.position for c in vsm]),
            leg_forces=np.array(values[:n_vsm]),
            pose=np.array(values[n_vsm + n_load:n_vsm + n_load + 2]),
            load_positions=np.array([c.position for c in load]),
            load_forces=np.array(values[n_vsm:n_vsm + n_load]),
        ), oldest


class TpdoLossCounter:
    """Per cyclic TPDO of every device: the consecutive SYNCs it went unanswered. Counted in SYNCs
    sent, so a stall of the driver's own process is not mistaken for a silent device."""

    def __init__(self, devices: list, limit: int):
        self.limit = limit                  # missed SYNCs before the feedback counts as lost
        pairs = [(dev, fb) for dev in devices for fb in dev.cyclic_feedback]
        self._feedback = [fb for _, fb in pairs]
        self._device_of = {fb: dev for dev, fb in pairs}
        self._missed = dict.fromkeys(self._feedback, 0)
        self._seen = dict.fromkeys(self._feedback, -math.inf)      # TPDO stamp when counted

    def count(self, last_sync: float) -> bool:
        """Before the next SYNC: did every cyclic TPDO arrive since the SYNC at `last_sync`?"""
        complete = True
        missed, seen = self._missed, self._seen
        for fb in self._feedback:
            stamp = fb.stamp
            seen[fb] = stamp
            if stamp > last_sync:
                missed[fb] = 0
            else:
                missed[fb] += 1
                complete = False
        return complete

    def stale(self, now: float, allowed: int | None = None) -> str:
        """The first cyclic TPDO missing for more than `allowed` consecutive SYNCs (default: the
        limit; 0 also reports a TPDO never received), as a fault reason; "" if none."""
        allowed = self.limit if allowed is None else allowed
        for fb in self._feedback:
            if fb.stamp > self._seen[fb]:
                continue                # a frame arrived after the count was taken: flowing again
            missed = self._missed[fb]
            if missed > allowed or (allowed == 0 and not math.isfinite(fb.stamp)):
                dev = self._device_of[fb]
                what = "never received" if not math.isfinite(fb.stamp) else \
                    f"last {(now - fb.stamp) * 1e3:.1f} ms ago"
                return (f"feedback lost: {dev.name} (node {dev.node_id}) TPDO 0x{fb.layout.cob_id:X} missing "
                        f"for {missed} consecutive SYNCs ({what}, limit {self.limit})")
        return ""
