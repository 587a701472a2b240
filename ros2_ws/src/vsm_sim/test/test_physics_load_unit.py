"""The load unit (the testbed's control unit, thesis 5) of vsm_sim.physics.DynamicRig in position
and in force control, and the rig's input checks."""
from __future__ import annotations

import math

import numpy as np
import pytest

from vsm_control.model import kinematics, quasistatic

from vsm_sim.physics import DynamicRig
from vsm_sim.sim_config import load_sim_params

DT = 0.002


def _rig(damping: float = 1.0, **overrides) -> DynamicRig:
    """Drives enabled. Joint damping 1 Nms/rad only shortens settling (statics do not depend on it)."""
    overrides = {"end_effector": {"joint_damping": [damping, damping]}, **overrides}
    rig = DynamicRig(sim=load_sim_params(overrides=overrides))
    rig.set_drives_enabled([True] * 5)
    return rig


def _run(rig, seconds):
    for _ in range(int(round(seconds / DT))):
        rig.step(DT)


def test_position_mode_imposes_the_pose():
    """Load-unit legs commanded to the lengths of pose (0.05, -0.03) rad: the end-effector goes
    there, the VSM springs deflect and the rigid legs carry their reaction. Checks:
    carriage = target to 1e-9 m (type-1 loop at rest); pose = rigid forward kinematics of the leg
    lengths carriage - F/k (leg compliance k = 2e6 N/m) to 1e-9 rad; torque balance
    J^T tau + J_lu^T F_lu = 0 to 1e-8 Nm."""
    rig = _rig()
    lu = rig.params.load_unit
    target = kinematics.load_unit_leg_lengths(lu, [0.05, -0.03])
    rig.set_load_unit_targets(target, "position")
    _run(rig, 2.0)
    assert np.allclose(rig.load_unit_positions, target, rtol=0, atol=1e-9)
    k = rig.sim.load_unit_leg_stiffness
    lengths = rig.load_unit_positions - rig.load_unit_forces / k
    expected_pose = kinematics.load_unit_forward(lu, lengths, x0=[0.05, -0.03])
    assert np.allclose(rig.pose, expected_pose, rtol=0, atol=1e-9)
    # stiff, not rigid: ~100 N on k = 2e6 N/m is ~50 um of leg compression on ~0.04 m levers
    assert np.max(np.abs(rig.pose - [0.05, -0.03])) < 3e-3
    assert np.max(np.abs(rig.equilibrium_residual())) < 1e-8
    assert np.max(np.abs(rig.leg_forces)) > 10.0                  # the VSM springs really carry load [N]
    torque_lu = kinematics.load_unit_jacobian(lu, rig.pose).T @ rig.load_unit_forces
    torque_vsm = kinematics.jacobian_pinv(rig.params, rig.pose).T @ rig.leg_forces
    assert np.allclose(torque_lu, -torque_vsm, rtol=0, atol=1e-8)


def test_force_mode_steady_state_is_quasi_static_under_that_load():
    """Force targets (15, -10) N: at rest the legs deliver exactly the target (to 1e-9 N) and the
    pose is the quasi-static equilibrium with the load torque the load unit imposes,
    f = -J_lu(x)^T F (fixed point over the pose), to 1e-8 rad."""
    rig = _rig()
    f_target = np.array([15.0, -10.0])
    rig.set_load_unit_targets(f_target, "force")
    _run(rig, 2.0)
    assert np.allclose(rig.load_unit_forces, f_target, rtol=0, atol=1e-9)
    lu = rig.params.load_unit
    pose = np.zeros(2)
    for _ in range(20):
        load = -kinematics.load_unit_jacobian(lu, pose).T @ f_target
        pose = quasistatic.solve_forward(rig.params, rig.actuator_positions, load, x0=pose).pose
    assert np.allclose(rig.pose, pose, rtol=0, atol=1e-8)


def test_force_loop_bandwidth():
    """Force step 0 -> 20 N: first-order loop w_f = 2 pi 30 Hz; at t = 1/w_f the force must be
    63.2 % of the step (to 1 %; RK4 on a 5.3 ms time constant at 1 ms steps is exact to ~1e-4)."""
    rig = _rig()
    w_f = 2 * math.pi * rig.sim.load_unit_force_bandwidth_hz
    rig.set_load_unit_targets([20.0, 20.0], "force")
    t_probe = 1.0 / w_f
    rig.step(t_probe)
    assert rig.load_unit_forces[0] / 20.0 == pytest.approx(1.0 - math.exp(-1.0), rel=0.01)


def test_force_mode_speed_limiter():
    """100 N per leg in force mode accelerate the end-effector past the velocity limit (0.02 m/s set
    here) within 0.2 s; the drive's speed limiter (a viscous brake c beyond the limit) keeps the leg
    speed below v_max + F/c = 0.02 + 100 N / 1e4 N s/m = 0.03 m/s, and the speed does exceed v_max."""
    rig = _rig(damping=0.05, load_unit={"velocity_limit": 0.02})
    lu = rig.params.load_unit
    f = 100.0
    rig.set_load_unit_targets([f, f], "force")
    peak = 0.0
    for _ in range(100):
        rig.step(DT)
        peak = max(peak, float(np.max(np.abs(kinematics.load_unit_jacobian(lu, rig.pose) @ rig.pose_rates))))
    c = rig.sim.load_unit_speed_limiter_gain
    assert 0.02 < peak < 0.02 + f / c


def test_mode_switch_is_bumpless():
    """Force -> position and back: the leg force does not jump at the switch (1e-9 N)."""
    rig = _rig()
    rig.set_load_unit_targets([12.0, -7.0], "force")
    _run(rig, 0.5)
    before = rig.load_unit_forces
    rig.set_load_unit_targets(rig.load_unit_positions, "position")
    assert np.allclose(rig.load_unit_forces, before, rtol=0, atol=1e-9)
    _run(rig, 0.2)
    before = rig.load_unit_forces
    rig.set_load_unit_targets(before, "force")
    assert np.allclose(rig.load_unit_forces, before, rtol=0, atol=1e-9)


def test_braked_load_unit_holds_the_end_effector():
    """Load-unit drives disabled (power-up state): their brakes lock the carriages, so moving the VSM
    front actuator by 5 mm loads the springs while the pose only yields by the leg compliance:
    pose = forward kinematics of (held carriage - F/k) to 1e-9 rad, i.e. ~1 mrad instead of the
    0.056 rad a free end-effector would turn (asin(5 mm / 90 mm))."""
    rig = _rig()
    held = rig.load_unit_positions
    rig.set_drives_enabled([True, True, True, False, False])
    rig.set_actuator_targets(rig.actuator_positions + [0.0, 0.0, 0.005])
    _run(rig, 1.0)
    assert np.array_equal(rig.load_unit_positions, held)
    lengths = held - rig.load_unit_forces / rig.sim.load_unit_leg_stiffness
    assert np.allclose(rig.pose, kinematics.load_unit_forward(rig.params.load_unit, lengths), rtol=0, atol=1e-9)
    assert np.max(np.abs(rig.pose)) < 3e-3
    assert abs(rig.leg_forces[2]) > 20.0


# ---- bad input: clear error, nothing changes ---------------------------------------------------------
@pytest.mark.parametrize("call", [
    lambda r: r.set_actuator_targets([0.3, float("nan"), 0.3]),
    lambda r: r.set_actuator_targets([0.3, 0.3]),
    lambda r: r.set_actuator_targets([0.3, 0.3, 10.0]),            # beyond the actuator limits
    lambda r: r.set_load_unit_targets([0.28, 0.28], "torque"),      # unknown mode
    lambda r: r.set_load_unit_targets([float("inf"), 0.0], "force"),
    lambda r: r.set_load_unit_targets([5000.0, 0.0], "force"),      # beyond the drive's force limit
    lambda r: r.set_load_unit_targets([1.0, 0.28], "position"),     # beyond the load-unit limits
    lambda r: r.set_external_torque([0.0, float("nan")]),
    lambda r: r.set_drives_enabled([True, True]),
    lambda r: r.step(0.0),
    lambda r: r.step(float("nan")),
])
def test_bad_input_raises_and_moves_nothing(call):
    rig = _rig()
    targets = list(rig._q_a_target), list(rig._lu_pos_target), list(rig._lu_force_target)
    mode, torque, state = rig.load_unit_mode, list(rig._tau_ext), list(rig._y)
    with pytest.raises(ValueError):
        call(rig)
    assert (list(rig._q_a_target), list(rig._lu_pos_target), list(rig._lu_force_target)) == targets
    assert rig.load_unit_mode == mode and list(rig._tau_ext) == torque and list(rig._y) == state
    _run(rig, 0.1)                                        # and the rig still holds still
    assert np.max(np.abs(rig.pose)) < 1e-12
