"""Driver-side wrappers of the rig's CANopen devices, built on the canopen library.

  RemoteDrive            a CiA 402 drive (canopen BaseNode402): identity check, heartbeat producer
                         time, PDO mapping and mode of operation over SDO at configure; cyclic
                         RPDO packing and TPDO decoding for the cycle thread.
  RemoteMeasuringModule  the CiA 404-style measuring module (canopen RemoteNode): 5 leg forces,
                         2 angles, sent as synchronous TPDOs.
  HeartbeatWatch         heartbeat consumer (canopen has none), timed with local monotonic stamps.
  EmcyWatch              EMCY consumer on top of canopen's EmcyConsumer, with monotonic stamps.

Threading: the receive handlers run in python-can's Notifier thread and only decode and store an
immutable tuple (atomic under the GIL); SDO is used only by configure/recover, never from a
handler (an SDO call inside a handler stalls all reception) and never from the cycle thread.
"""
from __future__ import annotations

import struct
import threading
import time
from dataclasses import dataclass
from typing import Callable

import canopen
from canopen.emcy import EmcyError
from canopen.profiles.p402 import BaseNode402

from . import cia402
from .config import BusConfig, ChannelConfig, DeviceConfig, PdoConfig, object_dictionary
from .errors import CanBusError
from .pdo import PdoLayout, mapping_value
from .scaling import to_counts

PDO_NOT_VALID = 1 << 31
EMCY_ERROR_RESET = 0x0000
MILLI = 1e3


class DeviceConfigurationError(CanBusError, RuntimeError):
    """A device did not answer, is not the configured device, or refused its configuration."""


# ---- consumers ------------------------------------------------------------------------------------
class HeartbeatWatch:
    """Heartbeat consumer of one node (COB-ID 0x700 + id), timed with time.monotonic()."""

    BOOT_UP = 0x00

    def __init__(self, network: canopen.Network, node_id: int, clock: Callable[[], float] = time.monotonic):
        self.node_id = node_id
        self._clock = clock
        self.last_seen: float | None = None
        self.nmt_state: int | None = None
        self.boot_ups = 0
        self._seen = threading.Event()
        network.subscribe(0x700 + node_id, self._on_heartbeat)

    def _on_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if not data:
            return
        state = data[0] & 0x7F
        if state == self.BOOT_UP:
            self.boot_ups += 1
        self.nmt_state = state
        self.last_seen = self._clock()
        self._seen.set()

    def wait_first(self, timeout: float) -> bool:
        return self._seen.wait(timeout)

    def age(self, now: float | None = None) -> float:
        """[s] since the last heartbeat (inf if none yet)."""
        if self.last_seen is None:
            return float("inf")
        return (self._clock() if now is None else now) - self.last_seen

    def alive(self, timeout: float, now: float | None = None) -> bool:
        return self.age(now) <= timeout


@dataclass(frozen=True)
class EmcyRecord:
    code: int
    register: int
    data: bytes
    stamp: float          # local monotonic time of reception

    @property
    def description(self) -> str:
        return str(EmcyError(self.code, self.register, self.data, self.stamp))


class EmcyWatch:
    """EMCY consumer of one node: the last EMCY and whether an error is active (code != 0)."""

    def __init__(self, node: canopen.RemoteNode, clock: Callable[[], float] = time.monotonic):
        self._clock = clock
        self.last: EmcyRecord | None = None
        self.active: EmcyRecord | None = None
        self.count = 0
        node.emcy.add_callback(self._on_emcy)

    def _on_emcy(self, entry: EmcyError) -> None:
        record = EmcyRecord(entry.code, entry.register, bytes(entry.data), self._clock())
        self.last = record
        self.count += 1
        self.active = None if entry.code == EMCY_ERROR_RESET else record

    def clear(self) -> None:
        self.active = None


# ---- feedback of one TPDO --------------------------------------------------------------------------
class TpdoFeedback:
    """Latest decoded values of one TPDO as (values, monotonic stamp), replaced atomically."""

    def __init__(self, network: canopen.Network, layout: PdoLayout, clock: Callable[[], float] = time.monotonic):
        self.layout = layout
        self._clock = clock
        self.latest: tuple[tuple[int, ...], float] | None = None
        self.received = 0
        self.malformed = 0
        network.subscribe(layout.cob_id, self._on_frame)

    def _on_frame(self, can_id: int, data: bytearray, timestamp: float) -> None:
        try:
            values = self.layout.decode(data)
        except Exception:  # wrong length / garbage: count it, keep the last good values
            self.malformed += 1
            return
        self.latest = (values, self._clock())
        self.received += 1

    @property
    def stamp(self) -> float:
        latest = self.latest
        return float("-inf") if latest is None else latest[1]


# ---- devices ---------------------------------------------------------------------------------------
class RemoteDevice:
    """Common part of the rig's remote nodes."""

    node: canopen.RemoteNode

    def __init__(self, network: canopen.Network, cfg: DeviceConfig, bus_cfg: BusConfig,
                 node: canopen.RemoteNode, clock: Callable[[], float] = time.monotonic):
        self.cfg = cfg
        self.bus_cfg = bus_cfg
        self.network = network
        self.node = node
        self.node.sdo.RESPONSE_TIMEOUT = bus_cfg.sdo_timeout
        network.add_node(self.node)
        self.heartbeat = HeartbeatWatch(network, cfg.node_id, clock)
        self.emcy = EmcyWatch(self.node, clock)
        od = self.node.object_dictionary
        self.rpdo_layouts = {p.number: PdoLayout.from_config(p, od) for p in cfg.rpdos}
        self.tpdo_layouts = {p.number: PdoLayout.from_config(p, od) for p in cfg.tpdos}
        self.feedback = {n: TpdoFeedback(network, layout, clock) for n, layout in self.tpdo_layouts.items()}

    @property
    def name(self) -> str:
        return self.cfg.name

    @property
    def node_id(self) -> int:
        return self.cfg.node_id

    @property
    def cyclic_feedback(self) -> list[TpdoFeedback]:
        return [self.feedback[p.number] for p in self.cfg.tpdos if p.synchronous]

    # -- configure-time SDO work (never from the cycle) --
    def _sdo_entry(self, index: int, subindex: int):
        entry = self.node.sdo.get_variable(index, subindex)
        if entry is None:
            raise DeviceConfigurationError(f"{self.name}: 0x{index:04X}:{subindex} is not in its EDS")
        return entry

    def _sdo_read(self, index: int, subindex: int = 0) -> int:
        try:
            return self._sdo_entry(index, subindex).raw
        except (canopen.SdoCommunicationError, canopen.SdoAbortedError) as exc:
            raise DeviceConfigurationError(f"{self.name} (node {self.node_id}): SDO read "
                                           f"0x{index:04X}:{subindex} failed: {exc}") from exc

    def _sdo_write(self, index: int, subindex: int, value: int) -> None:
        try:
            self._sdo_entry(index, subindex).raw = value
        except (canopen.SdoCommunicationError, canopen.SdoAbortedError) as exc:
            raise DeviceConfigurationError(f"{self.name} (node {self.node_id}): SDO write "
                                           f"0x{index:04X}:{subindex} = {value} failed: {exc}") from exc

    def wait_present(self) -> None:
        if not self.heartbeat.wait_first(self.bus_cfg.first_heartbeat_timeout):
            raise DeviceConfigurationError(
                f"{self.name} (node {self.node_id}): no heartbeat within "
                f"{self.bus_cfg.first_heartbeat_timeout:g} s (device missing or not powered)")

    def check_identity(self) -> tuple[int, int]:
        vendor = self._sdo_read(cia402.IDENTITY, cia402.IDENTITY_VENDOR_ID)
        product = self._sdo_read(cia402.IDENTITY, cia402.IDENTITY_PRODUCT_CODE)
        if (vendor, product) != (self.cfg.vendor_id, self.cfg.product_code):
            raise DeviceConfigurationError(
                f"{self.name} (node {self.node_id}): identity vendor 0x{vendor:08X} product 0x{product:08X}, "
                f"configured vendor 0x{self.cfg.vendor_id:08X} product 0x{self.cfg.product_code:08X}")
        return vendor, product

    def configure_communication(self) -> None:
        self._sdo_write(cia402.PRODUCER_HEARTBEAT_TIME, 0, round(self.bus_cfg.heartbeat_period * MILLI))
        self._sdo_write(cia402.COMMUNICATION_CYCLE_PERIOD, 0, round(self.bus_cfg.cycle_period * 1e6))
        maps = [(self.node.rpdo.map, p) for p in self.cfg.rpdos] + [(self.node.tpdo.map, p) for p in self.cfg.tpdos]
        configured = {(id(m), p.number) for m, p in maps}
        for pdo_maps, pdo in maps:
            self._write_pdo(pdo_maps[pdo.number], pdo)
        # Switch off every PDO the configuration does not use.
        for pdo_maps in (self.node.rpdo.map, self.node.tpdo.map):
            for number, pdo_map in pdo_maps.items():
                if (id(pdo_maps), number) not in configured:
                    cob = self._sdo_read(pdo_map.com_record.od.index, 1)
                    self._sdo_write(pdo_map.com_record.od.index, 1, cob | PDO_NOT_VALID)

    def _write_pdo(self, pdo_map, pdo: PdoConfig) -> None:
        """Write one PDO's communication and mapping parameters (CiA 301 7.5.2.35-38 procedure:
        invalidate, clear mapping, write entries, set count, validate)."""
        com, mapping = pdo_map.com_record.od.index, pdo_map.map_array.od.index
        self._sdo_write(com, 1, pdo.cob_id | PDO_NOT_VALID)
        self._sdo_write(com, 2, pdo.trans_type)
        self._sdo_write(mapping, 0, 0)
        for sub, entry in enumerate(pdo.entries, start=1):
            self._sdo_write(mapping, sub, mapping_value(entry))
        self._sdo_write(mapping, 0, len(pdo.entries))
        self._sdo_write(com, 1, pdo.cob_id)
        # Read back: the device must hold exactly this mapping.
        readback = [self._sdo_read(mapping, sub) for sub in range(1, len(pdo.entries) + 1)]
        if readback != [mapping_value(e) for e in pdo.entries]:
            raise DeviceConfigurationError(f"{self.name}: {pdo.direction}{pdo.number} mapping read back "
                                           f"{[hex(v) for v in readback]}")


class RemoteDrive(RemoteDevice):
    """One CiA 402 drive of the rig (VSM spindle or load-unit leg)."""

    node: BaseNode402

    def __init__(self, network: canopen.Network, cfg: DeviceConfig, bus_cfg: BusConfig,
                 clock: Callable[[], float] = time.monotonic):
        super().__init__(network, cfg, bus_cfg, BaseNode402(cfg.node_id, object_dictionary(cfg.eds, cfg.node_id)),
                         clock)
        self.position_scale = float(cfg.position_scale)
        self.force_scale = cfg.force_scale
        cyclic_rpdo = [p for p in cfg.rpdos if p.synchronous]
        cyclic_tpdo = [p for p in cfg.tpdos if p.synchronous]
        if len(cyclic_rpdo) != 1 or len(cyclic_tpdo) != 1:
            raise DeviceConfigurationError(f"{cfg.name}: a drive needs exactly one synchronous RPDO and TPDO")
        self.rpdo = self.rpdo_layouts[cyclic_rpdo[0].number]
        self.tpdo = self.feedback[cyclic_tpdo[0].number]
        for index in (cia402.CONTROLWORD, cia402.TARGET_POSITION):
            self.rpdo.position(index)
        for index in (cia402.STATUSWORD, cia402.POSITION_ACTUAL):
            self.tpdo.layout.position(index)
        self._rpdo_order = [o.index for o in self.rpdo.objects]
        self._sw_at = self.tpdo.layout.position(cia402.STATUSWORD)
        self._pos_at = self.tpdo.layout.position(cia402.POSITION_ACTUAL)
        self._torque_at = (self.tpdo.layout.position(cia402.TORQUE_ACTUAL)
                           if any(o.index == cia402.TORQUE_ACTUAL for o in self.tpdo.layout.objects) else None)
        self.mode_rpdo = next((self.rpdo_layouts[p.number] for p in cfg.rpdos
                               if p.event and p.maps(cia402.MODES_OF_OPERATION)), None)
        self.mode_feedback = next((self.feedback[p.number] for p in cfg.tpdos
                                   if p.event and p.maps(cia402.MODES_OF_OPERATION_DISPLAY)), None)
        self.supports_force = self.force_scale is not None and self._torque_at is not None and \
            any(o.index == cia402.TARGET_TORQUE for o in self.rpdo.objects)
        self.mode_of_operation = cfg.modes_of_operation  # confirmed at configure

    # -- configure-time --
    def configure(self, position_limits: tuple[float, float] | None = None) -> None:
        """Everything over SDO before the first enable: identity, heartbeat, PDOs, modes, limits."""
        self.check_identity()
        self.configure_communication()
        supported = self._sdo_read(cia402.SUPPORTED_DRIVE_MODES)
        wanted = [cia402.MODE_CSP] + ([cia402.MODE_CST] if self.supports_force else []) + \
            ([cia402.MODE_HOMING] if self.cfg.incremental else [])
        for mode in wanted:
            if not supported & cia402.SUPPORTED_MODE_BIT[mode]:
                raise DeviceConfigurationError(f"{self.name}: drive does not support mode {mode} "
                                               f"(0x6502 = 0x{supported:08X})")
        if self.force_scale is not None:
            self._sdo_write(cia402.MOTOR_RATED_TORQUE, 0, round(self.cfg.rated_force * MILLI))  # [mN]
        if position_limits is not None:
            # Defence in depth: the drive's own software limits at the driver's position limits.
            lo, hi = position_limits
            self._sdo_write(cia402.SOFTWARE_POSITION_LIMIT, 1, to_counts(lo, self.position_scale))
            self._sdo_write(cia402.SOFTWARE_POSITION_LIMIT, 2, to_counts(hi, self.position_scale))
        if self.cfg.incremental:
            self.configure_homing()
        self.set_mode_sdo(self.cfg.modes_of_operation)

    def configure_homing(self) -> None:
        """Homing parameters (CiA 402-2, config/can_bus.yaml homing): method 0x6098, home offset 0x607C
        = the switch's actuator coordinate in counts (so after homing the position actual value is the
        actuator coordinate q_a), speeds 0x6099 [counts/s] and acceleration 0x609A [counts/s^2]."""
        hm, scale = self.bus_cfg.homing, self.position_scale
        self._sdo_write(cia402.HOMING_METHOD, 0, hm.method)
        self._sdo_write(cia402.HOME_OFFSET, 0, to_counts(self.cfg.switch_position, scale))
        self._sdo_write(cia402.HOMING_SPEEDS, cia402.HOMING_SPEED_SWITCH, round(hm.speed_switch / scale))
        self._sdo_write(cia402.HOMING_SPEEDS, cia402.HOMING_SPEED_ZERO, round(hm.speed_zero / scale))
        self._sdo_write(cia402.HOMING_ACCELERATION, 0, round(hm.acceleration / scale))

    def set_mode_sdo(self, mode: int) -> None:
        """Set 0x6060 and check 0x6061 (canopen's op_mode setter swallows errors)."""
        self._sdo_write(cia402.MODES_OF_OPERATION, 0, mode)
        shown = self._sdo_read(cia402.MODES_OF_OPERATION_DISPLAY)
        if shown != mode:
            raise DeviceConfigurationError(f"{self.name}: mode of operation {mode} requested, drive shows {shown}")
        self.mode_of_operation = mode

    def read_statusword_sdo(self) -> int:
        return self._sdo_read(cia402.STATUSWORD)

    def read_position_sdo(self) -> float:
        return self._sdo_read(cia402.POSITION_ACTUAL) * self.position_scale

    # -- cyclic (cycle thread; no SDO) --
    def encode_rpdo(self, controlword: int, target_counts: int, torque_counts: int = 0) -> bytes:
        by_index = {cia402.CONTROLWORD: controlword, cia402.TARGET_POSITION: target_counts,
                    cia402.TARGET_TORQUE: torque_counts}
        return self.rpdo.encode([by_index[i] for i in self._rpdo_order])

    def encode_mode(self, mode: int) -> bytes:
        return self.mode_rpdo.encode([mode])

    def decode_feedback(self) -> tuple[int, float, float | None, float] | None:
        """(statusword, position [m], force [N] or None, monotonic stamp) of the last TPDO."""
        latest = self.tpdo.latest
        if latest is None:
            return None
        values, stamp = latest
        force = (None if self._torque_at is None or self.force_scale is None
                 else values[self._torque_at] * self.force_scale)
        return values[self._sw_at], values[self._pos_at] * self.position_scale, force, stamp

    @property
    def mode_display(self) -> int | None:
        if self.mode_feedback is None or self.mode_feedback.latest is None:
            return None
        return self.mode_feedback.latest[0][0]


@dataclass(frozen=True)
class ChannelSlot:
    channel: ChannelConfig
    feedback: TpdoFeedback
    position: int


class RemoteMeasuringModule(RemoteDevice):
    """The CiA 404-style measuring module: 5 leg force sensors and 2 angle sensors."""

    AI_INPUT_PV = 0x7130
    AI_DECIMAL_DIGITS_PV = 0x6132

    def __init__(self, network: canopen.Network, cfg: DeviceConfig, bus_cfg: BusConfig,
                 clock: Callable[[], float] = time.monotonic):
        super().__init__(network, cfg, bus_cfg,
                         canopen.RemoteNode(cfg.node_id, object_dictionary(cfg.eds, cfg.node_id)), clock)
        slots = []
        for ch in cfg.channels:
            for fb in self.feedback.values():
                try:
                    slots.append(ChannelSlot(ch, fb, fb.layout.position(self.AI_INPUT_PV, ch.subindex)))
                    break
                except KeyError:
                    continue
            else:
                raise DeviceConfigurationError(f"{cfg.name}: channel {ch.name} (0x7130:{ch.subindex}) is in no TPDO")
        self.slots = tuple(slots)

    def configure(self) -> None:
        self.check_identity()
        self.configure_communication()
        for ch in self.cfg.channels:
            digits = self._sdo_read(self.AI_DECIMAL_DIGITS_PV, ch.subindex)
            if digits != ch.decimal_digits:
                raise DeviceConfigurationError(
                    f"{self.name}: channel {ch.name} has {digits} decimal digits (0x6132:{ch.subindex}), "
                    f"configuration says {ch.decimal_digits}")

    def read_channels(self) -> dict[str, tuple[float, float]]:
        """name -> (SI value, monotonic stamp) of every channel with feedback."""
        out = {}
        for slot in self.slots:
            latest = slot.feedback.latest
            if latest is not None:
                out[slot.channel.name] = (latest[0][slot.position] * slot.channel.si_per_count, latest[1])
        return out


def emcy_frame(code: int, register: int, vendor: bytes = b"") -> bytes:
    """EMCY payload (CiA 301 7.2.7): error code, error register, 5 vendor bytes."""
    return struct.pack("<HB5s", code, register, vendor)
