"""Bus load of the rig's SYNC cycle: frame lengths with the worst-case stuffing bound (checked
against a bit-exact CAN frame serialisation with real stuffing), the cycle total of
config/can_bus.yaml at 1 Mbit/s, and the refusal of configurations that do not fit."""
from __future__ import annotations

import dataclasses
import random

import pytest

from vsm_control.canbus.busload import BusOverloadError, check_bus_load, compute_bus_load, frame_bits
from vsm_control.canbus.config import PdoEntry, load_bus_config


# ---- a bit-exact classic CAN data frame (ISO 11898-1), 11-bit identifier -----------------------
def _crc15(bits: list[int]) -> list[int]:
    crc = 0
    for b in bits:
        nxt = b ^ ((crc >> 14) & 1)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= 0x4599
    return [(crc >> i) & 1 for i in range(14, -1, -1)]


def _stuffed_frame_bits(can_id: int, data: bytes) -> int:
    """Bits on the wire of one data frame incl. stuff bits and the 3-bit interframe space."""
    dlc = len(data)
    head = [0] + [(can_id >> i) & 1 for i in range(10, -1, -1)] + [0, 0, 0] + [(dlc >> i) & 1 for i in range(3, -1, -1)]
    payload = [(byte >> i) & 1 for byte in data for i in range(7, -1, -1)]
    stuffable = head + payload
    stuffable += _crc15(stuffable)
    stuff_bits, run, last = 0, 0, None
    for b in stuffable:
        if b == last:
            run += 1
        else:
            run, last = 1, b
        if run == 5:                       # a complementary stuff bit follows 5 equal bits
            stuff_bits += 1
            last, run = 1 - b, 1
    return len(stuffable) + stuff_bits + 13   # CRC delimiter, ACK 2, EOF 7, IFS 3


def test_frame_bits_formula():
    assert frame_bits(0, worst_case_stuffing=False) == 47
    assert frame_bits(8, worst_case_stuffing=False) == 111
    assert frame_bits(0) == 47 + 8          # floor((34 - 1) / 4)
    assert frame_bits(8) == 111 + 24        # floor((34 + 64 - 1) / 4)
    with pytest.raises(ValueError):
        frame_bits(9)


def test_bound_holds_and_is_nearly_reached_on_real_frames():
    rng = random.Random(7)
    for dlc in range(9):
        worst = 0
        patterns = [bytes([0x00] * dlc), bytes([0xFF] * dlc), bytes([0x0F] * dlc), bytes([0xF0] * dlc),
                    bytes([0x7C, 0x1F] * 4)[:dlc], bytes([0x83, 0xE0] * 4)[:dlc]]
        patterns += [bytes(rng.randrange(256) for _ in range(dlc)) for _ in range(300)]
        for can_id in (0x000, 0x080, 0x181, 0x20A, 0x7FF, 0x3E0, 0x41F):
            for data in patterns:
                bits = _stuffed_frame_bits(can_id, data)
                assert frame_bits(dlc, worst_case_stuffing=False) <= bits <= frame_bits(dlc)
                worst = max(worst, bits)
        # Adversarial payloads use more than 60 % of the stuff-bit allowance: the bound is not
        # wildly pessimistic (exact worst-case patterns also need a matching CRC).
        nominal = frame_bits(dlc, worst_case_stuffing=False)
        assert worst - nominal >= 0.6 * (frame_bits(dlc) - nominal)


def test_cycle_load_of_the_rig_configuration():
    cfg = load_bus_config()
    load = compute_bus_load(cfg)
    # SYNC + one synchronous RPDO and TPDO per drive (5) + 2 TPDOs of the measuring module.
    assert load.cyclic_frames == 1 + 2 * 5 + 2
    expected = frame_bits(0)
    for dev in cfg.devices:
        for pdo in dev.rpdos + dev.tpdos:
            if pdo.synchronous:
                expected += frame_bits(pdo.dlc)
    assert load.cyclic_bits == expected
    assert load.cyclic_bits == 55 + 3 * 2 * 115 + 2 * 2 * 135 + 135 + 115
    assert load.load_fraction == pytest.approx((load.cyclic_bits + load.background_bits) / 2000.0)
    assert load.load_fraction < cfg.max_load_fraction
    assert load.worst_cycle_fraction <= 1.0
    assert load.max_cycle_rate == pytest.approx(1e6 / load.cyclic_bits)
    # Heartbeats: 6 nodes, 1 byte each per 50 ms.
    assert load.background_bits == pytest.approx(6 * frame_bits(1) * 0.002 / 0.05)
    check_bus_load(cfg)


def test_one_khz_with_the_full_rig_is_refused():
    cfg = load_bus_config()
    with pytest.raises(BusOverloadError, match="bus overloaded"):
        check_bus_load(cfg, cycle_period=0.001)


def test_an_extra_8_byte_pdo_per_drive_overloads_500_hz():
    cfg = load_bus_config()
    devices = []
    for dev in cfg.devices:
        if dev.is_drive:
            extra = dataclasses.replace(dev.tpdos[0], number=3, cob_id=0x380 + dev.node_id,
                                        entries=(PdoEntry(0x6064, 0, 32), PdoEntry(0x606C, 0, 32)))
            dev = dataclasses.replace(dev, tpdos=dev.tpdos + (extra,))
        devices.append(dev)
    heavy = dataclasses.replace(cfg, devices=tuple(devices))
    load = compute_bus_load(heavy)
    assert load.cyclic_bits == compute_bus_load(cfg).cyclic_bits + 5 * frame_bits(8)
    with pytest.raises(BusOverloadError):
        check_bus_load(heavy)


def test_bus_load_scales_with_bitrate():
    cfg = load_bus_config()
    fast = compute_bus_load(cfg)
    slow = compute_bus_load(cfg, bitrate=500_000)
    assert slow.load_fraction == pytest.approx(2.0 * fast.load_fraction)
    assert not slow.fits
