"""Bus load of one SYNC cycle on classic CAN, with the worst-case bit-stuffing bound.

Frame length of a classic CAN data frame with n data bytes, in bit times, including the 3-bit
interframe space (Davis, Burns, Bril, Lukkien 2007, "CAN schedulability analysis: refuted,
revisited and revised", eq. 2):

    C(n) = g + 8 n + 13 + floor((g + 8 n - 1) / 4)

with g = 34 stuffable control bits for 11-bit identifiers (54 for 29-bit). The floor term is the
worst-case number of stuff bits (one after every 4 equal bits once the first 5 are sent); without
it the formula gives the unstuffed (nominal) length 47 + 8 n.

What a cycle has to carry:
  * cyclic frames: SYNC plus every synchronous PDO (RPDO targets, TPDO feedback), every cycle;
  * event frames: event-driven PDOs (mode changes), which may all fall into one cycle;
  * background: heartbeats, counted at their average rate (lowest priority identifiers, so they
    delay the cyclic frames by at most one frame: the blocking term below).

The driver refuses a configuration when
  (cyclic + average background) / cycle bits  > max_load_fraction,   or
  cyclic + event + one blocking frame          > cycle bits            (the worst cycle must still
                                                                         finish before the next SYNC).
The python-can virtual bus has no bitrate, so this check is the only place the limit exists there.
"""
from __future__ import annotations

from dataclasses import dataclass

from .config import BusConfig
from .errors import CanBusError

STANDARD_ID_STUFFABLE_BITS = 34
EXTENDED_ID_STUFFABLE_BITS = 54
UNSTUFFED_TRAILER_BITS = 13     # CRC delimiter, ACK slot + delimiter, EOF (7), interframe space (3)
MAX_CLASSIC_DLC = 8
HEARTBEAT_DLC = 1
SYNC_DLC = 0                    # SYNC without counter


class BusOverloadError(CanBusError, RuntimeError):
    """The configured cycle does not fit on the bus."""


def frame_bits(dlc: int, extended_id: bool = False, worst_case_stuffing: bool = True) -> int:
    """Bit times of one classic CAN data frame with `dlc` data bytes (see module docstring)."""
    if not 0 <= dlc <= MAX_CLASSIC_DLC:
        raise ValueError(f"classic CAN carries 0..8 data bytes, got {dlc}")
    g = EXTENDED_ID_STUFFABLE_BITS if extended_id else STANDARD_ID_STUFFABLE_BITS
    stuffable = g + 8 * dlc
    stuff = (stuffable - 1) // 4 if worst_case_stuffing else 0
    return stuffable + UNSTUFFED_TRAILER_BITS + stuff


@dataclass(frozen=True)
class Frame:
    name: str
    cob_id: int
    dlc: int
    kind: str          # "cyclic", "event" or "background"
    per_cycle: float   # average count per cycle (1 for cyclic/event worst case)

    def bits(self, worst_case_stuffing: bool = True) -> int:
        return frame_bits(self.dlc, worst_case_stuffing=worst_case_stuffing)


@dataclass(frozen=True)
class BusLoad:
    bitrate: int
    cycle_period: float
    frames: tuple[Frame, ...]
    cyclic_frames: int            # frames every cycle (SYNC + synchronous PDOs)
    cyclic_bits: int              # worst-case stuffing
    cyclic_bits_nominal: int      # without stuff bits
    event_bits: int               # all event PDOs in one cycle, worst case
    background_bits: float        # heartbeats, average per cycle, worst case stuffing
    blocking_bits: int            # one maximum-length lower-priority frame
    max_load_fraction: float

    @property
    def cycle_capacity_bits(self) -> float:
        return self.bitrate * self.cycle_period

    @property
    def load_fraction(self) -> float:
        """Average share of the bus the cycle uses (cyclic worst case + background)."""
        return (self.cyclic_bits + self.background_bits) / self.cycle_capacity_bits

    @property
    def load_fraction_nominal(self) -> float:
        return self.cyclic_bits_nominal / self.cycle_capacity_bits

    @property
    def worst_cycle_fraction(self) -> float:
        """The worst single cycle: cyclic + every event PDO + one blocking frame."""
        return (self.cyclic_bits + self.event_bits + self.blocking_bits) / self.cycle_capacity_bits

    @property
    def max_cycle_rate(self) -> float:
        """[Hz] highest SYNC rate at which the cyclic frames (worst case) alone fill the bus."""
        return self.bitrate / self.cyclic_bits

    @property
    def max_cycle_rate_nominal(self) -> float:
        return self.bitrate / self.cyclic_bits_nominal

    @property
    def fits(self) -> bool:
        return self.load_fraction <= self.max_load_fraction and self.worst_cycle_fraction <= 1.0

    def describe(self) -> str:
        return (f"{self.cyclic_frames} cyclic frames, {self.cyclic_bits} bits/cycle worst case "
                f"({self.cyclic_bits_nominal} unstuffed) + {self.event_bits} event + "
                f"{self.background_bits:.1f} background at {self.bitrate} bit/s and "
                f"{self.cycle_period * 1e3:.3g} ms: load {self.load_fraction:.3f} "
                f"(limit {self.max_load_fraction:.2f}), worst cycle {self.worst_cycle_fraction:.3f} "
                f"of the period, bus-limited rate {self.max_cycle_rate:.0f} Hz")


def cycle_frames(cfg: BusConfig, cycle_period: float | None = None) -> tuple[Frame, ...]:
    """All frames of one cycle of `cfg` (SYNC, PDOs, heartbeats)."""
    period = cfg.cycle_period if cycle_period is None else cycle_period
    frames = [Frame("SYNC", cfg.sync_cob_id, SYNC_DLC, "cyclic", 1.0)]
    for dev in cfg.devices:
        for pdo in dev.rpdos + dev.tpdos:
            kind = "event" if pdo.event else "cyclic"
            # A PDO sent every n-th SYNC can still coincide with all others in one cycle.
            frames.append(Frame(f"{dev.name}.{pdo.direction}{pdo.number}", pdo.cob_id, pdo.dlc, kind, 1.0))
        frames.append(Frame(f"{dev.name}.heartbeat", 0x700 + dev.node_id, HEARTBEAT_DLC, "background",
                            period / cfg.heartbeat_period))
    return tuple(frames)


def compute_bus_load(cfg: BusConfig, cycle_period: float | None = None,
                     bitrate: int | None = None) -> BusLoad:
    """Bus load of `cfg` (optionally at another cycle period or bitrate)."""
    period = cfg.cycle_period if cycle_period is None else cycle_period
    rate = cfg.bitrate if bitrate is None else bitrate
    frames = cycle_frames(cfg, period)
    cyclic = [f for f in frames if f.kind == "cyclic"]
    return BusLoad(
        bitrate=rate,
        cycle_period=period,
        frames=frames,
        cyclic_frames=len(cyclic),
        cyclic_bits=sum(f.bits() for f in cyclic),
        cyclic_bits_nominal=sum(f.bits(worst_case_stuffing=False) for f in cyclic),
        event_bits=sum(f.bits() for f in frames if f.kind == "event"),
        background_bits=sum(f.bits() * f.per_cycle for f in frames if f.kind == "background"),
        blocking_bits=frame_bits(MAX_CLASSIC_DLC),
        max_load_fraction=cfg.max_load_fraction,
    )


def check_bus_load(cfg: BusConfig, cycle_period: float | None = None) -> BusLoad:
    """Compute the bus load and raise BusOverloadError if the configuration does not fit."""
    load = compute_bus_load(cfg, cycle_period)
    if not load.fits:
        raise BusOverloadError("bus overloaded, configuration refused: " + load.describe())
    return load
