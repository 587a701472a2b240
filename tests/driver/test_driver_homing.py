"""Homing (vsm_control.driver.homing) against vsm_sim's simulated drives on the in-process virtual bus:
the truth rig's power-up encoder offsets referenced away to the count quantum, un-homed drives
refused, the motion of homing inside the limits, absolute encoders never homed, a switch out of
reach faulting within the search distance. The simulator's true state is read in-process (h.model).
Units: m, N, s."""
from __future__ import annotations

import copy
import time

import numpy as np
import pytest

from vsm_control.canbus import cia402
from vsm_control.canbus.config import default_config_path, parse_bus_config
from vsm_control.config import load_yaml
from vsm_control.driver.homing import home_drives
from vsm_control.driver.messages import build_rig_state
from vsm_control.driver.states import DriverFault

from support.driver_harness import rig_and_driver

COUNT = 1e-6                 # [m] one position count (config/can_bus.yaml scaling.position)
DYNAMIC = {"cycle_period": 0.004}    # the dynamic rig model in the driver's process: a 4 ms cycle
DRIVES = ["vsm_leg_1", "vsm_leg_2", "vsm_leg_3", "load_leg_1", "load_leg_2"]


def _true_positions(h) -> np.ndarray:
    return np.concatenate([h.model.actuator_positions, h.model.load_unit_positions])


def _measured_positions(h) -> np.ndarray:
    m = h.measured()
    return np.concatenate([m.actuator_positions, m.load_positions])


def _bus_config(**homing):
    raw = copy.deepcopy(load_yaml(default_config_path()))
    raw["homing"].update(homing)
    return raw


def test_homing_references_the_truth_rigs_encoder_offsets_within_limits(truth, calibrated):
    offsets = np.array(truth.imperfections.encoder_offset)
    assert np.all(np.abs(offsets) >= 0.003)                 # the truth's counters start 3 mm off
    with rig_and_driver(enable=False, home=False, truth=truth, limits=calibrated, **DYNAMIC) as h:
        h.cycle.wait_feedback()
        # before homing: the counters are off by the truth's power-up offsets, nothing is referenced
        assert np.allclose(_measured_positions(h) - _true_positions(h), offsets, atol=2 * COUNT)
        assert build_rig_state(h.cycle.snapshot(), None).homed == [False] * 5
        forces = []
        h.cycle.cycle_listeners.append((1, lambda _: forces.append(
            np.concatenate([h.model.leg_forces, h.model.load_unit_forces]))))
        t0 = time.monotonic()
        results = home_drives(h.bus, h.cycle)
        elapsed = time.monotonic() - t0
        assert [r.name for r in results] == DRIVES and all(r.moved for r in results)
        print("homing on", truth.source.name, f"{elapsed:.2f} s:", "; ".join(r.describe() for r in results))
        assert h.cycle.state == "DISABLED"
        assert build_rig_state(h.cycle.snapshot(), None).homed == [True] * 5
        # after homing: the position actual values are the true actuator coordinates to the count
        # quantum, and each spindle stands at its switch (config/can_bus.yaml homing.switch_position)
        h.wait_cycles(3)
        assert np.max(np.abs(_measured_positions(h) - _true_positions(h))) <= COUNT
        switches = np.array([d.switch_position for d in h.cfg.drives])
        assert np.max(np.abs(_true_positions(h) - switches)) < 20 * COUNT
        # the motion stayed inside the homing bound (below the 500 N limit), the travel inside the search
        peak = float(np.max(np.abs(forces)))
        print(f"largest true leg force during homing {peak:.1f} N over {len(forces)} cycles")
        assert 0.0 < peak < h.limits.homing_max_force < h.limits.max_leg_force
        assert max(r.peak_force for r in results) < h.limits.homing_max_force
        assert all(0.0 < r.travel <= h.cfg.homing.search_distance for r in results)
        # every drive back in its mode of operation, switched off; then it may be enabled
        assert [d.mode for d in h.rig.drives] == [cia402.MODE_CSP] * 5
        assert h.sim_states() == [cia402.SWITCH_ON_DISABLED] * 5
        h.cycle.enable()
        assert h.cycle.state == "RUNNING"
        # a second activation finds every drive homed: nothing moves
        before = _true_positions(h)
        h.cycle.disable()
        again = home_drives(h.bus, h.cycle)
        assert not any(r.moved for r in again)
        assert np.max(np.abs(_true_positions(h) - before)) <= 2 * COUNT


def test_unhomed_incremental_drives_are_refused_with_the_reason(truth, calibrated):
    with rig_and_driver(enable=False, home=False, truth=truth, limits=calibrated, **DYNAMIC) as h:
        before = _true_positions(h)
        with pytest.raises(DriverFault, match="not homed: vsm_leg_1, vsm_leg_2, vsm_leg_3, load_leg_1, load_leg_2"):
            h.cycle.enable()
        assert h.cycle.state == "DISABLED"
        h.wait_cycles(20)
        assert h.sim_states() == [cia402.SWITCH_ON_DISABLED] * 5
        assert np.max(np.abs(_true_positions(h) - before)) <= COUNT
        assert build_rig_state(h.cycle.snapshot(), None).homed == [False] * 5


def test_absolute_position_sensing_skips_homing():
    cfg = parse_bus_config(_bus_config(position_sensing="absolute"), base_dir=default_config_path().parent)
    assert not any(d.incremental for d in cfg.drives)
    with rig_and_driver(enable=False, bus_config=cfg) as h:
        modes = []
        h.cycle.cycle_listeners.append((1, lambda _: modes.append([d.mode for d in h.rig.drives])))
        assert h.cycle.referenced == [True] * 5           # referenced from the start: nothing to ask
        assert home_drives(h.bus, h.cycle, force=True) == []
        h.cycle.enable()
        h.wait_cycles(10)
        assert h.cycle.state == "RUNNING"
        assert build_rig_state(h.cycle.snapshot(), None).homed == [True] * 5
        # no drive was ever put into homing mode, nor given homing parameters
        assert modes and all(m != cia402.MODE_HOMING for row in modes for m in row)
        assert all(d.home_offset_counts == 0 for d in h.rig.drives)


def test_a_switch_out_of_reach_faults_within_the_search_distance():
    cfg = parse_bus_config(_bus_config(), base_dir=default_config_path().parent)
    far = 0.300 + 2.0 * cfg.homing.search_distance          # the rig rests at 0.300 m: out of reach
    raw = _bus_config()
    raw["devices"][0]["homing"] = {"switch_position": far}
    cfg = parse_bus_config(raw, base_dir=default_config_path().parent)
    with rig_and_driver(enable=False, bus_config=cfg) as h:
        start = h.model.actuator_positions.copy()
        with pytest.raises(DriverFault, match="homing vsm_leg_1: no home switch within the search distance 8.00 mm"):
            home_drives(h.bus, h.cycle, force=True)
        assert h.cycle.state == "FAULT"
        h.wait_until(lambda: all(s in (cia402.SWITCH_ON_DISABLED, cia402.FAULT) for s in h.sim_states()),
                     what="drives off")
        travel = abs(h.model.actuator_positions[0] - start[0])
        assert cfg.homing.search_distance < travel < cfg.homing.search_distance + 1e-3   # stopped at the bound
        assert [d.mode for d in h.rig.drives] == [cia402.MODE_CSP] * 5
        assert h.cycle.referenced[0] is False
        with pytest.raises(DriverFault, match="not homed: vsm_leg_1"):
            h.cycle.recover()
