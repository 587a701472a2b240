"""Fault injection at frame level (no driver): what each injected fault does to the frames on the
virtual bus. The driver's reactions are in vsm_control/test/test_driver_faults.py."""
from __future__ import annotations

import struct
import time

import numpy as np
import pytest

from vsm_control.canbus.network import CAN_ERR_BUSOFF
from vsm_sim.faults import FaultInjector

from test_devices_cia402 import Bench


@pytest.fixture
def bench():
    b = Bench().start()
    b.nmt(0x01)
    b.expect(lambda m: m.arbitration_id == 0x70A and m.data[0] == 0x05, "operational")
    b.faults = FaultInjector(b.rig, seed=3)
    try:
        yield b
    finally:
        b.faults.close()
        b.close()


def _sync_and_collect(bench, n: int, cob: int) -> list:
    """n SYNCs; frames with `cob` seen, in order (waits for the module's last TPDO of each SYNC)."""
    got = []
    for _ in range(n):
        bench.sync()
        while True:
            m = bench.expect(lambda m: m.arbitration_id in (cob, 0x28A), "TPDOs")
            if m.arbitration_id == cob:
                got.append(bytes(m.data))
            if m.arbitration_id == 0x28A:       # the module's TPDO2 is the last answer to a SYNC
                break
    return got


def test_drop_probability(bench):
    handle = bench.faults.drop_frames(cob=0x181, probability=0.3)
    bench.drain()
    n = 400
    got = _sync_and_collect(bench, n, 0x181)
    dropped = bench.faults.rule_hits(handle)
    assert dropped + len(got) == n
    # Binomial(400, 0.3): mean 120, std 9.2; 4 sigma.
    assert abs(dropped - 120) < 4 * 9.2


def test_delayed_frames_arrive_after_the_next_sync_answer(bench):
    bench.faults.delay_frames(0.03, cob=0x182)
    bench.drain()
    bench.sync()
    first = bench.expect(lambda m: m.arbitration_id in (0x181, 0x182), "first drive TPDO")
    assert first.arbitration_id == 0x181            # leg 2's frame was held back
    late = bench.expect(lambda m: m.arbitration_id == 0x182, "delayed TPDO")
    assert late.timestamp - first.timestamp >= 0.03 - 1e-3


def test_stuck_and_noisy_sensor(bench):
    bench.faults.stick_sensor("leg_force_1")                    # freezes at its next reading: 0 N
    bench.faults.noisy_sensor("roll_angle", std=0.01)           # [rad]
    bench.drain()
    _sync_and_collect(bench, 1, 0x18A)
    with bench.rig._lock:                                       # leg 1 moves: its true force changes
        bench.model._q_a[0] += 0.003
        bench.model._solved_for = None
        bench.model.step(0.002)
    bench.drain()
    t1 = _sync_and_collect(bench, 300, 0x18A)
    t2_values = []
    bench.drain()
    for _ in range(300):
        bench.sync()
        frame = bench.expect(lambda m: m.arbitration_id == 0x28A, "TPDO2")
        t2_values.append(struct.unpack("<3h", bytes(frame.data))[2])
    forces = [struct.unpack("<4h", d)[0] for d in t1]
    assert len(set(forces)) == 1 and forces[0] == 0             # stuck at the value before the move
    assert abs(bench.model.leg_forces[0]) > 30.0
    roll = np.array(t2_values) * 1e-4
    assert 0.008 < roll.std() < 0.012                           # 300 samples: std within 20 %


def test_heartbeat_loss_only_stops_the_heartbeat(bench):
    bench.faults.heartbeat_loss(10)
    bench.drain()
    got = _sync_and_collect(bench, 5, 0x18A)
    assert len(got) == 5                                        # PDOs still flow
    bench.expect(lambda m: m.arbitration_id == 0x701, "other heartbeats")
    bench.expect(lambda m: m.arbitration_id == 0x701, "two heartbeat periods later")
    assert not [m for m in list(bench.frames.queue) if m.arbitration_id == 0x70A]


def test_drive_fault_emcy_frame(bench):
    bench.faults.drive_fault("vsm_leg_3", emcy_code=0x3210)
    msg = bench.expect(lambda m: m.arbitration_id == 0x83, "EMCY")
    assert struct.unpack("<HB", bytes(msg.data[:3])) == (0x3210, 0x01)


def test_error_frames_and_bus_off(bench):
    bench.faults.error_frames(3)
    for _ in range(3):
        assert bench.expect(lambda m: m.is_error_frame, "error frame").arbitration_id & CAN_ERR_BUSOFF == 0
    handle = bench.faults.bus_off()
    assert bench.expect(lambda m: m.is_error_frame, "bus-off").arbitration_id & CAN_ERR_BUSOFF
    bench.drain()
    for k in (1, 2):                 # SYNCs lost before the devices see them: no TPDO can follow
        bench.sync()
        deadline = time.monotonic() + 5.0
        while bench.faults.rule_hits(handle) < k:
            assert time.monotonic() < deadline, "SYNC not dropped"
            time.sleep(0.001)
    assert not [m for m in list(bench.frames.queue) if 0x180 <= m.arbitration_id < 0x500]
    bench.faults.clear(handle)
    bench.drain()
    assert len(_sync_and_collect(bench, 2, 0x18A)) == 2          # traffic back after clear
