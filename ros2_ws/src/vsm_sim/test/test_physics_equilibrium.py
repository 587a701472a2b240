"""DynamicRig against the quasi-static model at rest: equilibrium residuals, the model's
geometry and spring law, energy conservation/balance (checks the Lagrangian terms) and the
stiffness identified the thesis 4.7 way (0.1 Nm per axis, inverted compliance) vs the model's K."""
from __future__ import annotations

import numpy as np
import pytest

from vsm_control.model import kinematics, params as model_params, quasistatic, spring
from vsm_control.model.stiffness import stiffness_matrix

from vsm_sim.physics import DynamicRig
from vsm_sim.sim_config import load_sim_params
from vsm_sim.validation import validation_params

DT = 0.002


def _settled_rig(q_offset, load=(0.0, 0.0), damping=1.0, seconds=2.0, params=None):
    """Rig with all drives enabled (load unit transparent) whose actuators moved by q_offset [m]
    and then settled. Extra joint damping only speeds the settling: a static equilibrium does not
    depend on it (zero velocity)."""
    sim = load_sim_params(overrides={"end_effector": {"joint_damping": [damping, damping]}})
    rig = DynamicRig(params, sim)
    rig.set_drives_enabled([True] * 5)
    rig.set_external_torque(load)
    rig.set_actuator_targets(rig.actuator_positions + np.asarray(q_offset))
    for _ in range(int(seconds / DT)):
        rig.step(DT)
    return rig


@pytest.mark.parametrize("q_offset,load", [
    ([0.002, -0.001, 0.004], (0.0, 0.0)),
    ([0.003, 0.003, 0.003], (0.3, -0.2)),
    ([-0.004, 0.002, -0.001], (-0.5, 0.4)),
])
def test_settled_state_is_the_quasi_static_equilibrium(q_offset, load):
    """After settling (delta = 1 Nms/rad: zeta ~ 0.5, residual motion e^-(t/0.03 s) ~ 0 after 2 s)
    the dynamic rig must sit at the quasi-static forward solution of its actual q_a and load (the
    rig takes the torque t applied on the end-effector, solve_forward the carried load f = -t):
    equilibrium residual |J^T tau - f| < 1e-8 Nm, pose within 1e-9 rad, forces within 1e-6 N
    (the solver converges to 1e-10 Nm; K ~ 70 Nm/rad turns that into ~1e-12 rad)."""
    rig = _settled_rig(q_offset, load)
    assert np.max(np.abs(rig.pose_rates)) < 1e-9
    assert np.max(np.abs(rig.equilibrium_residual())) < 1e-8
    sol = quasistatic.solve_forward(rig.params, rig.actuator_positions, -np.asarray(load))  # f = -t
    assert sol.success
    assert np.max(np.abs(rig.pose - sol.pose)) < 1e-9
    assert np.max(np.abs(rig.leg_forces - sol.leg_forces)) < 1e-6
    assert np.max(np.abs(rig.spring_deflections - sol.spring_deflections)) < 1e-10


def test_rig_uses_the_model_geometry_and_spring_law():
    """Leg lengths, spring deflections, forces and chamber pressures of the rig are those of
    vsm_control.model at the rig's pose (eq. 3.4, 3.16) to 1e-12 m / 1e-9 N / 1e-6 Pa."""
    rig = _settled_rig([0.002, -0.003, 0.004], (0.2, 0.1), seconds=0.3)
    p = rig.params
    lengths = kinematics.leg_lengths(p, rig.pose)
    assert np.allclose(rig.leg_lengths, lengths, rtol=0, atol=1e-12)
    q_f = lengths - rig.actuator_positions
    assert np.allclose(rig.spring_deflections, q_f, rtol=0, atol=1e-12)
    assert np.allclose(rig.leg_forces, spring.spring_force(p.spring, q_f), rtol=0, atol=1e-9)
    pa, pb = spring.chamber_pressures(p.spring, q_f)
    assert np.allclose(rig.chamber_pressures, np.column_stack([pa, pb]), rtol=0, atol=1e-6)


def test_home_state_is_unloaded_equilibrium():
    rig = DynamicRig()
    assert np.allclose(rig.pose, 0.0) and np.allclose(rig.leg_forces, 0.0, atol=1e-12)
    assert np.allclose(rig.actuator_positions, rig.params.zero_pose_lengths)
    assert np.allclose(rig.load_unit_positions, kinematics.load_unit_leg_lengths(rig.params.load_unit, [0.0, 0.0]))


def test_initial_equilibrium_from_actuator_positions_and_load():
    """Constructed from q_a and a load it starts at rest in that quasi-static equilibrium: one
    second of free motion moves it by less than 1e-9 rad."""
    p = model_params.load_params()
    q_a = p.zero_pose_lengths + [0.003, -0.002, 0.004]
    rig = DynamicRig(p, initial_actuator_positions=q_a, external_torque=(0.2, -0.1))
    pose0 = rig.pose
    rig.set_drives_enabled([True] * 5)
    for _ in range(500):
        rig.step(DT)
    assert np.max(np.abs(rig.pose - pose0)) < 1e-9


def _free_oscillation_rig(damping: float):
    """Thesis validation springs (d0 = 0.15 m, K ~ 5 Nm/rad), front actuator +15 % so the pitch sits
    near 0.5 rad where M_gamma_gamma(beta) varies; released from a 0.3/0.2 Nm deflection with the VSM
    drives braked and the load unit transparent: a free, conservative (damping 0) oscillation."""
    p = validation_params()
    sim = load_sim_params(overrides={"end_effector": {"joint_damping": [damping, damping]}})
    q_a = p.zero_pose_lengths * np.array([1.0, 1.0, 1.15])
    rig = DynamicRig(p, sim, initial_actuator_positions=q_a, external_torque=(0.3, -0.2))
    rig.set_drives_enabled([False, False, False, True, True])
    rig.set_external_torque((0.0, 0.0))
    return rig


def test_energy_is_conserved_without_damping():
    """Zero damping, drives braked: kinetic + spring energy sum(pV)/(kappa-1) must stay constant to
    1e-6 of the peak kinetic energy over 2 s (~6 periods of the ~3 Hz modes). RK4 at h = 1 ms and
    w ~ 20 rad/s loses ~(wh)^6/144 per step (measured: 1e-9 of it). Dropping the velocity-product
    terms of the configuration-dependent inertia M_gamma_gamma(beta) makes the drift 5e-3 of it."""
    rig = _free_oscillation_rig(0.0)
    e0 = rig.mechanical_energy()
    drift, ke_max = 0.0, 0.0
    for _ in range(1000):
        rig.step(DT)
        drift = max(drift, abs(rig.mechanical_energy() - e0))
        v = rig.pose_rates
        ke_max = max(ke_max, 0.5 * float(v @ rig.mass_matrix(rig.pose) @ v))
    assert ke_max > 5e-3                  # it really oscillates [J]
    assert drift < 1e-6 * ke_max


def test_energy_balance_with_joint_damping():
    """With delta = 0.05 Nms/rad: E(t) + integral of delta |x'|^2 dt = E(0) to 1e-3 of the dissipated
    energy (trapezoidal quadrature at 2 ms of a ~3 Hz signal: error ~ (w dt)^2/12 ~ 1e-4)."""
    rig = _free_oscillation_rig(0.05)
    delta = np.array(rig.sim.joint_damping)
    e0 = rig.mechanical_energy()
    p_prev = float(delta @ rig.pose_rates ** 2)
    dissipated = 0.0
    for _ in range(1500):
        rig.step(DT)
        p_now = float(delta @ rig.pose_rates ** 2)
        dissipated += 0.5 * (p_prev + p_now) * DT
        p_prev = p_now
    residual = rig.mechanical_energy() + dissipated - e0
    assert dissipated > 0.0
    assert abs(residual) < 1e-3 * dissipated


@pytest.mark.parametrize("q_offset", [[0.0, 0.0, 0.0], [0.004, 0.004, 0.004], [0.003, -0.002, 0.005]])
def test_identified_stiffness_matches_model_eigenvalues(q_offset):
    """Thesis 4.7 method on the dynamic model: from the settled state apply 0.1 Nm about the pitch,
    then about the roll axis (separate runs), settle, Phi[:, j] = dx / 0.1, K_id = Phi^-1.

    1. Against the same probe on the quasi-static model (solve_forward with the load): 1e-5 relative
       (settling residuals < 1e-9 rad on deflections of ~1.4 mrad) - the dynamics add no error.
    2. Against the eigenvalues of model.stiffness_matrix (eq. 3.18, K = -df/dx): 0.5 %. The finite
       probe measures a secant, off the tangent K by ~(dK/dx) dx / 2K; with 4 mm preload the springs
       stiffen ~9 %/mm and the probe moves the legs by ~0.08 mm, i.e. <= 0.3 % (measured 0.27 %)."""
    base = _settled_rig(q_offset, seconds=1.0)
    t_probe = 0.1
    cols = []
    for axis in range(2):
        rig = _settled_rig(q_offset, seconds=1.0)
        load = np.zeros(2)
        load[axis] = t_probe             # +0.1 Nm on the joint (the model's load torque f = -0.1 Nm)
        rig.set_external_torque(load)
        for _ in range(int(1.5 / DT)):
            rig.step(DT)
        cols.append((rig.pose - base.pose) / t_probe)
    k_id = np.linalg.inv(np.column_stack(cols))
    eig_id = np.linalg.eigvalsh(0.5 * (k_id + k_id.T))
    qs0 = quasistatic.solve_forward(base.params, base.actuator_positions)
    qs_cols = [(quasistatic.solve_forward(base.params, base.actuator_positions, -t_probe * e).pose - qs0.pose) / t_probe
               for e in np.eye(2)]
    k_secant = np.linalg.inv(np.column_stack(qs_cols))
    assert np.max(np.abs(k_id - k_secant)) < 1e-5 * np.max(np.abs(k_secant))
    eig_model = np.linalg.eigvalsh(stiffness_matrix(base.params, base.pose, base.actuator_positions))
    assert np.all(eig_model > 0)
    assert np.all(np.abs(eig_id / eig_model - 1.0) < 0.005)
