"""The load unit's force ramp (config/driver.yaml load_drives.force_rate_limit) against the dynamic
rig (vsm_sim DynamicRig): the soft limits check the static equilibrium a load leads to, so the free
ankle's dynamic peak on the way there must stay close to it. Leg forces [N], rates [N/s], times [s].
"""
from __future__ import annotations

import numpy as np
import pytest

from vsm_control.driver.safety import load_safety_limits
from vsm_control.model import quasistatic
from vsm_control.model.params import load_params
from vsm_sim.physics import DynamicRig

CYCLE = 0.01            # [s] the driver's cycle (bridge period of the simulated system)
SUBSTEPS = 10           # model steps per cycle
SETTLE = 0.5            # [s] at rest before the load is applied
RUN = 3.0               # [s] ramp and settling
OVERSHOOT_MAX = 0.08    # [-] peak above the static equilibrium at the configured rate
FAST_FACTOR = 8.0       # a rate this much faster overshoots visibly (the test can fail)


def _peak_and_static(params, q_a, target, rate: float) -> tuple[float, float]:
    """Largest |F_i| during a ramp of the load-unit leg forces to `target` at `rate`, and |F| at the end."""
    rig = DynamicRig(params=params, initial_actuator_positions=q_a)
    rig.set_drives_enabled(np.ones(5, dtype=bool))
    rig.set_actuator_targets(q_a)
    rig.set_load_unit_targets(rig.load_unit_positions.copy(), "position")
    for _ in range(round(SETTLE / CYCLE)):
        rig.step(CYCLE)
    setpoint = rig.load_unit_forces.copy()
    target = np.asarray(target, dtype=float)
    peak = 0.0
    for _ in range(round(RUN / CYCLE)):
        setpoint = setpoint + np.clip(target - setpoint, -rate * CYCLE, rate * CYCLE)
        rig.set_load_unit_targets(setpoint, "force")
        for _ in range(SUBSTEPS):
            rig.step(CYCLE / SUBSTEPS)
            peak = max(peak, float(np.max(np.abs(rig.leg_forces))))
    return peak, float(np.max(np.abs(rig.leg_forces)))


@pytest.mark.parametrize("target", [(150.0, -150.0), (300.0, 250.0)])
def test_the_configured_force_ramp_keeps_the_free_ankle_near_its_static_equilibrium(target):
    params = load_params()
    rate = load_safety_limits().load_force_rate_limit
    q_a = quasistatic.solve_inverse(params, (0.0, 0.0), (0.0, 0.0), objective="min_energy").actuator_lengths
    peak, static = _peak_and_static(params, q_a, target, rate)
    print(f"load {target} N at {rate:g} N/s: peak {peak:.1f} N, static {static:.1f} N")
    assert peak <= (1.0 + OVERSHOOT_MAX) * static
    fast_peak, fast_static = _peak_and_static(params, q_a, target, FAST_FACTOR * rate)
    print(f"  at {FAST_FACTOR * rate:g} N/s: peak {fast_peak:.1f} N, static {fast_static:.1f} N")
    assert fast_peak > (1.0 + 2 * OVERSHOOT_MAX) * fast_static
