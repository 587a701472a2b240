"""The quasi-static rig model (the RigModel stand-in behind the simulated devices): static
equilibrium J†ᵀτ + J†_luᵀτ_lu + τ_ext = 0 after every step, agreement with the model library's
forward solve, drive velocity limits, braked drives holding."""
from __future__ import annotations

import numpy as np
import pytest

from vsm_control.model import kinematics, quasistatic
from vsm_control.model.params import load_params
from vsm_sim.quasistatic_rig import QuasiStaticRig

DT = 0.002


@pytest.fixture(scope="module")
def params():
    return load_params()


def test_home_state_is_unloaded(params):
    rig = QuasiStaticRig(params)
    assert np.allclose(rig.pose, 0.0) and np.allclose(rig.leg_forces, 0.0, atol=1e-9)
    assert np.allclose(rig.actuator_positions, params.zero_pose_lengths, atol=1e-12)
    assert rig.equilibrium_residual() < 1e-9


def test_braked_load_unit_holds_the_pose_and_carries_the_springs(params):
    rig = QuasiStaticRig(params)
    rig.set_drives_enabled([True, True, True, False, False])
    target = rig.actuator_positions + np.array([0.004, -0.002, 0.001])
    rig.set_actuator_targets(target)
    for _ in range(200):
        rig.step(DT)
    assert np.allclose(rig.actuator_positions, target, atol=1e-12)
    assert np.allclose(rig.pose, 0.0, atol=1e-12)                 # rigid braked legs
    lengths = kinematics.leg_lengths(params, rig.pose)
    assert np.allclose(rig.leg_forces, [params.spring.law.force(length - q) for length, q in zip(lengths, target)])
    assert rig.equilibrium_residual() < 1e-9


def test_velocity_limit_and_braked_drive(params):
    rig = QuasiStaticRig(params, vsm_velocity_limit=0.05, load_velocity_limit=0.05)
    q0 = rig.actuator_positions
    rig.set_drives_enabled([True, False, True, False, False])
    rig.set_actuator_targets(q0 + 0.01)
    rig.step(DT)
    assert np.allclose(rig.actuator_positions - q0, [0.05 * DT, 0.0, 0.05 * DT], atol=1e-15)
    assert np.allclose(rig.actuator_velocities, [0.05, 0.0, 0.05])


def test_force_mode_matches_the_forward_solve(params):
    rig = QuasiStaticRig(params)
    rig.set_drives_enabled([True] * 5)
    forces = np.array([80.0, 40.0])                             # load legs push [N]
    rig.set_load_unit_targets(forces, "force")
    rig.step(DT)
    assert np.allclose(rig.load_unit_forces, forces)
    # Same equilibrium from the model library directly, with the load the VSM carries.
    load = -(kinematics.load_unit_jacobian(params.load_unit, rig.pose).T @ forces)
    sol = quasistatic.solve_forward(params, rig.actuator_positions, load, x0=rig.pose)
    assert sol.success
    assert np.allclose(sol.pose, rig.pose, atol=1e-9)
    assert rig.equilibrium_residual() < 1e-6
    assert abs(rig.pose[0]) > 1e-3                              # pushing rear legs pitch the plate
    assert np.allclose(rig.load_unit_positions, kinematics.load_unit_leg_lengths(params.load_unit, rig.pose))


def test_external_torque_with_the_braked_load_unit(params):
    rig = QuasiStaticRig(params)
    rig.set_external_torque([2.0, -1.0])
    rig.step(DT)
    jac_lu = kinematics.load_unit_jacobian(params.load_unit, rig.pose)
    assert np.allclose(jac_lu.T @ rig.load_unit_forces, [-2.0, 1.0], atol=1e-9)


def test_bad_inputs_raise(params):
    rig = QuasiStaticRig(params)
    with pytest.raises(ValueError):
        rig.set_actuator_targets([0.3, np.nan, 0.3])
    with pytest.raises(ValueError):
        rig.set_load_unit_targets([0.0, 0.0], "torque")
    with pytest.raises(ValueError):
        rig.set_drives_enabled([True] * 4)
