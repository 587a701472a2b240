"""Frame-level PDO encoding and SI <-> count scaling, checked against canopen's own PDO variable
encoding and against hand-computed bytes (little-endian, CiA 301)."""
from __future__ import annotations

import math
import struct

import canopen
import pytest

from vsm_control.canbus import cia402
from vsm_control.canbus.config import PdoEntry, load_bus_config
from vsm_control.canbus.pdo import (PdoLayout, PdoLayoutError, entry_from_mapping_value, layout_from_entries,
                                    mapping_value)
from vsm_control.canbus.scaling import INT16_RANGE, ScalingError, from_counts, sensor_counts_saturated, to_counts


@pytest.fixture(scope="module")
def cfg():
    return load_bus_config()


def _canopen_encoding(device, pdo, values):
    """Bytes canopen's PdoMap produces for the same mapping and values."""
    node = canopen.LocalNode(device.node_id, str(device.eds))
    pdo_map = (node.rpdo if pdo.direction == "rpdo" else node.tpdo).map[pdo.number]
    pdo_map.clear()
    for e in pdo.entries:
        pdo_map.add_variable(e.index, e.subindex, e.bits)
    for var, value in zip(pdo_map.map, values):
        var.raw = value
    return bytes(pdo_map.data)


def test_vsm_drive_rpdo_bytes(cfg):
    dev = cfg.device("vsm_leg_1")
    layout = PdoLayout.from_config(dev.rpdos[0], canopen.import_od(str(dev.eds), dev.node_id))
    # controlword ENABLE OPERATION, target position 0.300 m at 1 um/count = 300000 = 0x000493E0
    data = layout.encode([cia402.CW_ENABLE_OPERATION, to_counts(0.300, dev.position_scale)])
    assert data == bytes([0x0F, 0x00, 0xE0, 0x93, 0x04, 0x00])
    assert layout.cob_id == 0x201 and layout.dlc == 6
    assert layout.decode(data) == (0x000F, 300000)


@pytest.mark.parametrize("name", ["vsm_leg_2", "load_leg_1", "sensor_module"])
def test_every_configured_pdo_matches_canopen(cfg, name):
    dev = cfg.device(name)
    od = canopen.import_od(str(dev.eds), dev.node_id)
    for pdo in dev.rpdos + dev.tpdos:
        layout = PdoLayout.from_config(pdo, od)
        values = []
        for obj in layout.objects:
            signed = obj.code.islower()
            lo, hi = (-(1 << (obj.bits - 1)), (1 << (obj.bits - 1)) - 1) if signed else (0, (1 << obj.bits) - 1)
            values.append(lo if len(values) % 2 else hi)            # extreme values both ways
        data = layout.encode(values)
        assert data == _canopen_encoding(dev, pdo, values)
        assert layout.decode(data) == tuple(values)
        assert len(data) <= 8


def test_negative_and_fractional_values_round_trip(cfg):
    dev = cfg.device("load_leg_2")
    layout = PdoLayout.from_config(dev.rpdos[0], canopen.import_od(str(dev.eds), dev.node_id))
    force = -123.4                                                     # [N]
    torque = to_counts(force, dev.force_scale, INT16_RANGE)            # per mille of 1200 N
    assert torque == round(-123.4 / 1.2) == -103
    data = layout.encode([cia402.CW_QUICK_STOP, to_counts(0.2801234, dev.position_scale), torque])
    assert data[:2] == b"\x02\x00"
    assert struct.unpack("<i", data[2:6])[0] == 280123
    assert struct.unpack("<h", data[6:8])[0] == -103
    cw, pos, tq = layout.decode(data)
    assert abs(from_counts(pos, dev.position_scale) - 0.2801234) <= 0.5e-6
    assert abs(from_counts(tq, dev.force_scale) - force) <= 0.5 * dev.force_scale


def test_wrong_length_and_out_of_range_are_errors(cfg):
    dev = cfg.device("vsm_leg_1")
    layout = PdoLayout.from_config(dev.tpdos[0], canopen.import_od(str(dev.eds), dev.node_id))
    with pytest.raises(PdoLayoutError, match="5 bytes received, mapping has 6"):
        layout.decode(bytes(5))
    with pytest.raises(struct.error):
        layout.encode([0x10000, 0])          # statusword is UNSIGNED16: never wraps


def test_mappings_longer_than_a_classic_frame_or_not_mappable_are_refused(cfg):
    dev = cfg.device("vsm_leg_1")
    od = canopen.import_od(str(dev.eds), dev.node_id)
    nine_bytes = [PdoEntry(0x607A, 0, 32), PdoEntry(0x6064, 0, 32), PdoEntry(0x6060, 0, 8)]
    with pytest.raises(PdoLayoutError, match="72 bits mapped"):
        layout_from_entries(0x201, nine_bytes, od)
    with pytest.raises(PdoLayoutError, match="not PDO-mappable"):
        layout_from_entries(0x201, [PdoEntry(0x6085, 0, 32)], od)
    with pytest.raises(PdoLayoutError, match="is 32 bits"):
        layout_from_entries(0x201, [PdoEntry(0x607A, 0, 16)], od)


def test_mapping_parameter_round_trip():
    e = PdoEntry(0x7130, 5, 16)
    assert mapping_value(e) == 0x71300510
    assert entry_from_mapping_value(0x71300510) == e


def test_scaling_never_wraps_or_saturates_silently():
    assert to_counts(0.3000004, 1e-6) == 300000
    assert to_counts(-0.0000006, 1e-6) == -1
    with pytest.raises(ScalingError):
        to_counts(math.nan, 1e-6)
    with pytest.raises(ScalingError, match="outside"):
        to_counts(5000.0, 0.1, INT16_RANGE)
    # The measuring module's ADC saturates, and says so.
    assert sensor_counts_saturated(12.34, 0.1) == (123, False)
    assert sensor_counts_saturated(5000.0, 0.1) == (INT16_RANGE[1], True)
    assert sensor_counts_saturated(-5000.0, 0.1) == (INT16_RANGE[0], True)


def test_sensor_channel_scaling_matches_the_eds(cfg):
    module = cfg.measuring_module
    od = canopen.import_od(str(module.eds), module.node_id)
    for ch in module.channels:
        assert od[0x6132][ch.subindex].default == ch.decimal_digits
        assert ch.si_per_count == pytest.approx(10.0 ** -ch.decimal_digits)
    quantities = {c.name: c.quantity for c in module.channels}
    assert quantities["pitch_angle"] == "pitch" and quantities["roll_angle"] == "roll"


def test_cia402_stepping_reaches_operation_enabled_and_resets_faults():
    # SWITCH ON DISABLED -> READY -> SWITCHED ON -> OPERATION ENABLED (CiA 402 transitions 2, 3, 4)
    path = []
    for state in (cia402.SWITCH_ON_DISABLED, cia402.READY_TO_SWITCH_ON, cia402.SWITCHED_ON, cia402.OPERATION_ENABLED):
        path.append(cia402.controlword_toward(state, cia402.OPERATION_ENABLED, 0))
    assert path == [0x06, 0x07, 0x0F, 0x0F]
    assert cia402.controlword_toward(cia402.OPERATION_ENABLED, cia402.QUICK_STOP_ACTIVE, 0x0F) == 0x02
    assert cia402.controlword_toward(cia402.QUICK_STOP_ACTIVE, cia402.SWITCH_ON_DISABLED, 0x02) == 0x00
    # Fault reset needs a rising edge of bit 7.
    assert cia402.controlword_toward(cia402.FAULT, cia402.OPERATION_ENABLED, 0x00) == 0x80
    assert cia402.controlword_toward(cia402.FAULT, cia402.OPERATION_ENABLED, 0x80) == 0x00
    # Statusword decoding of every state the simulated drive reports.
    for state, sw in cia402.STATE_STATUSWORD.items():
        assert cia402.state_from_statusword(sw | cia402.SW_VOLTAGE_ENABLED | cia402.SW_REMOTE) == state
