"""The simulated drives' homing mode (CiA 402-2 mode 6, methods 19/21: a home switch without index
pulse) driven over SDO and SYNC as a master would, and the dynamic rig's workshop fixtures (vented
springs, detached control unit, pinned ankle) of commissioning. Units: m, N, rad, s."""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest

from vsm_control.canbus import cia402
from vsm_sim.physics import DynamicRig
from vsm_sim.truth import Imperfections

from test_devices_cia402 import Bench

OFFSETS = Imperfections(encoder_offset=(0.003, -0.003, 0.0012, -0.005, 0.004))
SYNC_PERIOD = 0.002     # [s]
WAIT = 10.0             # [s] generous bound (the search takes about 0.1-0.3 s)


def _configure(node, drive, method: int, switch: float, limits=None) -> None:
    node.sdo[cia402.COMMUNICATION_CYCLE_PERIOD].raw = round(SYNC_PERIOD * 1e6)
    node.sdo[cia402.HOMING_METHOD].raw = method
    node.sdo[cia402.HOME_OFFSET].raw = round(switch / drive.position_scale)
    node.sdo[cia402.HOMING_SPEEDS][1].raw = 10000            # [counts/s] 10 mm/s
    node.sdo[cia402.HOMING_SPEEDS][2].raw = 2000
    node.sdo[cia402.HOMING_ACCELERATION].raw = 100000
    if limits is not None:
        node.sdo[cia402.SOFTWARE_POSITION_LIMIT][1].raw, node.sdo[cia402.SOFTWARE_POSITION_LIMIT][2].raw = limits
    node.sdo[cia402.MODES_OF_OPERATION].raw = cia402.MODE_HOMING
    for cw in (0x06, 0x07, 0x0F):
        node.sdo[cia402.CONTROLWORD].raw = cw


def _run(bench, drive, done) -> list[int]:
    statuswords = []
    deadline = time.monotonic() + WAIT
    while not done(drive):
        assert time.monotonic() < deadline, f"homing did not finish: statusword 0x{drive.statusword:04X}"
        bench.sync()
        time.sleep(SYNC_PERIOD)
        statuswords.append(drive.statusword)
    return statuswords


@pytest.mark.parametrize("method, side", [(19, -1), (19, +1), (21, -1), (21, +1)])
def test_homing_mode_references_the_counter_at_the_switch(method, side):
    """From either side of the switch (side -1: the spindle below it), either polarity: the drive
    searches, references 0x6064 to 0x607C at the edge, returns to it and reports bits 10 + 12."""
    bench = Bench(imperfections=OFFSETS).start()
    try:
        bench.nmt(0x01)
        drive = bench.rig.drive("vsm_leg_2")
        node = bench.drive_node(drive.node_id)
        q0 = float(bench.model.actuator_positions[1])
        switch = q0 - side * 0.002
        drive.cfg = replace(drive.cfg, switch_position=switch)
        _configure(node, drive, method, switch)
        sw = node.sdo[cia402.STATUSWORD].raw
        assert sw & cia402.SW_TARGET_REACHED and not sw & cia402.SW_HOMING_ATTAINED       # not homed, idle
        node.sdo[cia402.CONTROLWORD].raw = 0x1F                                              # bit 4: start
        words = _run(bench, drive, lambda d: d.statusword & cia402.SW_HOMING_ATTAINED
                     and d.statusword & cia402.SW_TARGET_REACHED)
        assert any(not w & cia402.SW_TARGET_REACHED and not w & cia402.SW_HOMING_ATTAINED for w in words)  # in progress
        assert not any(w & cia402.SW_HOMING_ERROR for w in words)
        q = float(bench.model.actuator_positions[1])
        assert abs(q - switch) <= 10 * drive.position_scale                     # stopped back at the edge
        bench.rig._read_model()
        reported = node.sdo[cia402.POSITION_ACTUAL].raw * drive.position_scale
        assert abs(reported - q) <= drive.position_scale                        # the true coordinate, to a count
        assert drive.homed
        # homed survives an NMT reset of the node (not a power cycle); CSP takes it from there
        bench.nmt(0x81, drive.node_id)
        assert drive.homed
    finally:
        bench.close()


def test_a_search_into_the_software_limits_reports_a_homing_error():
    bench = Bench(imperfections=OFFSETS).start()
    try:
        bench.nmt(0x01)
        drive = bench.rig.drive("vsm_leg_1")
        node = bench.drive_node(drive.node_id)
        counts = node.sdo[cia402.POSITION_ACTUAL].raw
        # the switch 5 mm up, the software limit 1 mm up: the search ends at the limit
        q0 = float(bench.model.actuator_positions[0])
        drive.cfg = replace(drive.cfg, switch_position=q0 + 0.005)
        _configure(node, drive, 19, q0 + 0.005, limits=(counts - 100000, counts + 1000))
        node.sdo[cia402.CONTROLWORD].raw = 0x1F
        _run(bench, drive, lambda d: d.statusword & cia402.SW_HOMING_ERROR)
        assert not drive.homed and drive.statusword & cia402.SW_TARGET_REACHED
        assert float(bench.model.actuator_positions[0]) - q0 < 0.0011
    finally:
        bench.close()


def _settled(rig: DynamicRig, steps: int = 200) -> None:
    for _ in range(steps):
        rig.step(0.002)


def test_fixtures_vent_detach_and_pin_then_restore_the_truths_rig():
    rig = DynamicRig()
    rig.set_drives_enabled([True, True, True, False, False])       # the control unit braked: ankle held
    rig.set_actuator_targets(rig.actuator_positions - 0.004)        # springs extended: about -80 N each
    _settled(rig)
    loaded = rig.leg_forces.copy()
    assert np.all(loaded < -50.0)
    rig.set_drives_enabled([False] * 5)
    rig.set_fixtures(vent_springs=True, detach_load_unit=True, pin_ankle=True)
    _settled(rig, 50)
    assert np.allclose(rig.leg_forces, 0.0, atol=1e-12) and np.allclose(rig.load_unit_forces, 0.0, atol=1e-12)
    assert np.allclose(rig.pose, 0.0, atol=1e-15) and rig.fixtures == {"vent_springs": True, "detach_load_unit": True,
                                                                         "pin_ankle": True}
    # refilled at q_f = 0's p0 (the truth's law again), control unit re-pinned at zero force, pin out
    rig.set_fixtures(vent_springs=False, detach_load_unit=False, pin_ankle=False)
    assert np.allclose(rig.load_unit_forces, 0.0, atol=1e-6)
    assert np.allclose(rig.leg_forces, loaded, atol=1.0)            # the same deflections: the same forces
    _settled(rig, 100)
    assert np.max(np.abs(rig.equilibrium_residual())) < 1e-3
