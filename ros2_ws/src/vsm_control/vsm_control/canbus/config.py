"""Loading and validating the rig's CANopen bus configuration (config/can_bus.yaml).

Everything the driver and the simulated devices need to agree on lives in that file: bitrate,
SYNC period, node IDs, PDO mappings, SI <-> device scaling, heartbeat timing. This module turns it
into frozen dataclasses and rejects inconsistent files with a clear error (duplicate node IDs or
COB-IDs, PDOs longer than the 8 bytes of a classic CAN frame, missing EDS files, ...).

Units: seconds, bit/s, and SI per device count for the scaling entries.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import canopen
import yaml
from canopen.objectdictionary import ObjectDictionary

from vsm_control.config import ConfigError, config_path, integer, require, section_integer, section_number

from . import cia402
from .errors import CanBusError

_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

#: Roles a device can have on the rig bus.
ROLE_VSM_DRIVE = "vsm_drive"
ROLE_LOAD_DRIVE = "load_drive"
ROLE_MEASURING_MODULE = "measuring_module"
ROLES = (ROLE_VSM_DRIVE, ROLE_LOAD_DRIVE, ROLE_MEASURING_MODULE)

#: Sensor channel quantities of the measuring module.
QUANTITIES = ("vsm_leg_force", "load_leg_force", "pitch", "roll")

#: How a drive knows its position after power-up (can_bus.yaml homing.position_sensing).
INCREMENTAL = "incremental"      # counts from wherever it stands at power-up: homed before it is enabled
ABSOLUTE = "absolute"            # reports the actuator coordinate from power-up: never homed
POSITION_SENSING = (INCREMENTAL, ABSOLUTE)

#: A classic CAN frame carries at most 8 data bytes (64 bits of PDO mapping).
CLASSIC_CAN_MAX_BITS = 64
#: Standard 11-bit identifiers.
MAX_STANDARD_COB_ID = 0x7FF

CONFIG_FILE = "can_bus.yaml"


class BusConfigError(CanBusError, ValueError):
    """The bus configuration file is inconsistent or incomplete."""


@dataclass(frozen=True)
class PdoEntry:
    index: int
    subindex: int
    bits: int


@dataclass(frozen=True)
class PdoConfig:
    """One PDO as the driver configures it into the device (0x14xx/0x16xx or 0x18xx/0x1Axx)."""

    direction: str            # "rpdo" (driver -> device) or "tpdo" (device -> driver)
    number: int               # 1..4 (predefined connection set)
    cob_id: int
    trans_type: int           # 1..240 synchronous (every n-th SYNC), 254/255 event-driven
    entries: tuple[PdoEntry, ...]
    event: bool = False       # event-driven PDO, sent only on change

    @property
    def bits(self) -> int:
        return sum(e.bits for e in self.entries)

    @property
    def dlc(self) -> int:
        return (self.bits + 7) // 8

    @property
    def synchronous(self) -> bool:
        return 1 <= self.trans_type <= 240

    def maps(self, index: int, subindex: int = 0) -> bool:
        return any(e.index == index and e.subindex == subindex for e in self.entries)


@dataclass(frozen=True)
class ChannelConfig:
    """One analogue input of the measuring module (CiA 404 0x7130 sub `subindex`)."""

    subindex: int
    name: str
    quantity: str
    decimal_digits: int
    leg: int | None = None

    @property
    def si_per_count(self) -> float:
        return 10.0 ** (-self.decimal_digits)


@dataclass(frozen=True)
class HomingConfig:
    """The global `homing:` section: CiA 402 homing (mode 6) of the incremental drives, a step of the
    driver before enable (vsm_control.driver.homing). SI units; the driver converts to counts."""

    position_sensing: str       # the drives' default: incremental | absolute (a device may override it)
    method: int                 # 0x6098, one of cia402.HOMING_METHODS
    speed_switch: float         # [m/s] 0x6099:1 search for the home switch
    speed_zero: float           # [m/s] 0x6099:2 back to the switch edge
    acceleration: float         # [m/s^2] 0x609A
    search_distance: float      # [m] the driver aborts a drive's homing beyond this travel
    timeout: float              # [s] per drive
    on_activate: bool           # activate homes the incremental drives that are not homed


@dataclass(frozen=True)
class DeviceConfig:
    name: str
    role: str
    node_id: int
    eds: Path
    pdo_profile: str
    rpdos: tuple[PdoConfig, ...]
    tpdos: tuple[PdoConfig, ...]
    vendor_id: int
    product_code: int
    modes_of_operation: int | None = None
    leg: int | None = None
    position_scale: float | None = None     # [m/count]
    rated_force: float | None = None        # [N], 1000 per mille of the torque objects
    channels: tuple[ChannelConfig, ...] = ()
    position_sensing: str = ABSOLUTE        # drives: incremental | absolute (homing.position_sensing)
    switch_position: float | None = None    # [m] actuator coordinate of the home switch edge (incremental drives)

    @property
    def incremental(self) -> bool:
        """True for a drive that must be homed before it is enabled."""
        return self.is_drive and self.position_sensing == INCREMENTAL

    @property
    def is_drive(self) -> bool:
        return self.role in (ROLE_VSM_DRIVE, ROLE_LOAD_DRIVE)

    @property
    def force_scale(self) -> float | None:
        """[N/count] of the torque objects 0x6071/0x6077 (per mille of the rated force)."""
        return None if self.rated_force is None else self.rated_force / 1000.0

    def pdo(self, direction: str, number: int) -> PdoConfig:
        for p in self.rpdos if direction == "rpdo" else self.tpdos:
            if p.number == number:
                return p
        raise KeyError(f"{self.name}: no {direction} {number}")


@dataclass(frozen=True)
class BusConfig:
    interface: str
    channel: str
    bitrate: int
    cycle_period: float
    sync_cob_id: int
    max_load_fraction: float
    heartbeat_period: float
    heartbeat_timeout: float
    first_heartbeat_timeout: float
    sdo_timeout: float
    feedback_missed_cycles: int
    stall_grace: float
    state_change_timeout: float
    quick_stop_hold: float
    wake_margin_min: float
    wake_margin_max: float
    wake_margin_quantile: float
    wake_margin_guard: float
    wake_margin_window: int
    wake_margin_update_every: int
    wake_hold: float
    wake_max_spin_share: float
    spin_switch_interval: float
    timer_slack_ns: int
    sched_fifo_priority: int
    cpu_affinity: tuple[int, ...]            # CPUs of the cycle thread; empty: leave as inherited
    gil_switch_interval: float
    gc_freeze: bool
    complete_window: int
    error_frames_fault: int
    error_window: float
    devices: tuple[DeviceConfig, ...]
    homing: HomingConfig
    source: Path | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)
    mlockall: bool = False                   # cycle.mlockall (vsm_control.driver.realtime)

    # ---- lookups --------------------------------------------------------------------------
    def by_role(self, role: str) -> tuple[DeviceConfig, ...]:
        found = [d for d in self.devices if d.role == role]
        return tuple(sorted(found, key=lambda d: (d.leg if d.leg is not None else 0, d.node_id)))

    @property
    def vsm_drives(self) -> tuple[DeviceConfig, ...]:
        return self.by_role(ROLE_VSM_DRIVE)

    @property
    def load_drives(self) -> tuple[DeviceConfig, ...]:
        return self.by_role(ROLE_LOAD_DRIVE)

    @property
    def drives(self) -> tuple[DeviceConfig, ...]:
        """The 3 VSM drives, then the 2 load-unit drives (the order of RigState.drives)."""
        return self.vsm_drives + self.load_drives

    @property
    def measuring_module(self) -> DeviceConfig:
        modules = self.by_role(ROLE_MEASURING_MODULE)
        if len(modules) != 1:
            raise BusConfigError(f"expected exactly one measuring module, found {len(modules)}")
        return modules[0]

    def device(self, name: str) -> DeviceConfig:
        for d in self.devices:
            if d.name == name:
                return d
        raise KeyError(name)

    def with_overrides(self, **changes: Any) -> "BusConfig":
        """A copy with some top-level fields replaced (e.g. interface/channel/bitrate parameters),
        validated again."""
        from dataclasses import replace

        cfg = replace(self, **changes)
        _validate_bus(cfg)
        return cfg


def default_config_path() -> Path:
    """config/can_bus.yaml as resolved by vsm_control.config."""
    return Path(config_path(CONFIG_FILE))


def load_bus_config(path: str | Path | None = None) -> BusConfig:
    """Read and validate config/can_bus.yaml (or `path`). EDS paths are relative to the file."""
    path = Path(path) if path is not None else default_config_path()
    try:
        raw = yaml.load(path.read_text(), Loader=_YAML_LOADER)
    except OSError as exc:
        raise BusConfigError(f"cannot read bus configuration {path}: {exc}") from exc
    if not isinstance(raw, dict):
        raise BusConfigError(f"{path}: top level must be a mapping")
    return parse_bus_config(raw, base_dir=path.parent, source=path)


@functools.lru_cache(maxsize=None)
def object_dictionary(eds: Path, node_id: int) -> ObjectDictionary:
    """The object dictionary of `eds` for `node_id` ($NODEID resolved), parsed once per process.
    canopen's nodes only read their object dictionary (values live in the node or the device),
    so one instance serves every node object with this EDS and id."""
    return canopen.import_od(str(eds), node_id)


def _parse_pdos(raw_list: Any, direction: str, node_id: int, where: str) -> tuple[PdoConfig, ...]:
    pdos = []
    for i, raw in enumerate(raw_list or []):
        w = f"{where}.{direction}[{i}]"
        number = integer(require(raw, "number", w), f"{w}.number")
        if not 1 <= number <= 4:
            raise BusConfigError(f"{w}: PDO number must be 1..4, got {number}")
        entries = []
        for e in require(raw, "map", w):
            if not isinstance(e, (list, tuple)) or len(e) != 3:
                raise BusConfigError(f"{w}: map entries are [index, subindex, bits], got {e!r}")
            index, subindex, bits = (integer(x, f"{w}.map") for x in e)
            if bits not in (8, 16, 32):
                raise BusConfigError(f"{w}: only byte-aligned 8/16/32-bit entries are supported, got {bits}")
            entries.append(PdoEntry(index, subindex, bits))
        trans_type = section_integer(raw, "trans_type", w)
        if not (1 <= trans_type <= 240 or trans_type in (254, 255)):
            raise BusConfigError(f"{w}: transmission type {trans_type} not supported (1..240, 254, 255)")
        pdo = PdoConfig(direction=direction, number=number,
                        cob_id=section_integer(raw, "cob_base", w) + node_id,
                        trans_type=trans_type, entries=tuple(entries),
                        event=bool(raw.get("event", False)))
        if pdo.bits > CLASSIC_CAN_MAX_BITS:
            raise BusConfigError(f"{w}: {pdo.bits} bits mapped, a classic CAN PDO carries at most "
                                 f"{CLASSIC_CAN_MAX_BITS}")
        if pdo.event == pdo.synchronous:
            raise BusConfigError(f"{w}: event: true needs trans_type 254/255 and vice versa")
        pdos.append(pdo)
    numbers = [p.number for p in pdos]
    if len(set(numbers)) != len(numbers):
        raise BusConfigError(f"{where}: duplicate {direction} numbers {numbers}")
    return tuple(pdos)


def _optional_int(mapping: Mapping[str, Any], key: str, where: str) -> int | None:
    return None if mapping.get(key) is None else integer(mapping[key], f"{where}.{key}")


def _optional_positive(mapping: Mapping[str, Any], key: str, where: str) -> float | None:
    return None if mapping.get(key) is None else section_number(mapping, key, where, positive=True)


def _position_sensing(value: Any, where: str) -> str:
    if value not in POSITION_SENSING:
        raise BusConfigError(f"{where}: position_sensing must be one of {POSITION_SENSING}, got {value!r}")
    return str(value)


def _parse_homing(raw: Mapping[str, Any]) -> HomingConfig:
    hm = require(raw, "homing", "can_bus")
    method = section_integer(hm, "method", "homing")
    if method not in cia402.HOMING_METHODS:
        raise BusConfigError(f"homing.method: {method} not supported (one of {cia402.HOMING_METHODS}: "
                             "home switch without index pulse, CiA 402-2)")
    on_activate = hm.get("on_activate", True)
    if not isinstance(on_activate, bool):
        raise BusConfigError(f"homing.on_activate: must be true or false, got {on_activate!r}")
    return HomingConfig(
        position_sensing=_position_sensing(require(hm, "position_sensing", "homing"), "homing"),
        method=method,
        speed_switch=section_number(hm, "speed_switch", "homing", positive=True),
        speed_zero=section_number(hm, "speed_zero", "homing", positive=True),
        acceleration=section_number(hm, "acceleration", "homing", positive=True),
        search_distance=section_number(hm, "search_distance", "homing", positive=True),
        timeout=section_number(hm, "timeout", "homing", positive=True),
        on_activate=on_activate)


def _parse_device(d: Mapping[str, Any], i: int, profiles: Any, base_dir: Path,
                  homing: HomingConfig) -> DeviceConfig:
    name = str(require(d, "name", f"devices[{i}]"))
    where = f"device {name}"
    role = str(require(d, "role", where))
    if role not in ROLES:
        raise BusConfigError(f"{where}: unknown role {role!r} (one of {ROLES})")
    node_id = section_integer(d, "node_id", where)
    if not 1 <= node_id <= 127:
        raise BusConfigError(f"{where}: node id must be 1..127, got {node_id}")
    eds = (base_dir / str(require(d, "eds", where))).resolve()
    if not eds.is_file():
        raise BusConfigError(f"{where}: EDS file {eds} not found")
    profile_name = str(require(d, "pdo", where))
    profile = profiles.get(profile_name) if isinstance(profiles, Mapping) else None
    if profile is None:
        raise BusConfigError(f"{where}: unknown pdo profile {profile_name!r}")
    identity = require(d, "identity", where)
    scaling = d.get("scaling", {}) or {}
    channels = tuple(
        ChannelConfig(subindex=section_integer(c, "subindex", where), name=str(require(c, "name", where)),
                      quantity=str(require(c, "quantity", where)),
                      decimal_digits=section_integer(c, "decimal_digits", where), leg=_optional_int(c, "leg", where))
        for c in d.get("channels", []) or [])
    for c in channels:
        if c.quantity not in QUANTITIES:
            raise BusConfigError(f"{where}: channel {c.name}: unknown quantity {c.quantity!r}")
    dev_homing = d.get("homing") or {}
    if not isinstance(dev_homing, Mapping):
        raise BusConfigError(f"{where}.homing: must be a mapping")
    sensing = _position_sensing(dev_homing.get("position_sensing", homing.position_sensing), f"{where}.homing")
    switch = dev_homing.get("switch_position")
    return DeviceConfig(
        name=name, role=role, node_id=node_id, eds=eds, pdo_profile=profile_name,
        rpdos=_parse_pdos(profile.get("rpdo"), "rpdo", node_id, where),
        tpdos=_parse_pdos(profile.get("tpdo"), "tpdo", node_id, where),
        vendor_id=section_integer(identity, "vendor_id", where),
        product_code=section_integer(identity, "product_code", where),
        modes_of_operation=_optional_int(profile, "modes_of_operation", where),
        leg=_optional_int(d, "leg", where),
        position_scale=_optional_positive(scaling, "position", f"{where}.scaling"),
        rated_force=_optional_positive(scaling, "rated_force", f"{where}.scaling"),
        channels=channels,
        position_sensing=sensing,
        switch_position=None if switch is None else section_number(dev_homing, "switch_position", f"{where}.homing",
                                                                   positive=True),
    )


def parse_bus_config(raw: Mapping[str, Any], base_dir: Path, source: Path | None = None) -> BusConfig:
    """Build a BusConfig from the parsed YAML mapping (see config/can_bus.yaml for the schema).
    Raises BusConfigError naming the field."""
    try:
        cfg = _parse_bus_config(raw, base_dir, source)
    except ConfigError as exc:          # a field validator of vsm_control.config
        raise BusConfigError(str(exc)) from None
    _validate_bus(cfg)
    return cfg


def _parse_bus_config(raw: Mapping[str, Any], base_dir: Path, source: Path | None) -> BusConfig:
    bus = require(raw, "bus", "can_bus")
    hb = require(raw, "heartbeat", "can_bus")
    sdo = require(raw, "sdo", "can_bus")
    cyc = require(raw, "cycle", "can_bus")
    wake = require(cyc, "wake", "cycle")
    profiles = require(raw, "pdo_profiles", "can_bus")
    homing = _parse_homing(raw)
    devices = tuple(_parse_device(d, i, profiles, base_dir, homing)
                    for i, d in enumerate(require(raw, "devices", "can_bus")))

    def positive(section, key, where):
        return section_number(section, key, where, positive=True)

    def count(section, key, where):
        return section_integer(section, key, where, lo=1)

    def _flag(section, key, where):
        value = section.get(key, False)
        if not isinstance(value, bool):
            raise BusConfigError(f"{where}.{key} must be true or false, got {value!r}")
        return value

    return BusConfig(
        interface=str(require(bus, "interface", "bus")),
        channel=str(require(bus, "channel", "bus")),
        bitrate=count(bus, "bitrate", "bus"),
        cycle_period=positive(bus, "cycle_period", "bus"),
        sync_cob_id=section_integer(bus, "sync_cob_id", "bus"),
        max_load_fraction=positive(bus, "max_load_fraction", "bus"),
        heartbeat_period=positive(hb, "producer_period", "heartbeat"),
        heartbeat_timeout=positive(hb, "consumer_timeout", "heartbeat"),
        first_heartbeat_timeout=positive(hb, "first_heartbeat_timeout", "heartbeat"),
        sdo_timeout=positive(sdo, "response_timeout", "sdo"),
        feedback_missed_cycles=count(cyc, "feedback_missed_cycles", "cycle"),
        stall_grace=positive(cyc, "stall_grace", "cycle"),
        state_change_timeout=positive(cyc, "state_change_timeout", "cycle"),
        quick_stop_hold=positive(cyc, "quick_stop_hold", "cycle"),
        wake_margin_min=section_number(wake, "margin_min", "cycle.wake"),
        wake_margin_max=section_number(wake, "margin_max", "cycle.wake"),
        wake_margin_quantile=section_number(wake, "quantile", "cycle.wake"),
        wake_margin_guard=section_number(wake, "guard", "cycle.wake"),
        wake_margin_window=count(wake, "window", "cycle.wake"),
        wake_margin_update_every=count(wake, "update_every", "cycle.wake"),
        wake_hold=section_number(wake, "hold", "cycle.wake"),
        wake_max_spin_share=section_number(wake, "max_spin_share", "cycle.wake"),
        spin_switch_interval=positive(wake, "spin_switch_interval", "cycle.wake"),
        timer_slack_ns=section_integer(cyc, "timer_slack_ns", "cycle", lo=0),
        sched_fifo_priority=section_integer(cyc, "sched_fifo_priority", "cycle", lo=0, hi=99),
        cpu_affinity=tuple(integer(c, "cycle.cpu_affinity", lo=0) for c in cyc.get("cpu_affinity") or ()),
        gil_switch_interval=positive(cyc, "gil_switch_interval", "cycle"),
        gc_freeze=bool(cyc.get("gc_freeze", False)),
        mlockall=_flag(cyc, "mlockall", "cycle"),
        complete_window=count(cyc, "complete_window", "cycle"),
        error_frames_fault=count(cyc, "error_frames_fault", "cycle"),
        error_window=positive(cyc, "error_window", "cycle"),
        devices=devices,
        homing=homing,
        source=source,
    )


def _validate_bus(cfg: BusConfig) -> None:
    ids = [d.node_id for d in cfg.devices]
    if len(set(ids)) != len(ids):
        raise BusConfigError(f"duplicate node ids {sorted(ids)}")
    names = [d.name for d in cfg.devices]
    if len(set(names)) != len(names):
        raise BusConfigError(f"duplicate device names {names}")
    cob_ids = {cfg.sync_cob_id: "SYNC"}
    for d in cfg.devices:
        services = [(0x80 + d.node_id, "EMCY"), (0x580 + d.node_id, "SDO tx"), (0x600 + d.node_id, "SDO rx"),
                    (0x700 + d.node_id, "heartbeat")]
        services += [(p.cob_id, f"{p.direction}{p.number}") for p in d.rpdos + d.tpdos]
        for cob, what in services:
            if not 0 < cob <= MAX_STANDARD_COB_ID:
                raise BusConfigError(f"{d.name}: COB-ID 0x{cob:X} ({what}) outside the 11-bit range")
            if cob in cob_ids:
                raise BusConfigError(f"{d.name}: COB-ID 0x{cob:X} ({what}) already used by {cob_ids[cob]}")
            cob_ids[cob] = f"{d.name} {what}"
        if d.is_drive:
            if d.position_scale is None:
                raise BusConfigError(f"{d.name}: drives need scaling.position [m/count]")
            if d.modes_of_operation is None:
                raise BusConfigError(f"{d.name}: drive profile needs modes_of_operation")
        if d.incremental and d.switch_position is None:
            raise BusConfigError(f"{d.name}: an incremental drive needs homing.switch_position [m] (its home switch)")
        if d.role == ROLE_LOAD_DRIVE and d.rated_force is None:
            raise BusConfigError(f"{d.name}: load drives need scaling.rated_force [N]")
        if d.role == ROLE_MEASURING_MODULE:
            subs = [c.subindex for c in d.channels]
            if len(set(subs)) != len(subs) or not subs:
                raise BusConfigError(f"{d.name}: channel subindices must be unique and non-empty")
    if len(cfg.vsm_drives) != 3:
        raise BusConfigError(f"the rig has 3 VSM drives, configuration lists {len(cfg.vsm_drives)}")
    if sorted(d.leg for d in cfg.vsm_drives) != [0, 1, 2]:
        raise BusConfigError("VSM drives must cover legs 0, 1, 2")
    if len(cfg.load_drives) not in (0, 2):
        raise BusConfigError(f"the load unit has 2 drives (or none configured), got {len(cfg.load_drives)}")
    if cfg.load_drives and sorted(d.leg for d in cfg.load_drives) != [0, 1]:
        raise BusConfigError("load drives must cover legs 0, 1")
    module = cfg.measuring_module
    quantities = [c.quantity for c in module.channels]
    for q, n in (("vsm_leg_force", 3), ("pitch", 1), ("roll", 1)):
        if quantities.count(q) != n:
            raise BusConfigError(f"{module.name}: expected {n} channel(s) of {q}, found {quantities.count(q)}")
    if cfg.heartbeat_timeout <= cfg.heartbeat_period:
        raise BusConfigError("heartbeat.consumer_timeout must exceed the producer period")
    if not 0.0 <= cfg.wake_margin_min <= cfg.wake_margin_max:
        raise BusConfigError("cycle.wake: need 0 <= margin_min <= margin_max")
    if not 0.0 < cfg.wake_max_spin_share < 1.0:
        raise BusConfigError("cycle.wake: max_spin_share must be in (0, 1)")
    if not 0.0 < cfg.wake_margin_quantile <= 1.0 or cfg.wake_margin_guard < 0.0:
        raise BusConfigError("cycle.wake: quantile must be in (0, 1] and guard >= 0")
    if not 0.0 <= cfg.wake_hold <= cfg.wake_margin_max:
        raise BusConfigError("cycle.wake: need 0 <= hold <= margin_max")
