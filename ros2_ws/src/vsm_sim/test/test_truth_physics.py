"""Physics of a rig with a truth of its own (vsm_sim.truth): its equilibrium is the model built from
the truth (not from config/rig.yaml), one spring law per leg, dead volume reaching the end stops, and
the seal friction's force hysteresis of width 2F."""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from vsm_control.model import kinematics, quasistatic
from vsm_control.model.params import SpringParams, VSMParams, load_params
from vsm_control.model.stiffness import stiffness_matrix
from vsm_sim.physics import DynamicRig
from vsm_sim.quasistatic_rig import QuasiStaticRig
from vsm_sim.sim_config import load_sim_params
from vsm_sim.truth import Imperfections, load_truth

MODERATE = Path(__file__).resolve().parents[1] / "config" / "truth_moderate.yaml"
DT = 0.002
RK4_LIMIT = 2.78       # |lambda h| of RK4's stability region on the axes


def _per_leg_params(springs) -> VSMParams:
    return replace(load_params(), springs=tuple(springs))


def _leg_springs():
    """Leg 1 the rig.yaml spring, leg 2 with chamber a 5 % above, leg 3 with 10 % dead volume and
    chamber b 3 % below."""
    s = load_params().spring
    v0 = s.area * s.d0
    return (s,
            SpringParams(kappa=s.kappa, area=s.area, p0_a=1.05 * s.p0_a, p0_b=s.p0_b, V0_a=v0, V0_b=v0, d0=s.d0),
            SpringParams(kappa=s.kappa, area=s.area, p0_a=s.p0_a, p0_b=0.97 * s.p0_b, V0_a=1.1 * v0, V0_b=1.1 * v0,
                         d0=s.d0))


def _settle(rig, seconds: float, q_offset=(0.0, 0.0, 0.0), torque=(0.0, 0.0), enabled=(True,) * 5):
    rig.set_drives_enabled(list(enabled))
    rig.set_external_torque(torque)
    rig.set_actuator_targets(rig.actuator_positions + np.asarray(q_offset))
    for _ in range(int(seconds / DT)):
        rig.step(DT)
    return rig


def test_truth_rig_settles_in_the_equilibrium_of_the_model_built_from_the_truth():
    """truth_moderate.yaml (1 mm points, p0 +3/-2 %, 10 % dead volume, 10 N seal friction), loaded and
    displaced, settled (joint damping 1 Nms/rad only speeds that up): its pose is the model's forward
    solution with the TRUE parameters to within the bound left by the residual motion (the smooth
    friction F v/v_eps at the last velocities, through K^-1), its leg forces to 1e-6 N + that; the
    same solve with config/rig.yaml's parameters is off by more than 100 times that bound."""
    truth = load_truth(MODERATE)
    sim = load_sim_params(overrides={"end_effector": {"joint_damping": [1.0, 1.0]}})
    torque = np.array([0.3, -0.2])
    rig = _settle(DynamicRig(truth.params, sim, imperfections=truth.imperfections), 3.0,
                  q_offset=(0.002, -0.001, 0.004), torque=torque)
    _, jac, _ = kinematics.leg_geometry_scalar(truth.params, *rig.pose, False)
    qfd = np.array(jac) @ rig.pose_rates - rig.actuator_velocities
    friction_left = np.array(truth.imperfections.seal_friction) * np.abs(qfd) / sim.seal_friction_velocity
    k_min = np.min(np.linalg.eigvalsh(stiffness_matrix(truth.params, rig.pose, rig.actuator_positions)))
    bound = float(np.linalg.norm(np.array(jac).T @ friction_left)) / k_min + 1e-9       # [rad]
    assert np.max(np.abs(rig.equilibrium_residual())) < 1e-8
    true_model = quasistatic.solve_forward(truth.params, rig.actuator_positions, -torque)
    assert true_model.success
    assert np.max(np.abs(rig.pose - true_model.pose)) < bound
    assert np.max(np.abs(rig.leg_forces - true_model.leg_forces)) < 1e-6 + np.max(friction_left)
    ideal_model = quasistatic.solve_forward(load_params(), rig.actuator_positions, -torque)
    assert np.max(np.abs(rig.pose - ideal_model.pose)) > 100 * bound
    print(f"truth equilibrium: |pose - truth model| {np.max(np.abs(rig.pose - true_model.pose)):.2e} rad "
          f"(bound {bound:.1e}), |pose - rig.yaml model| {np.max(np.abs(rig.pose - ideal_model.pose)):.2e} rad")


def test_each_leg_has_its_own_spring_law():
    """Per-leg springs built directly: at home each leg sits at its own zero-force deflection; loaded
    and settled, each leg's force is its own law at its deflection (1e-9 N), its chamber pressures its
    own (1e-6 Pa), the rig is in equilibrium (1e-8 Nm), and legs 2 and 3 differ from the shared law
    by more than 1 N. The quasi-static rig (load unit braked) uses the same per-leg laws."""
    springs = _leg_springs()
    laws = [s.law for s in springs]
    params = _per_leg_params(springs)
    sim = load_sim_params(overrides={"end_effector": {"joint_damping": [1.0, 1.0]}})
    rig = DynamicRig(params, sim)
    q_f0 = np.array([law.deflection(0.0) for law in laws])
    assert np.allclose(rig.spring_deflections, q_f0, rtol=0, atol=1e-12)
    assert np.max(np.abs(rig.leg_forces)) < 1e-9 and np.ptp(q_f0) > 1e-4
    _settle(rig, 2.0, q_offset=(0.003, 0.001, -0.002), torque=(0.2, 0.1))
    q_f = rig.spring_deflections
    assert np.allclose(rig.leg_forces, [law.force(q) for law, q in zip(laws, q_f)], rtol=0, atol=1e-9)
    assert np.allclose(rig.chamber_pressures, [law.pressures(q) for law, q in zip(laws, q_f)], rtol=0, atol=1e-6)
    assert np.max(np.abs(rig.equilibrium_residual())) < 1e-8
    shared = np.array([laws[0].force(q) for q in q_f])
    assert abs(rig.leg_forces[0] - shared[0]) < 1e-9
    assert np.all(np.abs(rig.leg_forces[1:] - shared[1:]) > 1.0)
    qs = QuasiStaticRig(params)
    assert np.allclose(qs.actuator_positions, params.zero_pose_lengths - q_f0, rtol=0, atol=1e-12)
    qs.set_drives_enabled([True, True, True, False, False])
    qs.set_external_torque([0.3, -0.2])
    qs.set_actuator_targets(qs.actuator_positions + [0.002, -0.001, 0.0015])
    for _ in range(20):
        qs.step(DT)
    lengths = kinematics.leg_lengths(params, qs.pose)
    assert np.allclose(qs.leg_forces, [law.force(length - q) for law, length, q
                                       in zip(laws, lengths, qs.actuator_positions)], rtol=0, atol=1e-9)
    assert qs.equilibrium_residual() < 1e-9


@pytest.mark.parametrize("direction", [+1, -1], ids=["extended", "compressed"])
def test_dead_volume_lets_the_piston_reach_its_end_stop(direction):
    """30 % dead volume: the chambers stay open at q_f = +-d0, so a leg pulled (pushed) past d0 with
    the pose held by the braked load unit rests on its end stop. The leg force is then the gas force
    plus the stop's contact stiffness, F = F_gas(q_f) - k_stop (q_f -+ d0), to 1e-9 relative; the
    drive stalls at its force limit (the stop carries the rest), the integration stays stable."""
    base = load_params()
    v0 = 1.3 * base.spring.area * base.spring.d0
    params = base.derive({"spring": {"chamber_a": {"V0": v0}, "chamber_b": {"V0": v0}}})
    rig = DynamicRig(params)
    law, d0, k_stop = params.spring.law, params.spring.d0, rig.sim.end_stop_stiffness
    _settle(rig, 1.0, q_offset=(-direction * 1.1 * d0, 0.0, 0.0), enabled=(True, True, True, False, False))
    q_f = float(rig.spring_deflections[0])
    assert direction * q_f > d0                                   # on the stop
    assert -law.d_a < q_f < law.d_b                               # the chambers still have volume
    expected = law.force(q_f) - k_stop * (q_f - direction * d0)
    assert rig.leg_forces[0] == pytest.approx(expected, rel=1e-9)
    assert abs(rig.drive_forces[0]) == pytest.approx(rig.sim.vsm_drive.force_limit, rel=1e-6)
    assert abs(k_stop * (q_f - direction * d0)) > 100.0           # the stop carries a real share [N]
    assert rig.stability_number() < RK4_LIMIT


def _triangle_run(friction: float, speed: float, amplitude: float):
    """Actuator 1 driven in a slow triangle (+-amplitude at `speed`), the other two holding, the load
    unit braked (the pose held by its stiff legs): samples (q_f, dq_f/dt, leg force) of leg 1."""
    rig = DynamicRig(imperfections=Imperfections(seal_friction=(friction, 0.0, 0.0)))
    rig.set_drives_enabled([True, True, True, False, False])
    q0 = rig.actuator_positions
    period = 4.0 * amplitude / speed
    samples = []
    prev = float(rig.spring_deflections[0])
    for k in range(int(2.0 * period / DT)):
        phase = (k * DT / period) % 1.0
        tri = 4.0 * phase if phase < 0.25 else (2.0 - 4.0 * phase if phase < 0.75 else 4.0 * phase - 4.0)
        rig.set_actuator_targets(q0 + [amplitude * tri, 0.0, 0.0])
        rig.step(DT)
        q_f = float(rig.spring_deflections[0])
        samples.append((q_f, (q_f - prev) / DT, float(rig.leg_forces[0])))
        prev = q_f
    return rig, np.array(samples)


def _loop_width(rig, samples, speed: float):
    """Width of the force loop on the middle of the stroke (where |dq_f/dt| is within 10 % of the
    speed): the leg force with the piston compressing (dq_f/dt < 0) minus that with it extending, both
    branches interpolated linearly onto common q_f; returns (widths, the smallest |dq_f/dt| used, the
    interpolation error bound)."""
    s = samples[len(samples) // 2:]                          # second period: steady loop
    moving = np.abs(np.abs(s[:, 1]) - speed) < 0.1 * speed
    up = s[moving & (s[:, 1] > 0)]          # q_f rising: the piston extends, friction pulls
    down = s[moving & (s[:, 1] < 0)]        # q_f falling: the piston compresses, friction pushes
    up, down = up[np.argsort(up[:, 0])], down[np.argsort(down[:, 0])]
    lo, hi = max(up[0, 0], down[0, 0]), min(up[-1, 0], down[-1, 0])
    grid = np.linspace(lo, hi, 50)
    width = np.interp(grid, down[:, 0], down[:, 2]) - np.interp(grid, up[:, 0], up[:, 2])
    v_min = float(np.min(np.abs(np.concatenate([up[:, 1], down[:, 1]]))))
    # linear interpolation of the spring part errs by at most max|F''| h^2 / 8 on each branch
    law = rig.params.spring.law
    h = max(np.max(np.diff(up[:, 0])), np.max(np.diff(down[:, 0])))
    q = np.linspace(lo, hi, 200)
    f2 = np.max(np.abs(np.diff([law.force(v) for v in q], 2))) / (q[1] - q[0]) ** 2
    return width, v_min, 2.0 * f2 * h * h / 8.0


def test_seal_friction_shows_a_force_hysteresis_of_width_2F():
    """F = 10 N, 20 mm/s triangle of +-4 mm: where the piston moves at its full speed, the leg force
    with the piston extending (dq_f/dt > 0, friction pulls) is below the force with it compressing by
    2F tanh(v/v_eps) at the same deflection. So |width - 2F| <= 2F (1 - tanh(v_min/v_eps)) + the
    interpolation error of the spring part, v_min the slowest piston speed in the window. Without
    friction the loop closes to within the interpolation error (the same test fails on a
    frictionless rig)."""
    friction, speed, amplitude = 10.0, 0.02, 0.004
    rig, samples = _triangle_run(friction, speed, amplitude)
    width, v_min, interp = _loop_width(rig, samples, speed)
    v_eps = rig.sim.seal_friction_velocity
    tol = 2.0 * friction * (1.0 - math.tanh(v_min / v_eps)) + interp
    assert np.all(np.abs(width - 2.0 * friction) <= tol), (width.min(), width.max(), tol)
    assert tol < 0.05 * friction
    # the friction force is exactly -F tanh(v/v_eps) on top of the spring law, sample by sample
    law = rig.params.spring.law
    s = samples[len(samples) // 2:]
    fric = s[:, 2] - np.array([law.force(q) for q in s[:, 0]])
    assert np.max(np.abs(fric)) <= friction + 1e-9 and np.max(np.abs(fric)) > 0.99 * friction
    ideal, ideal_samples = _triangle_run(0.0, speed, amplitude)
    ideal_width, _, ideal_interp = _loop_width(ideal, ideal_samples, speed)
    assert np.max(np.abs(ideal_width)) <= ideal_interp
    print(f"hysteresis width {width.mean():.4f} N (2F = {2 * friction} N, tolerance {tol:.4f} N)")


def test_seal_friction_keeps_the_integrator_stable_at_the_largest_range():
    """20 N per leg (the top of the random-truth range) at rest, where the smooth friction's slope
    F/v_eps is steepest: max |lambda h| of the linearised dynamics stays inside RK4's region, with the
    load unit transparent and with it braked (its stiff legs holding)."""
    rig = DynamicRig(imperfections=Imperfections(seal_friction=(20.0, 20.0, 20.0)))
    rig.set_drives_enabled([True] * 5)
    transparent = rig.stability_number()
    rig.set_drives_enabled([True, True, True, False, False])
    braked = rig.stability_number()
    assert transparent < RK4_LIMIT and braked < RK4_LIMIT
    print(f"stability number with 20 N seal friction: {transparent:.2f} (load unit transparent), "
          f"{braked:.2f} (braked)")


def test_quasistatic_rig_refuses_seal_friction():
    with pytest.raises(ValueError, match="dynamic"):
        QuasiStaticRig(imperfections=Imperfections(seal_friction=(1.0, 0.0, 0.0)))
    QuasiStaticRig(imperfections=Imperfections(force_offset=(1.0,) * 5))     # other errors are not the model's
