"""Benchmark of the dynamic rig model (vsm_sim.physics.DynamicRig) at the rig cycle rate.

Scenario: every drive enabled, the three VSM drives following 1 Hz sine targets (+-5 mm), the
load unit in force mode (the typical integration-test load), 2 ms steps (500 Hz cycle) with the
configured RK4 sub-steps. Figures:
  sim.realtime_factor   simulated time / wall time (> 1 = faster than real time)
  sim.steps_per_s       2 ms cycle steps per wall-clock second
  sim.step_us_median / sim.step_us_p99   wall time of one cycle step [us]
  sim.substeps          RK4 sub-steps per cycle
  sim.truth_step_us_median / sim.truth_step_us_p99   the same cycle step of the rig built from
                        vsm_sim's config/truth_moderate.yaml (moved attachment points, dead volume,
                        10 N seal friction per leg): the cost of a rig that is not the model
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

_REPO = Path(__file__).resolve().parents[1]
for _pkg in ("ros2_ws/src/vsm_control", "ros2_ws/src/vsm_sim"):
    if str(_REPO / _pkg) not in sys.path:
        sys.path.insert(0, str(_REPO / _pkg))

from common import time_calls  # noqa: E402

from vsm_sim.physics import DynamicRig  # noqa: E402
from vsm_sim.truth import load_truth  # noqa: E402

TRUTH_FILE = _REPO / "ros2_ws/src/vsm_sim/config/truth_moderate.yaml"

SIM_SECONDS = 4.0
AMPLITUDE = 0.005      # [m]
FREQUENCY = 1.0        # [Hz]


def _make_rig(truth=None) -> DynamicRig:
    rig = DynamicRig() if truth is None else DynamicRig(truth.params, imperfections=truth.imperfections)
    rig.set_drives_enabled([True] * 5)
    rig.set_load_unit_targets([5.0, -5.0], "force")
    return rig


def _cycle(rig: DynamicRig):
    """The benchmark's cycle k: sine targets, one 2 ms step."""
    dt = rig.sim.cycle_time
    q0 = rig.actuator_positions
    phases = (0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0)

    def cycle(k: int) -> None:
        t = k * dt
        rig.set_actuator_targets([q0[i] + AMPLITUDE * math.sin(2.0 * math.pi * FREQUENCY * t + phases[i])
                                  for i in range(3)])
        rig.step(dt)

    return cycle


def run() -> dict:
    rig = _make_rig()
    dt = rig.sim.cycle_time
    cycle = _cycle(rig)
    n_steps = int(round(SIM_SECONDS / dt))

    t0 = time.perf_counter()
    for k in range(n_steps):
        cycle(k)
    wall = time.perf_counter() - t0

    counter = iter(range(n_steps, 10 * n_steps))
    stats = time_calls(lambda: cycle(next(counter)), repeats=1000)
    truth_cycle = _cycle(_make_rig(load_truth(TRUTH_FILE)))
    truth_counter = iter(range(10 * n_steps))
    truth_stats = time_calls(lambda: truth_cycle(next(truth_counter)), repeats=1000)
    return {
        "sim.realtime_factor": SIM_SECONDS / wall,
        "sim.steps_per_s": n_steps / wall,
        "sim.step_us_median": stats["median_us"],
        "sim.step_us_p99": stats["p99_us"],
        "sim.substeps": rig.sim.substeps,
        "sim.truth_step_us_median": truth_stats["median_us"],
        "sim.truth_step_us_p99": truth_stats["p99_us"],
    }


if __name__ == "__main__":
    for key, value in run().items():
        print(f"{key:28s} {value:.4g}")
