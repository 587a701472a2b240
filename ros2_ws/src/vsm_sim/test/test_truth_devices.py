"""The simulated devices of a rig with a truth of its own: the load cells and angle sensors read
gain * true + offset (then sim.yaml's noise model), the drives power up with their encoder offset in
the position actual value and take targets in that frame until homed (set_homed)."""
from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from vsm_control.canbus import cia402
from vsm_sim.quasistatic_rig import QuasiStaticRig
from vsm_sim.sensors import RigSensors
from vsm_sim.truth import Imperfections

from test_devices_cia402 import Bench

ERRORS = Imperfections(force_offset=(3.0, -3.0, 2.0, -4.0, 5.0), force_gain=(1.01, 0.99, 1.02, 0.98, 1.015),
                       angle_offset=(0.005, -0.008), encoder_offset=(0.003, -0.003, 0.0012, -0.005, 0.004))
N = 2000
FORCE_COUNT = 0.1      # [N] per count of the force channels (0x6132 decimal digits 1)
ANGLE_COUNT = 1e-4     # [rad] per count of the angle channels (decimal digits 4)


def _loaded_model() -> QuasiStaticRig:
    """At rest with every force channel well away from zero: the braked load unit carries 3 / -1.5 Nm."""
    model = QuasiStaticRig()
    model.set_external_torque(np.array([3.0, -1.5]))
    model.set_actuator_targets(model.actuator_positions + [0.002, -0.001, 0.003])
    model.set_drives_enabled([True, True, True, False, False])
    for _ in range(20):
        model.step(0.002)
    model.set_drives_enabled([False] * 5)
    return model


def _module_readings(bench: Bench, n: int) -> np.ndarray:
    """n samples of the measuring module's 7 channels in SI units (the counts its TPDOs carry)."""
    rig = bench.rig
    out = []
    for _ in range(n):
        rig.module.sample(rig._read_model())
        out.append([rig.module.counts[s] * (ANGLE_COUNT if s > 5 else FORCE_COUNT) for s in sorted(rig.module.counts)])
    return np.array(out)


def _true_channels(model) -> np.ndarray:
    return np.concatenate([model.leg_forces, model.load_unit_forces, model.pose])


def _expected(model, imp: Imperfections) -> np.ndarray:
    gain = np.concatenate([imp.force_gain, [1.0, 1.0]])
    offset = np.concatenate([imp.force_offset, imp.angle_offset])
    return gain * _true_channels(model) + offset


def test_sensors_read_gain_times_true_plus_offset_within_the_noise():
    """With sim.yaml's noise model (0.5 N / 2e-4 rad std, 0.1 N / 1.9e-4 rad quanta): over N = 2000
    SYNC samples the mean reading of each channel is gain * true + offset within 4 sigma/sqrt(N) plus
    half the device count (the quantisers' rounding of a noisy signal is unbiased to far below that);
    without the truth the same readings are centred on the true values (same tolerance), i.e. the
    errors are the truth's and nothing else."""
    model = _loaded_model()
    assert np.min(np.abs(model.leg_forces)) > 10.0 and np.min(np.abs(model.load_unit_forces)) > 10.0
    sigma = np.array([0.5] * 5 + [2e-4] * 2)
    count = np.array([FORCE_COUNT] * 5 + [ANGLE_COUNT] * 2)
    tol = 4.0 * sigma / math.sqrt(N) + 0.5 * count
    for imp, expected in ((ERRORS, _expected(model, ERRORS)), (Imperfections(), _true_channels(model))):
        bench = Bench(model=model, imperfections=imp, sensors=RigSensors.from_file(seed=21))
        try:
            mean = _module_readings(bench, N).mean(axis=0)
        finally:
            bench.close()
        assert np.all(np.abs(mean - expected) < tol), (mean - expected, tol)
    assert np.all(np.abs(_expected(model, ERRORS) - _true_channels(model)) > 10 * tol)   # the errors show


def test_noise_free_sensors_read_exactly_the_transduced_value():
    """Without sim.yaml's sensor model the devices report gain * true + offset, rounded to their counts."""
    model = _loaded_model()
    bench = Bench(model=model, imperfections=ERRORS)
    try:
        reading = _module_readings(bench, 1)[0]
    finally:
        bench.close()
    count = np.array([FORCE_COUNT] * 5 + [ANGLE_COUNT] * 2)
    assert np.allclose(reading, np.round(_expected(model, ERRORS) / count) * count, rtol=0, atol=1e-9)


@pytest.fixture
def encoder_bench():
    bench = Bench(imperfections=ERRORS).start()
    try:
        yield bench
    finally:
        bench.close()


def test_encoder_offset_is_in_the_position_actual_value_until_homed(encoder_bench):
    """Each drive's 0x6064 (read over SDO, and in its TPDO on SYNC) minus the true actuator coordinate
    is its truth encoder offset to the count quantum (scale/2); without the truth it is 0."""
    bench = encoder_bench
    model = bench.model
    true_q = np.concatenate([model.actuator_positions, model.load_unit_positions])
    for drive, offset, q in zip(bench.rig.drives, ERRORS.encoder_offset, true_q):
        node = bench.drive_node(drive.node_id)
        reported = node.sdo[cia402.POSITION_ACTUAL].raw * drive.position_scale
        assert abs(reported - q - offset) <= 0.5 * drive.position_scale + 1e-15, drive.name
        assert not drive.homed
    bench.nmt(0x01)
    bench.expect(lambda m: m.arbitration_id == 0x705 and m.data[0] == 0x05, "operational")
    bench.sync()
    tpdo = bench.expect(lambda m: m.arbitration_id == 0x181, "TPDO of drive 1")
    position = struct.unpack_from("<i", bytes(tpdo.data), 2)[0] * bench.rig.drives[0].position_scale
    assert abs(position - true_q[0] - ERRORS.encoder_offset[0]) <= 0.5 * bench.rig.drives[0].position_scale + 1e-15
    ideal = Bench().start()
    try:
        drive = ideal.rig.drives[0]
        assert ideal.drive_node(1).sdo[cia402.POSITION_ACTUAL].raw == round(ideal.model.actuator_positions[0]
                                                                             / drive.position_scale)
        assert drive.homed
    finally:
        ideal.close()


def test_targets_are_in_the_drive_frame_so_its_own_position_holds_still(encoder_bench):
    """A drive enabled in CSP and commanded its own reported position asks the model for the true
    coordinate it stands at (to one count), not one encoder offset away."""
    bench = encoder_bench
    drive = bench.rig.drive("vsm_leg_2")
    node = bench.drive_node(drive.node_id)
    reported = node.sdo[cia402.POSITION_ACTUAL].raw
    node.sdo[cia402.TARGET_POSITION].raw = reported
    for cw in (0x06, 0x07, 0x0F):
        node.sdo[cia402.CONTROLWORD].raw = cw
    assert drive.power_stage_following
    q_true = bench.model.actuator_positions[1]
    assert abs(drive.position_target_m() - q_true) <= drive.position_scale
    assert abs(reported * drive.position_scale - q_true) > 0.9 * abs(ERRORS.encoder_offset[1])


def test_set_homed_references_the_counter_to_the_home_offset(encoder_bench):
    """The homing hook: with 0x607C = round(q_switch / scale) (home_offset_counts) and the spindle at the
    home switch q_switch, set_homed(q_switch) makes the position actual value the true coordinate to
    one count; the held position stays where the spindle is (the frame moves, not the spindle)."""
    bench = encoder_bench
    drive = bench.rig.drive("vsm_leg_1")
    q = float(bench.model.actuator_positions[0])
    bench.rig._read_model()
    hold_before = drive.position_target_m()                   # disabled: holds where it stands
    drive.home_offset_counts = round(q / drive.position_scale)
    drive.set_homed(q)
    assert drive.homed
    assert abs(drive.position_target_m() - hold_before) <= drive.position_scale
    node = bench.drive_node(drive.node_id)
    assert abs(node.sdo[cia402.POSITION_ACTUAL].raw * drive.position_scale - q) <= drive.position_scale
    # a non-zero home offset: the counter reads it at the switch
    drive.home_offset_counts = 1000
    drive.set_homed(q)
    bench.rig._read_model()
    assert node.sdo[cia402.POSITION_ACTUAL].raw == 1000


def test_fault_injected_encoder_offset_keeps_its_meaning_on_top(encoder_bench):
    """faults.encoder_offset (a slipped reading) adds to the power-up offset in the reported value."""
    bench = encoder_bench
    drive = bench.rig.drive("vsm_leg_3")
    drive.encoder_offset = 0.01
    bench.rig._read_model()
    reported = bench.drive_node(drive.node_id).sdo[cia402.POSITION_ACTUAL].raw * drive.position_scale
    q = bench.model.actuator_positions[2]
    assert abs(reported - q - ERRORS.encoder_offset[2] - 0.01) <= 0.5 * drive.position_scale + 1e-15
