"""The cycle's own cost against vsm_sim's rig on the virtual bus: the cycle thread's CPU time per
cycle reaches the cycle statistics, the snapshot and /diagnostics; the RPDOs the cycle packs into
its preallocated frames carry exactly its controlwords and targets. No timing is asserted (speed
is in bench/run driver); only that the figures exist, are consistent and come from this cycle."""
from __future__ import annotations

import math

import numpy as np
import pytest

from vsm_control.canbus.scaling import ScalingError
from vsm_control.driver.cycle_stats import timing_stats
from vsm_control.driver.diagnostics import build_diagnostics
from vsm_control.driver.rpdo_frames import RpdoFrame

from support.driver_harness import rig_and_driver


def test_cycle_cpu_time_is_recorded_per_cycle_and_reported():
    with rig_and_driver() as h:
        q0 = h.measured().actuator_positions.copy()
        samples = h.cycle.record_timing()
        h.command_toward(q0 + np.array([0.0005, -0.0005, 0.0]), lambda: len(samples.cpu) >= 300, "300 cycles")
        recorded = h.cycle.stop_recording()
        cpu = np.array(recorded.cpu)
        assert len(cpu) == len(recorded.period_errors) >= 300 and np.all(cpu > 0)   # one per cycle, all measured
        stats = timing_stats(recorded, h.cycle.period)
        assert 0 < stats["cycle_cpu_us_median"] <= stats["cycle_cpu_us_p99"] <= cpu.max() * 1e6
        assert math.isclose(stats["cycle_cpu_share_p99"], stats["cycle_cpu_us_p99"] * 1e-6 / h.cycle.period)
        # the always-on window behind /diagnostics holds the same kind of figure
        assert h.cycle.cpu_window.count >= len(cpu)
        snap = h.cycle.snapshot()
        median, p99, share = snap.cycle_cpu
        assert 0 < median <= p99 and math.isclose(share, p99 * 1e-6 / h.cycle.period)
        assert snap.sched_policy == "SCHED_OTHER"                  # config/can_bus.yaml: sched_fifo_priority 0
        bus = build_diagnostics(snap, h.cfg, h.bus.load, h.limits)[0]
        values = {kv.key: kv.value for kv in bus.values}
        assert float(values["cycle_cpu_us_p99"]) == round(p99, 1) and values["sched_policy"] == "SCHED_OTHER"


def test_preallocated_rpdo_frames_carry_the_cycle_controlwords_and_targets():
    with rig_and_driver() as h:
        q0 = h.measured().actuator_positions.copy()
        target = q0 + np.array([0.001, 0.0, -0.001])
        h.command_toward(target, lambda: np.allclose(h.measured().actuator_positions, target, atol=1.5e-6),
                         "the drives at the target")
        with h.cycle._lock:                         # between two cycles: frames and state of the last one
            for c, rpdo in zip(h.cycle._ctl, h.cycle._rpdo_frames):
                d = c.drive
                values = d.rpdo.decode(bytes(rpdo.frame.data))
                assert values[d.rpdo.position(0x6040)] == c.controlword
                assert values[d.rpdo.position(0x607A)] == round(c.setpoint / d.position_scale)
                assert rpdo.frame.arbitration_id == d.rpdo.cob_id and rpdo.frame.dlc == d.rpdo.dlc
            frames = [r.frame for r in h.cycle._rpdo_frames]
        h.wait_cycles(5)
        assert [r.frame for r in h.cycle._rpdo_frames] == frames      # the same objects, refilled
        assert all(a is b for a, b in zip(frames, (r.frame for r in h.cycle._rpdo_frames)))
        # a target its object cannot hold is refused with the reason, never wrapped
        load = h.cycle._load[0].drive
        spare = RpdoFrame(load.rpdo, load.position_scale, load.force_scale)
        for position, force in ((3000.0, 0.0), (math.nan, 0.0), (0.3, 1e6), (0.3, math.inf)):
            with pytest.raises(ScalingError):
                spare.fill(0x0F, position, force)
        frame = spare.fill(0x0F, 0.3, -120.0)
        values = load.rpdo.decode(bytes(frame.data))
        assert values[load.rpdo.position(0x607A)] == 300000
        assert values[load.rpdo.position(0x6071)] == round(-120.0 / load.force_scale)
