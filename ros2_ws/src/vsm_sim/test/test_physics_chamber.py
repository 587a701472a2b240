"""Chamber models of the pneumatic springs in vsm_sim.physics: 'adiabatic' (thesis eq. 3.15/3.16,
pressure a function of the piston position) and 'thermal' (closed chambers with heat exchange,
one temperature state per chamber, dT/dt = -(kappa-1) T V'/V + (T_wall - T)/tau)."""
from __future__ import annotations

import numpy as np
import pytest

from vsm_sim.physics import DynamicRig
from vsm_sim.sim_config import load_sim_params

DT = 0.002


def _front_leg_loaded(chamber_model: str, tau: float, ramp_s: float, hold_s: float) -> DynamicRig:
    """Load unit braked (pose held), front actuator extended 6 mm in `ramp_s`, then held `hold_s`."""
    sim = load_sim_params(overrides={"springs": {"chamber_model": chamber_model, "thermal_time_constant": tau}})
    rig = DynamicRig(sim=sim)
    rig.set_drives_enabled([True, True, True, False, False])
    q0 = rig.actuator_positions
    n = int(round(ramp_s / DT))
    for k in range(n):
        rig.set_actuator_targets(q0 + [0.0, 0.0, 0.006 * (k + 1) / n])
        rig.step(DT)
    for _ in range(int(round(hold_s / DT))):
        rig.step(DT)
    return rig


def test_thermal_model_without_heat_exchange_is_adiabatic():
    """tau = 1e9 s: the thermal chamber states integrate the isentropic law; forces agree with the
    adiabatic model to 1e-7 relative (RK4 on a smooth 0.3 s ramp)."""
    adiabatic = _front_leg_loaded("adiabatic", 2.0, 0.3, 0.2)
    thermal = _front_leg_loaded("thermal", 1e9, 0.3, 0.2)
    assert np.allclose(thermal.leg_forces, adiabatic.leg_forces, rtol=1e-7, atol=1e-9)
    assert np.allclose(thermal.chamber_pressures, adiabatic.chamber_pressures, rtol=1e-7)


def test_fast_heat_exchange_gives_the_isothermal_law():
    """tau = 20 ms against a 1 s ramp and 0.5 s hold (25 tau): the gas is back at wall temperature,
    so p = p0 d/l (isothermal, Boyle) to 1e-6 relative, and the force is clearly below the adiabatic
    eq. 3.16 (kappa = 1.4 stiffens the compressed chamber: here by > 20 %)."""
    rig = _front_leg_loaded("thermal", 0.02, 1.0, 0.5)
    law = rig.params.spring.law
    q_f = rig.spring_deflections[2]
    p_iso = np.array([law.p0_a * law.d_a / (law.d_a + q_f), law.p0_b * law.d_b / (law.d_b - q_f)])
    assert np.allclose(rig.chamber_pressures[2], p_iso, rtol=1e-6)
    f_iso = rig.params.spring.area * (p_iso[0] - p_iso[1])
    assert rig.leg_forces[2] == pytest.approx(f_iso, rel=1e-6)
    assert rig.leg_forces[2] < 0.8 * law.force(q_f)


def test_thermal_model_relaxes_after_a_fast_move():
    """A fast 6 mm move (0.1 s, then 0.1 s for the servo to settle) with tau = 0.5 s: the force is
    still near the adiabatic value, then relaxes towards the isothermal one with the time constant
    tau: once the piston stands still the force is linear in the chamber temperatures, which decay
    as e^(-t/tau), so the drop after one tau is 63.2 % of the total (to 2 %: the braked load unit's
    leg compliance still lets the piston creep by a few um)."""
    tau = 0.5
    rig = _front_leg_loaded("thermal", tau, 0.1, 0.1)
    law = rig.params.spring.law
    q_f = rig.spring_deflections[2]
    f_start = rig.leg_forces[2]
    assert f_start > 0.85 * law.force(q_f)
    for _ in range(int(round(tau / DT))):
        rig.step(DT)
    f_tau = rig.leg_forces[2]
    q_f = rig.spring_deflections[2]
    area = rig.params.spring.area
    f_iso = area * (law.p0_a * law.d_a / (law.d_a + q_f) - law.p0_b * law.d_b / (law.d_b - q_f))
    assert (f_start - f_tau) / (f_start - f_iso) == pytest.approx(1 - np.exp(-1.0), rel=0.02)


def test_energy_is_defined_for_the_adiabatic_model_only():
    rig = DynamicRig(sim=load_sim_params(overrides={"springs": {"chamber_model": "thermal"}}))
    with pytest.raises(ValueError, match="adiabatic"):
        rig.mechanical_energy()


def test_unknown_chamber_model_is_rejected():
    with pytest.raises(ValueError, match="chamber_model"):
        load_sim_params(overrides={"springs": {"chamber_model": "isothermal"}})
