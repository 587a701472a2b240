"""Frame-level PDO encoding: the bytes of one PDO from the mapped object values and back.

A `PdoLayout` is compiled once from a PDO's mapping (config/can_bus.yaml, checked against the
device's object dictionary from its EDS) into one `struct` format, so the cyclic path packs and
unpacks a whole frame in one call instead of going through canopen's per-variable accessors.
CANopen PDO data are little-endian and mapped in order without padding (CiA 301 7.4.7); only
byte-aligned 8/16/32-bit entries are supported. A classic CAN frame carries at most 8 bytes, which
the layout enforces (the virtual bus would accept longer frames).

The same layouts are used by the driver and by the simulated devices, so both ends agree by
construction; the frame-level tests check them against canopen's own PDO variable encoding.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Sequence

from canopen import objectdictionary
from canopen.objectdictionary import ObjectDictionary

from .config import CLASSIC_CAN_MAX_BITS, PdoConfig, PdoEntry
from .errors import CanBusError

_STRUCT_CODES = {
    (objectdictionary.INTEGER8, 8): "b",
    (objectdictionary.INTEGER16, 16): "h",
    (objectdictionary.INTEGER32, 32): "i",
    (objectdictionary.UNSIGNED8, 8): "B",
    (objectdictionary.UNSIGNED16, 16): "H",
    (objectdictionary.UNSIGNED32, 32): "I",
}


class PdoLayoutError(CanBusError, ValueError):
    """A PDO mapping that cannot be carried (unknown object, wrong size, too long, not mappable)."""


@dataclass(frozen=True)
class MappedObject:
    index: int
    subindex: int
    bits: int
    code: str          # struct code of the object's data type
    name: str


class PdoLayout:
    """Packs/unpacks the raw (device-unit) values of one PDO."""

    def __init__(self, cob_id: int, objects: Sequence[MappedObject]):
        self.cob_id = cob_id
        self.objects = tuple(objects)
        bits = sum(o.bits for o in self.objects)
        if bits > CLASSIC_CAN_MAX_BITS:
            raise PdoLayoutError(f"PDO 0x{cob_id:X}: {bits} bits mapped, a classic CAN frame carries "
                                 f"at most {CLASSIC_CAN_MAX_BITS}")
        self._struct = struct.Struct("<" + "".join(o.code for o in self.objects))
        self.dlc = self._struct.size
        self._position = {(o.index, o.subindex): i for i, o in enumerate(self.objects)}

    @classmethod
    def from_config(cls, pdo: PdoConfig, od: ObjectDictionary) -> "PdoLayout":
        """Compile `pdo` against the device's object dictionary."""
        return layout_from_entries(pdo.cob_id, pdo.entries, od)

    def position(self, index: int, subindex: int = 0) -> int:
        """Position of object index:subindex in the value tuple."""
        try:
            return self._position[(index, subindex)]
        except KeyError:
            raise KeyError(f"0x{index:04X}:{subindex} is not mapped in PDO 0x{self.cob_id:X}") from None

    def encode(self, values: Sequence[int]) -> bytes:
        """Raw integer values in mapping order -> frame data. Raises struct.error when a value does not
        fit its data type (never wraps around)."""
        return self._struct.pack(*values)

    def decode(self, data: bytes | bytearray) -> tuple[int, ...]:
        """Frame data -> raw integer values in mapping order; a frame of the wrong length is an error."""
        if len(data) != self.dlc:
            raise PdoLayoutError(f"PDO 0x{self.cob_id:X}: {len(data)} bytes received, mapping has {self.dlc}")
        return self._struct.unpack(data)


def layout_from_entries(cob_id: int, entries: Sequence[PdoEntry], od: ObjectDictionary) -> PdoLayout:
    """Compile a mapping (e.g. the one a device holds in its 0x16xx/0x1Axx objects)."""
    return PdoLayout(cob_id, [_mapped_object(e, od, cob_id) for e in entries])


def _mapped_object(entry: PdoEntry, od: ObjectDictionary, cob_id: int) -> MappedObject:
    try:
        obj = od[entry.index]
        if not isinstance(obj, objectdictionary.ODVariable):
            obj = obj[entry.subindex]
    except KeyError:
        raise PdoLayoutError(f"PDO 0x{cob_id:X}: object 0x{entry.index:04X}:{entry.subindex} "
                             f"not in the object dictionary") from None
    if not obj.pdo_mappable:
        raise PdoLayoutError(f"PDO 0x{cob_id:X}: {obj.name} (0x{entry.index:04X}:{entry.subindex}) "
                             f"is not PDO-mappable")
    code = _STRUCT_CODES.get((obj.data_type, entry.bits))
    if code is None or len(obj) != entry.bits:
        raise PdoLayoutError(f"PDO 0x{cob_id:X}: {obj.name} is {len(obj)} bits of type "
                             f"0x{obj.data_type:X}, mapping says {entry.bits}")
    return MappedObject(entry.index, entry.subindex, entry.bits, code, obj.name)


def mapping_value(entry: PdoEntry) -> int:
    """The UNSIGNED32 mapping parameter (0x16xx/0x1Axx sub n) of one entry: index<<16 | sub<<8 | bits."""
    return (entry.index << 16) | (entry.subindex << 8) | entry.bits


def entry_from_mapping_value(value: int) -> PdoEntry:
    """Inverse of mapping_value."""
    return PdoEntry(index=(value >> 16) & 0xFFFF, subindex=(value >> 8) & 0xFF, bits=value & 0xFF)
