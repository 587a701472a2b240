"""The simulated CANopen devices at frame level, talked to by canopen's own master classes and a raw
python-can listener on the virtual bus: boot-up and heartbeat, NMT gating, the CiA 402 state
machine (statusword per state), synchronous RPDO semantics, fault with EMCY, TPDOs on SYNC with
the measuring module's scaling."""
from __future__ import annotations

import itertools
import os
import queue
import struct
import time

import can
import canopen
import numpy as np
import pytest

from vsm_control.canbus import cia402
from vsm_control.canbus.config import load_bus_config
from vsm_sim.devices import SimRig
from vsm_sim.quasistatic_rig import QuasiStaticRig

_ids = itertools.count()
WAIT = 5.0


class Bench:
    """A simulated rig, a canopen master network and a raw frame listener on one virtual channel."""

    def __init__(self, model=None, imperfections=None, sensors=None):
        self.channel = f"vsm-dev-test-{os.getpid()}-{next(_ids)}"
        self.cfg = load_bus_config().with_overrides(channel=self.channel)
        self.frames: queue.Queue[can.Message] = queue.Queue()
        self.listen_bus = can.Bus(interface="virtual", channel=self.channel)
        self.notifier = can.Notifier(self.listen_bus, [self.frames.put], timeout=0.05)
        self.model = QuasiStaticRig() if model is None else model
        self.rig = SimRig(self.cfg, self.model, bus=can.Bus(interface="virtual", channel=self.channel),
                          sensors=sensors, imperfections=imperfections)
        self.master = canopen.Network(can.Bus(interface="virtual", channel=self.channel))
        self.master.NOTIFIER_CYCLE = 0.05
        self.master.connect()

    def start(self):
        self.rig.start()
        return self

    def close(self):
        self.master.disconnect()
        self.notifier.stop()
        self.listen_bus.shutdown()
        self.rig.stop()

    def expect(self, predicate, what: str, timeout: float = WAIT) -> can.Message:
        deadline = time.monotonic() + timeout
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise AssertionError(f"no frame: {what}")
            try:
                msg = self.frames.get(timeout=remaining)
            except queue.Empty:
                continue
            if predicate(msg):
                return msg

    def drain(self):
        while not self.frames.empty():
            self.frames.get_nowait()

    def pending(self) -> list[can.Message]:
        """The frames received and not yet taken (taken now)."""
        frames = []
        while not self.frames.empty():
            frames.append(self.frames.get_nowait())
        return frames

    def sync(self):
        self.master.send_message(self.cfg.sync_cob_id, b"")

    def nmt(self, command: int, node_id: int = 0):
        self.master.send_message(0, bytes([command, node_id]))

    def drive_node(self, node_id: int) -> canopen.RemoteNode:
        node = canopen.BaseNode402(node_id, str(self.cfg.vsm_drives[0].eds))
        self.master.add_node(node)
        return node


@pytest.fixture
def bench():
    b = Bench()
    try:
        yield b
    finally:
        b.close()


def test_boot_up_heartbeat_and_nmt(bench):
    bench.start()
    for node_id in (1, 2, 3, 4, 5, 10):
        bench.expect(lambda m, n=node_id: m.arbitration_id == 0x700 + n and bytes(m.data) == b"\x00",
                     f"boot-up of node {node_id}")
    # Heartbeats in PRE-OPERATIONAL (0x7F), then OPERATIONAL (0x05) after NMT start.
    bench.expect(lambda m: m.arbitration_id == 0x703 and m.data[0] == 0x7F, "pre-operational heartbeat")
    bench.nmt(0x01, 3)
    bench.expect(lambda m: m.arbitration_id == 0x703 and m.data[0] == 0x05, "operational heartbeat")
    assert bench.rig.nmt_states()["vsm_leg_3"] == "OPERATIONAL"
    assert bench.rig.nmt_states()["vsm_leg_1"] == "PRE-OPERATIONAL"


def test_no_pdo_before_operational_then_one_tpdo_per_sync(bench):
    bench.start()
    bench.expect(lambda m: m.arbitration_id == 0x70A, "module heartbeat")
    bench.drain()
    bench.sync()
    # Heartbeats keep coming, but no TPDO answers a SYNC in PRE-OPERATIONAL.
    bench.expect(lambda m: m.arbitration_id == 0x70A, "next heartbeat")
    leaked = [m for m in list(bench.frames.queue) if 0x180 <= m.arbitration_id < 0x500]
    assert leaked == []
    bench.nmt(0x01)
    bench.expect(lambda m: m.arbitration_id == 0x70A and m.data[0] == 0x05, "operational")
    bench.drain()
    bench.sync()
    expected = {0x181, 0x182, 0x183, 0x184, 0x185, 0x18A, 0x28A}
    seen = set()
    while seen != expected:
        seen.add(bench.expect(lambda m: m.arbitration_id in expected, "TPDOs of one SYNC").arbitration_id)
    assert bench.rig.sync_count == 2


def test_cia402_state_machine_over_sdo(bench):
    bench.start()
    node = bench.drive_node(2)

    def sw():
        return node.sdo[0x6041].raw

    assert sw() & 0x4F == 0x40                                   # SWITCH ON DISABLED
    steps = [(0x06, cia402.READY_TO_SWITCH_ON, 0x21), (0x07, cia402.SWITCHED_ON, 0x23),
             (0x0F, cia402.OPERATION_ENABLED, 0x27), (0x02, cia402.QUICK_STOP_ACTIVE, 0x07),
             (0x0F, cia402.OPERATION_ENABLED, 0x27), (0x00, cia402.SWITCH_ON_DISABLED, 0x40)]
    for cw, state, bits in steps:
        node.sdo[0x6040].raw = cw
        value = sw()
        assert value & 0x6F == bits, f"cw 0x{cw:02X}: statusword 0x{value:04X}"
        assert cia402.state_from_statusword(value) == state
        assert value & cia402.SW_REMOTE
        assert bool(value & cia402.SW_VOLTAGE_ENABLED) == (state not in (cia402.SWITCH_ON_DISABLED,))
    # Illegal jump: enable operation straight from SWITCH ON DISABLED does nothing.
    node.sdo[0x6040].raw = 0x0F
    assert sw() & 0x4F == 0x40


def test_synchronous_rpdo_takes_effect_at_the_next_sync(bench):
    bench.start()
    drive = bench.rig.vsm_drives[0]
    bench.nmt(0x01)
    bench.expect(lambda m: m.arbitration_id == 0x701 and m.data[0] == 0x05, "operational")
    target = drive.position_counts + 1500
    bench.master.send_message(0x201, struct.pack("<Hi", 0x06, target))
    bench.expect(lambda m: m.arbitration_id == 0x70A, "a later frame")      # RPDO certainly processed
    assert drive.state == cia402.SWITCH_ON_DISABLED and drive.target_counts != target
    bench.sync()
    reply = bench.expect(lambda m: m.arbitration_id == 0x181, "TPDO after SYNC")
    # The TPDO is sampled at the SYNC, before the RPDO is applied.
    assert struct.unpack("<H", reply.data[:2])[0] & 0x4F == 0x40
    assert drive.state == cia402.READY_TO_SWITCH_ON and drive.target_counts == target


def test_drive_fault_sends_emcy_and_needs_a_reset_edge(bench):
    bench.start()
    node = bench.drive_node(4)
    for cw in (0x06, 0x07, 0x0F):
        node.sdo[0x6040].raw = cw
    sim = bench.rig.drive("load_leg_1")
    with bench.rig._lock:
        sim.inject_fault(0x2310)
    emcy = bench.expect(lambda m: m.arbitration_id == 0x84, "EMCY")
    assert bytes(emcy.data) == struct.pack("<HB5s", 0x2310, 0x01, b"")
    assert node.sdo[0x603F].raw == 0x2310 and node.sdo[0x1001].raw == 0x01
    bench.nmt(0x01, 4)
    bench.expect(lambda m: m.arbitration_id == 0x704 and m.data[0] == 0x05, "operational")
    bench.sync()                                        # FAULT REACTION ACTIVE -> FAULT
    bench.expect(lambda m: m.arbitration_id == 0x184, "TPDO")
    assert node.sdo[0x6041].raw & 0x4F == 0x08
    sim.clear_fault_condition()                        # the cause is gone (transient overcurrent)
    node.sdo[0x6040].raw = 0x80                        # rising edge of the fault-reset bit
    assert node.sdo[0x6041].raw & 0x4F == 0x40
    reset = bench.expect(lambda m: m.arbitration_id == 0x84, "EMCY error reset")
    assert bytes(reset.data) == bytes(8)


def test_persistent_fault_cannot_be_reset(bench):
    bench.start()
    node = bench.drive_node(1)
    sim = bench.rig.drive("vsm_leg_1")
    with bench.rig._lock:
        sim.inject_fault(0x4310)                          # temperature: stays until it cools down
    sim.state = cia402.FAULT
    node.sdo[0x6040].raw = 0x00
    node.sdo[0x6040].raw = 0x80
    assert node.sdo[0x6041].raw & 0x4F == 0x08
    sim.clear_fault_condition()
    node.sdo[0x6040].raw = 0x00
    node.sdo[0x6040].raw = 0x80
    assert node.sdo[0x6041].raw & 0x4F == 0x40


def test_measuring_module_tpdos_carry_the_scaled_rig_state(bench):
    model = bench.model
    model.set_external_torque(np.array([3.0, -1.5]))      # [Nm]; the braked load unit carries it
    model._solved_for = None
    model.step(0.002)
    bench.start()
    bench.nmt(0x01, 10)
    bench.expect(lambda m: m.arbitration_id == 0x70A and m.data[0] == 0x05, "operational")
    bench.sync()
    t1 = bench.expect(lambda m: m.arbitration_id == 0x18A, "module TPDO1")
    t2 = bench.expect(lambda m: m.arbitration_id == 0x28A, "module TPDO2")
    raw = struct.unpack("<4h", bytes(t1.data)) + struct.unpack("<3h", bytes(t2.data))
    forces = np.concatenate([model.leg_forces, model.load_unit_forces])
    # 0.1 N per count for the forces, 1e-4 rad for the angles (0x6132 decimal digits 1 and 4).
    assert np.allclose(np.array(raw[:5]) * 0.1, forces, atol=0.05 + 1e-9)
    assert np.allclose(np.array(raw[5:]) * 1e-4, model.pose, atol=0.5e-4 + 1e-12)
    assert abs(model.load_unit_forces).max() > 10.0        # the test exercises non-trivial values
    assert model.equilibrium_residual() < 1e-9


def test_configured_pdo_mapping_is_what_the_device_sends(bench):
    """After a new mapping over SDO (as the driver writes it) and NMT start, the TPDO follows it."""
    bench.start()
    node = canopen.RemoteNode(3, str(bench.cfg.vsm_drives[0].eds))
    bench.master.add_node(node)
    node.sdo[0x1800][1].raw = 0x183 | (1 << 31)
    node.sdo[0x1A00][0].raw = 0
    node.sdo[0x1A00][1].raw = 0x60640020                    # position actual only
    node.sdo[0x1A00][0].raw = 1
    node.sdo[0x1800][1].raw = 0x183
    bench.nmt(0x01, 3)
    bench.expect(lambda m: m.arbitration_id == 0x703 and m.data[0] == 0x05, "operational")
    bench.sync()
    msg = bench.expect(lambda m: m.arbitration_id == 0x183, "remapped TPDO")
    assert len(msg.data) == 4
    assert struct.unpack("<i", bytes(msg.data))[0] == round(bench.model.actuator_positions[2] / 1e-6)


def test_drive_with_power_on_faults_when_the_sync_stops(bench):
    """The master vanished (driver killed, cable pulled): an enabled drive must not keep going."""
    bench.start()
    node = bench.drive_node(5)
    node.sdo[0x1006].raw = 2000                              # [us] communication cycle period
    for cw in (0x06, 0x07, 0x0F):
        node.sdo[0x6040].raw = cw
    idle = bench.drive_node(4)
    idle.sdo[0x1006].raw = 2000                              # powered off: no reaction expected
    bench.sync()                                            # the SYNC watchdog is armed by a first SYNC
    emcy = bench.expect(lambda m: m.arbitration_id == 0x85, "sync-loss EMCY")
    assert struct.unpack("<H", bytes(emcy.data[:2]))[0] == 0x8700
    assert bench.rig.drive("load_leg_2").state == cia402.FAULT
    assert bench.rig.drive("load_leg_1").state == cia402.SWITCH_ON_DISABLED


def test_a_backlog_of_syncs_is_dropped_and_the_model_catches_up_without_losing_time(bench):
    """The rig's clock is the SYNC: one period (0x1006) of model time per SYNC, however late the
    host delivers it. A starved receive thread (the SimRig lock held here beyond stale_sync_age
    while 6 SYNCs queue up): the queued SYNCs waited longer than that, so they get no TPDOs (a
    device answers at once or never) and the backlog is gone at once; the next SYNC is answered, and
    the model advances over all 7 periods in one step (no simulated time lost)."""
    bench.start()
    bench.expect(lambda m: m.arbitration_id == 0x70A, "module heartbeat")
    bench.nmt(0x01)
    bench.expect(lambda m: m.arbitration_id == 0x70A and m.data[0] == 0x05, "operational")
    period = bench.rig.sync_period()
    for _ in range(3):                   # SYNCs 3 periods apart: one period of model time each
        time_before = bench.model.time
        bench.sync()
        time.sleep(3 * period)
        assert bench.model.time - time_before == pytest.approx(period, abs=1e-12)
    dropped_before, count_before = bench.rig.syncs_dropped, bench.rig.sync_count
    time.sleep(5 * period)
    bench.drain()
    with bench.rig._lock:
        time_before = bench.model.time
        for _ in range(6):
            bench.sync()
        time.sleep(bench.rig.stale_sync_age(period) + 10 * period)
    deadline = time.monotonic() + WAIT
    while bench.rig.sync_count < count_before + 6 and time.monotonic() < deadline:
        time.sleep(period)
    assert bench.rig.syncs_dropped - dropped_before == 6
    assert bench.model.time == time_before                 # dropped: not answered, not yet simulated
    bench.sync()                         # after the backlog: a SYNC on time is answered
    bench.expect(lambda m: m.arbitration_id == 0x18A, "measuring module TPDO1 of the SYNC on time")
    time.sleep(5 * period)
    assert not any(m.arbitration_id == 0x18A for m in bench.pending()), "a dropped SYNC was answered"
    # The catch-up step covers the 6 dropped SYNCs' periods and the one on time.
    assert bench.model.time - time_before == pytest.approx(7 * period, abs=1e-12)


def test_a_ramp_on_a_slow_jittery_sync_is_followed_at_the_ramp_speed():
    """A 50 mm/s target ramp, 0.5 mm per SYNC at a 10 ms period (the bridge's), the SYNCs delivered
    with up to +-4 ms jitter (seed printed): the dynamic rig's spindle (15 Hz position loop) stays
    within 5 % of 50 mm/s, because the rig's clock is the SYNC (one 0x1006 period per SYNC) and the
    targets are interpolated over it as a CSP drive does. Handed over as a staircase the speed
    swings within each period (it reads ~42 mm/s at the SYNCs), and stepped by the delivery times
    it follows the jitter."""
    import random

    from vsm_sim.physics import DynamicRig

    seed = int(os.environ.get("VSM_TEST_SEED") or time.time_ns() % 2**31)
    print(f"jitter seed {seed} (VSM_TEST_SEED={seed} reproduces it)")
    rng = random.Random(seed)
    b = Bench(model=DynamicRig())
    try:
        b.start()
        b.nmt(0x01)
        b.expect(lambda m: m.arbitration_id == 0x701 and m.data[0] == 0x05, "operational")
        node = b.drive_node(1)
        period, speed = 0.010, 0.050
        for d in b.rig.drives:
            d.node.sdo[cia402.COMMUNICATION_CYCLE_PERIOD].raw = int(period * 1e6)
        node.sdo[cia402.MODES_OF_OPERATION].raw = cia402.MODE_CSP
        drive = b.rig.vsm_drives[0]
        start = drive.position_counts
        node.sdo[cia402.TARGET_POSITION].raw = start
        for cw in (0x06, 0x07, 0x0F):
            node.sdo[0x6040].raw = cw
        assert drive.state == cia402.OPERATION_ENABLED
        for _ in range(5):                           # settle at the enable position
            b.sync()
            time.sleep(period)
        step_counts = speed * period / drive.position_scale
        peak = []
        for k in range(1, 23):                      # 11 mm: well inside the leg's travel
            node.sdo[cia402.TARGET_POSITION].raw = int(round(start - k * step_counts))
            b.sync()
            time.sleep(max(0.0, period + rng.uniform(-0.004, 0.004)))
            if k > 6:                                # past the start transient of the servo
                peak.append(abs(float(b.model.actuator_velocities[0])))
        assert b.rig.model_errors == 0, b.rig.last_model_error
        assert 0.9 * speed <= min(peak) and max(peak) <= 1.05 * speed, " ".join(f"{v * 1e3:.2f}" for v in peak)
    finally:
        b.close()
