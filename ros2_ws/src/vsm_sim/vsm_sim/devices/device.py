"""The part every simulated CANopen device shares: a canopen LocalNode plus the PDO handling that
LocalNode lacks, driven by the node's own object dictionary.

canopen's LocalNode only serves SDO and NMT; it has no PDO or SYNC handling and no NMT gating, so
SimDevice reads the PDO configuration the driver wrote over SDO when the node enters OPERATIONAL,
hands received RPDO values to the device (synchronous ones are applied at the next SYNC by the
device, CiA 301 7.2.2.2), transmits the synchronous TPDOs on SYNC, and handles PDOs only in
OPERATIONAL.
"""
from __future__ import annotations

import logging
from typing import Callable

import canopen

from vsm_control.canbus.config import DeviceConfig, PdoEntry, object_dictionary
from vsm_control.canbus.pdo import PdoLayout, entry_from_mapping_value, layout_from_entries

from .network import SimNetwork

logger = logging.getLogger(__name__)

PDO_NOT_VALID = 1 << 31
COB_ID_MASK = 0x7FF
NMT_OPERATIONAL = "OPERATIONAL"
NMT_RESET_NODE = 0x81
NMT_RESET_COMMUNICATION = 0x82
NMT_ENTER_PRE_OPERATIONAL = 0x80


class SimDevice:
    """A LocalNode plus PDO handling driven by the node's own object dictionary."""

    def __init__(self, network: SimNetwork, cfg: DeviceConfig):
        self.cfg = cfg
        self.name: str = cfg.name
        self.node_id: int = cfg.node_id
        self.network = network
        self.node = canopen.LocalNode(cfg.node_id, object_dictionary(cfg.eds, cfg.node_id))
        network.add_node(self.node)
        network.subscribe(0, self._on_nmt)
        self.rpdos: list[tuple[PdoLayout, int]] = []     # (layout, transmission type)
        self.tpdos: list[tuple[PdoLayout, int]] = []
        self._subscribed: list[tuple[int, Callable]] = []
        self._sync_count = 0
        self.silent = False             # set by fault injection: transmits nothing (device cut off)
        self.node.add_read_callback(self._on_sdo_read)
        self.node.add_write_callback(self._on_sdo_write)

    @property
    def operational(self) -> bool:
        return self.node.nmt.state == NMT_OPERATIONAL

    def boot(self) -> None:
        """Power-on: boot-up message, PRE-OPERATIONAL, heartbeat from 0x1017 (CiA 301 7.3.2)."""
        self.reset_application()
        self.node.nmt.send_command(NMT_RESET_NODE)              # INITIALISING + boot-up frame
        self.node.nmt.send_command(NMT_ENTER_PRE_OPERATIONAL)   # starts the heartbeat producer

    def reset_application(self) -> None:
        """Overridden by devices with application state."""

    def od_raw(self, index: int, subindex: int = 0) -> int:
        """Stored raw value of an object (what the driver wrote over SDO, else the EDS value)."""
        var = self.node.object_dictionary.get_variable(index, subindex)
        data = self.node.data_store.get(index, {}).get(subindex)
        if data is not None:
            return var.decode_raw(data)
        return var.value if var.value is not None else var.default

    # -- NMT --
    def _on_nmt(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) < 2 or data[1] not in (0, self.node_id):
            return
        command = data[0]
        if command in (NMT_RESET_NODE, NMT_RESET_COMMUNICATION):
            # LocalNode only changes its state variable; a real node reboots and sends boot-up.
            if command == NMT_RESET_NODE:
                self.reset_application()
            self.node.nmt.send_command(NMT_RESET_NODE)
            self.node.nmt.send_command(NMT_ENTER_PRE_OPERATIONAL)
            self._unsubscribe_pdos()
        elif self.operational:
            self._load_pdo_configuration()
        else:
            self._unsubscribe_pdos()

    # -- PDO configuration from the object dictionary (as the driver wrote it over SDO) --
    def _read_pdo(self, com_index: int, map_index: int) -> tuple[PdoLayout, int] | None:
        cob = self.od_raw(com_index, 1)
        if cob & PDO_NOT_VALID:
            return None
        trans_type = self.od_raw(com_index, 2)
        count = self.od_raw(map_index, 0)
        entries: list[PdoEntry] = [entry_from_mapping_value(self.od_raw(map_index, sub))
                                   for sub in range(1, count + 1)]
        return layout_from_entries(cob & COB_ID_MASK, entries, self.node.object_dictionary), trans_type

    def _load_pdo_configuration(self) -> None:
        self._unsubscribe_pdos()
        od = self.node.object_dictionary
        self.rpdos = [p for n in range(4) if 0x1400 + n in od
                      for p in [self._read_pdo(0x1400 + n, 0x1600 + n)] if p is not None]
        self.tpdos = [p for n in range(4) if 0x1800 + n in od
                      for p in [self._read_pdo(0x1800 + n, 0x1A00 + n)] if p is not None]
        for layout, trans_type in self.rpdos:
            handler = self._make_rpdo_handler(layout, synchronous=trans_type <= 240)
            self.network.subscribe(layout.cob_id, handler)
            self._subscribed.append((layout.cob_id, handler))

    def _unsubscribe_pdos(self) -> None:
        for cob_id, handler in self._subscribed:
            try:
                self.network.unsubscribe(cob_id, handler)
            except (KeyError, ValueError):
                pass
        self._subscribed = []
        self.rpdos, self.tpdos = [], []

    def _make_rpdo_handler(self, layout: PdoLayout, synchronous: bool):
        indices = [(o.index, o.subindex) for o in layout.objects]

        def on_rpdo(can_id: int, data: bytearray, timestamp: float) -> None:
            if not self.operational:
                return
            try:
                values = layout.decode(data)
            except Exception:
                logger.warning("%s: malformed RPDO 0x%X (%d bytes)", self.name, can_id, len(data))
                return
            self.on_rpdo(dict(zip(indices, values)), synchronous)

        return on_rpdo

    def on_rpdo(self, values: dict[tuple[int, int], int], synchronous: bool) -> None:
        """Received RPDO values keyed by (index, subindex)."""

    # -- SYNC --
    def transmit_sync_tpdos(self) -> None:
        if not self.operational or self.silent:
            return
        self._sync_count += 1
        for layout, trans_type in self.tpdos:
            if trans_type <= 240 and self._sync_count % trans_type == 0:
                self.send_tpdo(layout)

    def send_tpdo(self, layout: PdoLayout) -> None:
        values = [self.object_value(o.index, o.subindex) for o in layout.objects]
        self.send(layout.cob_id, layout.encode(values))

    def send(self, cob_id: int, data: bytes) -> None:
        if self.silent:
            return
        try:
            self.network.send_message(cob_id, data)
        except Exception as exc:
            logger.debug("%s: frame 0x%X not sent: %s", self.name, cob_id, exc)

    def object_value(self, index: int, subindex: int) -> int:
        """Process value of a mapped object: the device's dynamic value, else the stored one."""
        value = self.dynamic_value(index, subindex)
        return self.od_raw(index, subindex) if value is None else value

    # -- SDO hooks --
    def dynamic_value(self, index: int, subindex: int) -> int | None:
        """Value of an object computed by the device (None: use the stored value)."""
        return None

    def _on_sdo_read(self, index: int, subindex: int, od) -> int | None:
        return self.dynamic_value(index, subindex)

    def _on_sdo_write(self, index: int, subindex: int, od, data: bytes) -> None:
        """Overridden by devices that react to SDO writes."""


