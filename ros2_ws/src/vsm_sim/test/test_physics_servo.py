"""Spindle-drive servo of vsm_sim.physics.DynamicRig: finite bandwidth, velocity and force limits,
brake on disable, and the integrator at the rig's cycle rate.

The servo model (physics.py): q'' = w_v (sat_v(w_p (q_target - q)) - q'), force-limited
|F_drive| <= force_limit, load rejected up to that limit; w_p, w_v chosen so that the closed loop
is -3 dB at position_bandwidth_hz.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from vsm_sim.physics import DynamicRig, SimulationDiverged
from vsm_sim.sim_config import load_sim_params

DT = 0.002  # rig cycle [s]


def _rig(**overrides) -> DynamicRig:
    rig = DynamicRig(sim=load_sim_params(overrides=overrides or None))
    rig.set_drives_enabled([True] * 5)           # load unit in force mode, 0 N: transparent
    return rig


def _run(rig: DynamicRig, seconds: float, targets=None):
    n = int(round(seconds / DT))
    for k in range(n):
        if targets is not None:
            rig.set_actuator_targets(targets(rig.time))
        rig.step(DT)


def test_position_bandwidth_is_minus_3db_at_configured_frequency():
    """Sine target (0.2 mm, well inside the velocity and force limits) at the configured bandwidth:
    the steady amplitude ratio must be 1/sqrt(2). Tolerance 2 %: the 2 ms zero-order hold of the
    target costs sinc(pi f T) = 0.9985 at 15 Hz and the leg-load coupling is rejected by the drive,
    so the analytic value is met to ~0.2 %; 2 % still fails a loop 10 % off in bandwidth."""
    rig = _rig()
    f = rig.sim.vsm_drive.position_bandwidth_hz
    q0 = rig.actuator_positions
    amp = 2e-4
    target = lambda t: q0 + np.array([0.0, 0.0, amp * math.sin(2 * math.pi * f * t)])  # noqa: E731
    _run(rig, 0.4, target)                       # transient decays with w_p ~ 73 1/s
    ts, qs = [], []
    n_per = int(round(1.0 / f / DT * 6))         # fit over ~6 periods
    for _ in range(n_per):
        rig.set_actuator_targets(target(rig.time))
        rig.step(DT)
        ts.append(rig.time)
        qs.append(rig.actuator_positions[2] - q0[2])
    ts = np.array(ts)
    basis = np.column_stack([np.sin(2 * math.pi * f * ts), np.cos(2 * math.pi * f * ts), np.ones_like(ts)])
    coef, *_ = np.linalg.lstsq(basis, np.array(qs), rcond=None)
    ratio = math.hypot(coef[0], coef[1]) / amp
    assert ratio == pytest.approx(1.0 / math.sqrt(2.0), rel=0.02)


def test_low_frequency_tracking_and_ramp_lag():
    """A slow ramp (5 mm/s) is followed with the type-1 loop's constant lag v / w_p (the cascade
    q'' = w_v (w_p e - q') has e = v / w_p at constant speed). The target is a 2 ms staircase,
    i.e. the ramp delayed by DT/2 on average, so the lag behind the last held target is
    v / w_p - v DT / 2; checked to 1 %."""
    rig = _rig()
    q0 = rig.actuator_positions
    v = 0.005
    _run(rig, 0.5, lambda t: q0 + np.array([0.0, 0.0, v * t]))
    lag = (q0[2] + v * (rig.time - DT)) - rig.actuator_positions[2]   # target was set before the step
    w_p, _ = rig.sim.vsm_drive.loop_gains()
    assert lag == pytest.approx(v / w_p - v * DT / 2, rel=0.01)


def test_velocity_limit_on_large_step():
    """A 30 mm step saturates the velocity command: the nut speed never exceeds velocity_limit
    (first-order velocity loop: no overshoot) and reaches it to 0.1 %; the move then takes about
    distance / v_max (checked to 10 %: acceleration and the exponential tail add ~1/w_p)."""
    rig = _rig()
    vmax = rig.sim.vsm_drive.velocity_limit
    q0 = rig.actuator_positions
    step = 0.03
    rig.set_actuator_targets(q0 + [0.0, 0.0, step])
    speeds, t_reach = [], None
    for _ in range(int(0.6 / DT)):
        rig.step(DT)
        speeds.append(rig.actuator_velocities[2])
        if t_reach is None and rig.actuator_positions[2] >= q0[2] + 0.95 * step:
            t_reach = rig.time
    assert max(speeds) <= vmax * (1 + 1e-9)
    assert max(speeds) >= 0.999 * vmax
    assert t_reach == pytest.approx(0.95 * step / vmax, rel=0.10)


def test_force_limit_stalls_drive_against_its_spring():
    """The load unit holds the pose (position mode) and the front drive is told to extend 10 mm,
    which needs ~300 N of spring force. With force_limit 150 N the drive stalls where the spring
    force equals the limit: steady leg force 150 N (to 0.5 N), the nut short of its target by
    more than 2 mm, and the drive never commands more than the limit."""
    rig = _rig(vsm_drives={"force_limit": 150.0})
    rig.set_load_unit_targets(rig.load_unit_positions, "position")
    q0 = rig.actuator_positions
    rig.set_actuator_targets(q0 + [0.0, 0.0, 0.010])
    peak = 0.0
    for _ in range(int(1.5 / DT)):
        rig.step(DT)
        peak = max(peak, abs(rig.drive_forces[2]))
    assert peak <= 150.0 * (1 + 1e-12)
    # the spring pushes (compressed), i.e. positive leg force
    assert rig.leg_forces[2] == pytest.approx(150.0, abs=0.5)
    assert rig.actuator_positions[2] < q0[2] + 0.010 - 0.002
    assert abs(rig.actuator_velocities[2]) < 1e-4


def test_overload_backdrives_the_spindle():
    """Ball screw, force limit 150 N: when the load unit then pushes the front leg's spring past the
    limit, the nut is driven back (q_a decreases) and the leg force stays at the limit (0.5 N)."""
    rig = _rig(vsm_drives={"force_limit": 150.0})
    rig.set_load_unit_targets(rig.load_unit_positions, "position")
    q0 = rig.actuator_positions
    rig.set_actuator_targets(q0 + [0.0, 0.0, 0.006])      # ~95 N: inside the limit
    _run(rig, 1.0)
    q_before = rig.actuator_positions[2]
    # pitch the end-effector to -0.12 rad with the load unit: the front leg gets ~7 mm shorter
    rig.set_actuator_targets(rig.actuator_positions)
    lu = rig.params.load_unit
    from vsm_control.model import kinematics
    rig.set_load_unit_targets(kinematics.load_unit_leg_lengths(lu, [-0.12, 0.0]), "position")
    _run(rig, 1.5)
    assert rig.actuator_positions[2] < q_before - 1e-3
    assert rig.leg_forces[2] == pytest.approx(150.0, abs=0.5)


def test_disabled_drive_brakes_and_holds():
    """A disabled drive holds its nut exactly (brake), whatever its target or load."""
    rig = _rig()
    q0 = rig.actuator_positions
    rig.set_drives_enabled([True, True, False, True, True])
    rig.set_actuator_targets(q0 + [0.004, 0.0, 0.01])
    _run(rig, 0.5)
    assert rig.actuator_positions[2] == q0[2]
    assert rig.actuator_velocities[2] == 0.0
    assert rig.actuator_positions[0] == pytest.approx(q0[0] + 0.004, abs=1e-6)


def test_integrator_stable_and_converged_at_cycle_rate():
    """Stiffest operating state: load unit holding (k = 2e6 N/m legs) and springs at 85 % of their
    stroke. The linearised max |lambda h| at the configured sub-step must stay below 2.0 (RK4 is
    stable below 2.78; margin for states not visited here), and the trajectory at 2 sub-steps per
    cycle must agree with 8 sub-steps to 1e-6 rad / 0.05 N over a 0.3 s transient (RK4 error
    ~ h^4: a 16x smaller error at 8 sub-steps, so the difference bounds the error of the default)."""
    def scenario(substeps):
        rig = _rig(integrator={"substeps": substeps})
        rig.set_load_unit_targets(rig.load_unit_positions, "position")
        d = 0.85 * rig.params.spring.d0
        rig.set_actuator_targets(rig.actuator_positions + [d, d, d])
        _run(rig, 0.6)
        rig.set_load_unit_targets(rig.load_unit_positions + [0.002, -0.001], "position")
        _run(rig, 0.3)
        return rig
    coarse = scenario(2)
    fine = scenario(8)
    assert coarse.stability_number() < 2.0
    assert np.max(np.abs(coarse.pose - fine.pose)) < 1e-6
    assert np.max(np.abs(coarse.leg_forces - fine.leg_forces)) < 0.05
    assert np.max(np.abs(coarse.load_unit_forces - fine.load_unit_forces)) < 0.05


def test_too_coarse_step_is_detected_as_divergence():
    """The same stiff state at one 8 ms RK4 step per cycle has |lambda h| > 2.78: the rig must refuse
    with SimulationDiverged and keep its previous state (the check can fail)."""
    rig = _rig(integrator={"substeps": 1, "cycle_time": 0.008})
    rig.set_load_unit_targets(rig.load_unit_positions, "position")
    assert rig.stability_number() > 2.78
    rig.set_load_unit_targets(rig.load_unit_positions + [0.002, -0.001], "position")
    before = rig.pose.copy()
    with pytest.raises(SimulationDiverged):
        for _ in range(200):
            before = rig.pose.copy()
            t_before = rig.time
            rig.step(0.008)
    assert np.array_equal(rig.pose, before)
    assert rig.time == t_before
