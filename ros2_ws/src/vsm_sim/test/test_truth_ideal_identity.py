"""Without a truth file the simulated rig is bit-identical to the rig before truth files existed.

`ideal_scenario()` drives the dynamic rig (adiabatic and thermal chambers), the quasi-static rig,
the sensor models and the simulated devices' count conversion through a fixed script.
`data/ideal_rig_golden.npz` is its output recorded with the code of commit ee6d760 (before truth
files; the sim.yaml loaders were then imported from vsm_sim.physics); the test replays the script on
today's code and demands equality to the bit (np.array_equal, no tolerance) for everything the
simulator computes itself. The quasi-static rig's states come from the model's forward solver
(vsm_control.model.quasistatic), whose arithmetic was reorganised since (the package split, per-leg
springs): those agree within QUASISTATIC_TOL, far below any physical resolution. Re-record (only for an
intended change of the ideal rig's arithmetic, and say so in the commit):

    python ros2_ws/src/vsm_sim/test/test_truth_ideal_identity.py \\
        --write ros2_ws/src/vsm_sim/test/data/ideal_rig_golden.npz
"""
from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

import can
import numpy as np

from vsm_control.canbus.config import load_bus_config
from vsm_sim.devices import SimRig
from vsm_sim.physics import DynamicRig
from vsm_sim.sim_config import load_sim_params
from vsm_sim.quasistatic_rig import QuasiStaticRig
from vsm_sim.sensors import RigSensors

GOLDEN = Path(__file__).parent / "data" / "ideal_rig_golden.npz"
DT = 0.002
STEPS = 150
# [m, rad, N] the model's reorganised forward solve against ee6d760's: round-off level (8e-13 seen)
QUASISTATIC_TOL = 1e-10


def _dynamic_run(sim) -> dict[str, np.ndarray]:
    rig = DynamicRig(sim=sim)
    sensors = RigSensors.from_file(seed=5)
    rig.set_drives_enabled([True] * 5)
    rig.set_load_unit_targets([8.0, -6.0], "force")
    rig.set_external_torque([0.2, -0.1])
    q0 = rig.actuator_positions
    rows, readings = [], []
    for k in range(STEPS):
        t = k * DT
        rig.set_actuator_targets([q0[i] + 0.004 * math.sin(2.0 * math.pi * 2.0 * t + 2.0 * i) for i in range(3)])
        rig.step(DT)
        rows.append(np.concatenate([rig.pose, rig.pose_rates, rig.actuator_positions, rig.actuator_velocities,
                                    rig.leg_forces, rig.load_unit_positions, rig.load_unit_forces,
                                    rig.chamber_pressures.ravel(), rig.drive_forces]))
        r = sensors.read(rig)
        readings.append(np.concatenate([r.leg_forces, r.load_unit_forces, r.pose, r.actuator_positions,
                                        r.load_unit_positions]))
    return {"state": np.array(rows), "readings": np.array(readings)}


def _quasistatic_run() -> np.ndarray:
    rig = QuasiStaticRig()
    rig.set_drives_enabled([True] * 5)
    rig.set_external_torque([0.4, -0.3])
    q0 = rig.actuator_positions
    rows = []
    for k in range(40):
        if k == 20:
            rig.set_load_unit_targets([15.0, -10.0], "force")
        rig.set_actuator_targets(q0 + 0.003 * np.array([1.0, -0.5, 0.25]) * (1 + k % 3))
        rig.step(DT)
        rows.append(np.concatenate([rig.pose, rig.actuator_positions, rig.leg_forces, rig.load_unit_positions,
                                    rig.load_unit_forces]))
    return np.array(rows)


def _device_run() -> np.ndarray:
    """The devices' count conversion of the rig's state (no bus traffic: SimRig is not started)."""
    channel = f"vsm-golden-{os.getpid()}"
    cfg = load_bus_config().with_overrides(channel=channel)
    model = QuasiStaticRig()
    model.set_drives_enabled([True] * 5)
    model.set_external_torque([0.5, 0.25])
    rig = SimRig(cfg, model, bus=can.Bus(interface="virtual", channel=channel),
                 sensors=RigSensors.from_file(seed=9))
    rows = []
    try:
        for k in range(20):
            model.set_actuator_targets(model.actuator_positions + 1e-4 * (k % 4))
            model.step(DT)
            rig.module.sample(rig._read_model())
            rows.append([*(d.position_counts for d in rig.drives), *(d.velocity_counts for d in rig.drives),
                         *(d.torque_actual_counts for d in rig.drives),
                         *(rig.module.counts[s] for s in sorted(rig.module.counts)),
                         *(rig.module.status[s] for s in sorted(rig.module.status))])
    finally:
        rig.network.bus.shutdown()
    return np.array(rows, dtype=np.int64)


def ideal_scenario() -> dict[str, np.ndarray]:
    adiabatic = _dynamic_run(load_sim_params())
    thermal = _dynamic_run(load_sim_params(overrides={"springs": {"chamber_model": "thermal"}}))
    return {"dynamic_state": adiabatic["state"], "dynamic_readings": adiabatic["readings"],
            "thermal_state": thermal["state"], "quasistatic": _quasistatic_run(), "devices": _device_run()}


def test_ideal_rig_is_bit_identical_to_the_recorded_one():
    """Every recorded array equal to the bit: dynamic rig states (150 steps, adiabatic and thermal),
    seeded sensor readings, device counts; the quasi-static states (the model's solve) within
    QUASISTATIC_TOL."""
    golden = np.load(GOLDEN)
    now = ideal_scenario()
    assert set(golden.files) == set(now)
    for name, value in now.items():
        assert value.shape == golden[name].shape, name
        diff = np.max(np.abs(value - golden[name]))
        if name == "quasistatic":
            assert diff <= QUASISTATIC_TOL, f"{name}: max diff {diff}"
        else:
            assert np.array_equal(value, golden[name]), f"{name}: max diff {diff}"
    # the scenario is not trivial: the rig moved and carried load
    assert np.ptp(now["dynamic_state"][:, 0]) > 1e-4 and np.max(np.abs(now["dynamic_state"][:, 10:13])) > 1.0


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--write", required=True, type=Path)
    args = ap.parse_args()
    args.write.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.write, **ideal_scenario())
    print(f"wrote {args.write}")
