"""Soft limits of the driver (vsm_control.driver.soft_limits, driver.limit_guard) without a bus, with
numbers: the force and pressure a target would cause at the measured pose (spring model, eq. 3.3,
3.4, 3.15-3.17), the step rule (no growth beyond the soft limit, always allowed back), the load unit's
reaction (J†ᵀ F + J_luᵀ f_lu = 0) and the equilibrium a load leads to, the config checks, the slow start.
Units: m, N, Pa, rad."""
from __future__ import annotations

import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from vsm_control.config import ConfigError, config_path
from vsm_control.driver.limit_guard import LimitGuard
from vsm_control.driver.safety import LoadTarget, load_safety_limits
from vsm_control.driver.soft_limits import SoftLimits, load_soft_limit_config
from vsm_control.model import kinematics
from vsm_control.model.quasistatic import solve_forward

POSE0 = np.zeros(2)


@pytest.fixture(scope="module")
def limits():
    return load_safety_limits()


@pytest.fixture(scope="module")
def soft(limits):
    return SoftLimits(limits, limits.soft)


def _q_a_for_force(limits, leg: int, force: float, pose=POSE0) -> float:
    """Actuator position [m] at which leg `leg`'s spring carries `force` [N] at `pose` (eq. 3.4, 3.16)."""
    length = kinematics.leg_lengths(limits.params, pose)[leg]
    return float(length - limits.params.laws[leg].deflection(force))


def _state(limits, forces, pose=POSE0):
    q = np.array([_q_a_for_force(limits, i, f, pose) for i, f in enumerate(forces)])
    return q, np.asarray(forces, dtype=float)


def test_soft_limits_are_the_configured_fractions(limits, soft):
    assert soft.force_soft == pytest.approx(0.9 * 500.0)
    assert soft.pressure_soft == pytest.approx(0.9 * 1.0e6)
    assert soft.load_force_soft == pytest.approx(0.9 * limits.load_max_force)
    for i, (f_lo, f_hi) in enumerate(soft.pressure_force_range):
        # the interval ends are the forces at which the higher chamber reaches exactly 9 bar
        assert soft.pressure_at(i, f_lo) == pytest.approx(9.0e5, rel=1e-6)
        assert soft.pressure_at(i, f_hi) == pytest.approx(9.0e5, rel=1e-6)
        assert soft.pressure_at(i, 0.5 * (f_lo + f_hi)) < 9.0e5


def test_step_that_raises_the_force_beyond_the_soft_limit_is_refused(limits, soft):
    q, f = _state(limits, [440.0, 100.0, 100.0])
    # +1 mm on leg 1: dF/dq_a = k > 0, so the force would pass 450 N
    k = -limits.params.laws[0].rate(limits.params.laws[0].deflection(440.0))
    assert 440.0 + k * 1e-3 > 450.0
    clamps = []
    out = soft.step_vsm(POSE0, q, f, np.zeros(2), q, q + [1e-3, 0, 0], False, clamps)
    assert out[0] == q[0] and len(clamps) == 1
    assert clamps[0].what == "vsm_leg_1" and clamps[0].quantity == "force"
    assert clamps[0].value == pytest.approx(soft.model_force(0, kinematics.leg_lengths(limits.params, POSE0)[0],
                                                             q[0] + 1e-3), rel=1e-9)
    assert clamps[0].value > 450.0
    # the way back (lower force) is always allowed
    clamps = []
    out = soft.step_vsm(POSE0, q, f, np.zeros(2), q, q - [1e-3, 0, 0], False, clamps)
    assert out[0] == pytest.approx(q[0] - 1e-3) and clamps == []


def test_brute_force_largest_admitted_setpoint_sits_at_the_soft_limit(limits, soft):
    q, f = _state(limits, [300.0, 0.0, 0.0])
    length = kinematics.leg_lengths(limits.params, POSE0)[0]
    setpoint = q.copy()
    for _ in range(4000):                                # 10 µm steps toward higher force
        out = soft.step_vsm(POSE0, q, f, np.zeros(2), setpoint, setpoint + [1e-5, 0, 0], False, [])
        if out[0] == setpoint[0]:
            break
        setpoint = np.array(out)
    reached = soft.model_force(0, length, setpoint[0])
    step_force = soft.model_force(0, length, setpoint[0] + 1e-5) - reached
    assert 450.0 - step_force <= reached <= 450.0


def test_measured_force_above_the_model_moves_the_limit_earlier(limits, soft):
    q, f = _state(limits, [430.0, 0.0, 0.0])
    length = kinematics.leg_lengths(limits.params, POSE0)[0]
    dq = 0.0
    while soft.model_force(0, length, q[0] + dq) < 440.0:       # a step worth ~ +10 N by the model
        dq += 1e-6
    assert soft.step_vsm(POSE0, q, f, np.zeros(2), q, q + [dq, 0, 0], False, [])[0] == q[0] + dq
    biased = f + [15.0, 0.0, 0.0]            # the sensor says 445 N (seal friction the model lacks)
    clamps = []
    assert soft.step_vsm(POSE0, q, biased, np.zeros(2), q, q + [dq, 0, 0], False, clamps)[0] == q[0]
    assert clamps[0].value == pytest.approx(455.0, abs=0.5)


def test_beyond_the_limit_only_the_reducing_direction_moves(limits, soft):
    q, f = _state(limits, [0.0, -470.0, 0.0])
    up, down = q + [0, 1e-4, 0], q - [0, 1e-4, 0]      # negative force: lower q_a makes it more negative
    assert soft.step_vsm(POSE0, q, f, np.zeros(2), q, down, False, [])[1] == q[1]
    assert soft.step_vsm(POSE0, q, f, np.zeros(2), q, up, False, [])[1] == pytest.approx(up[1])


def test_pressure_soft_limit_applies_where_it_is_tighter(limits):
    lim = replace(limits, soft=replace(limits.soft, force_fraction=1.0, pressure_fraction=0.6))
    soft = SoftLimits(lim, lim.soft)
    i = 2
    f_lo, f_hi = soft.pressure_force_range[i]            # 6 bar reached inside |F| < 500 N
    assert -500.0 < f_lo < f_hi < 500.0
    q, f = _state(lim, [0.0, 0.0, f_hi - 1.0])
    clamps = []
    soft.step_vsm(POSE0, q, f, np.zeros(2), q, q + [0, 0, 1e-4], False, clamps)   # a few N
    assert clamps and clamps[0].quantity == "pressure" and clamps[0].value > 6.0e5


def test_load_unit_reaction_balances_the_vsm_torque(limits, soft):
    pose = np.array([0.1, -0.05])
    forces = np.array([120.0, -80.0, 200.0])
    f_lu = soft._reaction(pose) @ forces
    residual = kinematics.torque_from_leg_forces(limits.params, pose, forces) + \
        kinematics.load_unit_jacobian(limits.params.load_unit, pose).T @ f_lu
    assert np.max(np.abs(residual)) < 1e-9


def test_holding_load_unit_force_limits_vsm_motion(limits):
    lim = replace(limits, soft=replace(limits.soft, load_force_fraction=0.05))   # 25 N on the load legs
    soft = SoftLimits(lim, lim.soft)
    q, f = _state(lim, [20.0, 20.0, 20.0])
    f_lu = soft._reaction(POSE0) @ f
    clamps = []
    target = q + [0.0, 0.0, 2e-3]
    held = soft.step_vsm(POSE0, q, f, f_lu, q, target, True, clamps)
    free = soft.step_vsm(POSE0, q, f, f_lu, q, target, False, [])
    assert held[2] == q[2] and clamps[0].what.startswith("load_leg")
    assert free[2] == pytest.approx(target[2])


def test_load_force_of_the_issue_is_refused_and_a_small_one_admitted(limits, soft):
    q, _ = _state(limits, [0.0, 0.0, 0.0])
    bad = soft.check_load_force([500.0, 500.0], q, POSE0)          # drove leg 3 to -564 N on the rig
    assert bad is not None
    ok = soft.check_load_force([20.0, -20.0], q, POSE0)
    assert ok is None
    # the prediction is the quasi-static equilibrium: check it independently
    x = POSE0
    for _ in range(5):
        torque = -(kinematics.load_unit_jacobian(limits.params.load_unit, x).T @ np.array([500.0, 500.0]))
        res = solve_forward(limits.params, q, external_torque=torque, x0=x)
        x = np.asarray(res.pose)
    lengths = kinematics.leg_lengths(limits.params, x)
    forces = [soft.model_force(i, lengths[i], q[i]) for i in range(3)]
    assert max(abs(v) for v in forces) > 450.0 or max(soft.pose_excess(x)) > 0.0


def test_load_position_beyond_the_work_range_is_refused(limits, soft):
    q, _ = _state(limits, [0.0, 0.0, 0.0])
    lu = limits.params.load_unit
    roll_out = kinematics.load_unit_leg_lengths(lu, [0.0, 0.17])       # inside range, beyond soft margin
    bad = soft.check_load_position(roll_out, q, POSE0)
    assert bad is not None
    near = kinematics.load_unit_leg_lengths(lu, [0.0, 0.01])
    assert soft.check_load_position(near, q, POSE0) is None or soft.check_load_position(near, q, POSE0).what != "pose"


def test_soft_limit_config_is_validated(tmp_path):
    raw = yaml.safe_load(config_path("driver.yaml").read_text())
    assert load_soft_limit_config().force_fraction == 0.9
    for key, value in (("force_fraction", 1.5), ("pressure_fraction", 0.0), ("recovery_velocity", -1.0),
                       ("load_force_fraction", "a lot")):
        bad = dict(raw, soft_limits=dict(raw["soft_limits"], **{key: value}))
        path = tmp_path / f"{key}.yaml"
        path.write_text(yaml.safe_dump(bad))
        with pytest.raises(ConfigError, match=key):
            load_soft_limit_config(path)
    missing = dict(raw)
    del missing["soft_limits"]
    (tmp_path / "missing.yaml").write_text(yaml.safe_dump(missing))
    with pytest.raises(ConfigError, match="soft_limits"):
        load_soft_limit_config(tmp_path / "missing.yaml")


def test_slow_start_after_enable_moves_at_most_recovery_velocity(limits):
    guard = LimitGuard(limits)
    q, f = _state(limits, [50.0, 50.0, 50.0])
    m = SimpleNamespace(pose=POSE0, actuator_positions=q, leg_forces=f, load_forces=np.zeros(2),
                        load_positions=kinematics.load_unit_leg_lengths(limits.params.load_unit, POSE0))
    vsm = [SimpleNamespace(setpoint=float(v)) for v in q]
    dt = 0.004
    guard.enabled(0.0)
    t = 0.0
    while t < 1.0:                     # an old command 5 mm away, stepped at the full 0.05 m/s
        old = [c.setpoint for c in vsm]
        for c in vsm:
            c.setpoint += 0.05 * dt
        guard.apply(t, dt, vsm, [], old, [], m, "force")
        t += dt
    moved = np.array([c.setpoint for c in vsm]) - q
    assert np.all(moved <= limits.soft.recovery_velocity * 1.0 + 1e-12)
    assert np.all(moved <= 0.5e-3)
    old = [c.setpoint for c in vsm]
    for c in vsm:
        c.setpoint += 0.05 * dt
    guard.apply(1.5, dt, vsm, [], old, [], m, "force")       # after start_time: the full step
    assert vsm[0].setpoint - old[0] == pytest.approx(0.05 * dt)


def test_guard_refuses_a_load_command_with_the_reason(limits):
    guard = LimitGuard(limits)
    q, _ = _state(limits, [0.0, 0.0, 0.0])
    reason = guard.check_load(LoadTarget("force", np.array([500.0, 500.0])), q, POSE0)
    assert "refused" in reason and ("soft limit" in reason or "work range" in reason)
    assert guard.check_load(LoadTarget("hold", None), q, POSE0) == ""
    assert "no measured pose" in guard.check_load(LoadTarget("force", np.zeros(2)), q, [math.nan, 0.0])


def test_free_ankle_pose_sensitivity_matches_the_forward_solution(limits, soft):
    """dx/dq_a = K⁻¹ J†ᵀ diag(k) against central differences of the quasi-static forward solution."""
    q, _ = _state(limits, [60.0, 40.0, 80.0])
    x0 = np.asarray(solve_forward(limits.params, q).pose)
    sens = soft.pose_sensitivity(x0, q)
    h = 1e-6
    for i in range(3):
        dq = np.zeros(3)
        dq[i] = h
        xp = np.asarray(solve_forward(limits.params, q + dq, x0=x0).pose)
        xm = np.asarray(solve_forward(limits.params, q - dq, x0=x0).pose)
        np.testing.assert_allclose((xp - xm) / (2 * h), sens[:, i], rtol=1e-4, atol=1e-6)


def test_free_ankle_step_toward_the_roll_limit_is_refused(limits, soft):
    q, _ = _state(limits, [0.0, 0.0, 0.0])
    sens = soft.pose_sensitivity(POSE0, q)
    leg = int(np.argmax(np.abs(sens[1])))                     # the leg that rolls the ankle most
    hi = soft.pose_soft[1][1]
    # a pose just inside the soft roll limit, and a step that would take it across
    pose = np.array([0.0, hi - 1e-4])
    qx, f = _state(limits, [0.0, 0.0, 0.0], pose)
    sx = soft.pose_sensitivity(pose, qx)
    step = np.zeros(3)
    step[leg] = math.copysign(1e-3, sx[1, leg])
    clamps = []
    out = soft.step_vsm(pose, qx, f, np.zeros(2), qx, qx + step, False, clamps)
    assert out[leg] == qx[leg] and clamps[0].what == "pose" and clamps[0].quantity == "roll"
    out = soft.step_vsm(pose, qx, f, np.zeros(2), qx, qx - step, False, [])       # away from the limit
    assert out[leg] == pytest.approx(qx[leg] - step[leg])


def test_slow_zone_cuts_steps_that_raise_a_force_beyond_slow_fraction(limits, soft):
    assert soft.force_slow == pytest.approx(0.75 * 500.0)
    q, f = _state(limits, [400.0, 100.0, 100.0])                    # leg 1 inside the slow zone
    slow = 4e-6                                                      # 1 mm/s x 4 ms
    # the pose held (load unit in position): leg 2's step leaves leg 1's force where it is
    up = soft.step_vsm(POSE0, q, f, np.zeros(2), q, q + [2e-4, 2e-4, 0], True, [], slow)
    assert up[0] == pytest.approx(q[0] + slow, abs=1e-12)           # toward more force: slow
    assert up[1] == pytest.approx(q[1] + 2e-4)                       # leg 2 at 100 N: full step
    # free ankle: leg 2's step turns the ankle and loads leg 1 (in the slow zone): slow too
    gains = soft.free_ankle_gains(POSE0, q, np.zeros(2))
    assert gains.df_dq[0, 1] * 2e-4 > 0.0
    up = soft.step_vsm(POSE0, q, f, np.zeros(2), q, q + [0, 2e-4, 0], False, [], slow)
    assert up[1] == pytest.approx(q[1] + slow, abs=1e-12)
    down = soft.step_vsm(POSE0, q, f, np.zeros(2), q, q - [2e-4, 0, 0], False, [], slow)
    assert down[0] == pytest.approx(q[0] - 2e-4)                     # away from the limit: full step


# ---- the free ankle under a load-unit force: every leg's force, per VSM step and per load step ----
F_LU = np.array([150.0, -100.0])        # [N] load-unit leg forces of the loaded free-ankle tests


def _loaded_equilibrium(limits, q_a, f_lu, x0=POSE0):
    """Pose [rad] and VSM leg forces [N] of the free ankle with the load unit applying leg forces f_lu
    [N]: J†(x)ᵀ F + J_lu(x)ᵀ f_lu = 0, by a fixed point over the pose-dependent load torque."""
    x = np.asarray(x0, dtype=float)
    for _ in range(60):
        _, jlu, _ = kinematics.leg_geometry_scalar(limits.params.load_unit, x[0], x[1], second_order=False)
        torque = -(np.array(jlu).T @ np.asarray(f_lu, dtype=float))
        x_new = np.asarray(solve_forward(limits.params, q_a, external_torque=torque, x0=x, tol=1e-12).pose)
        done = np.max(np.abs(x_new - x)) < 1e-13
        x = x_new
        if done:
            break
    lengths = kinematics.leg_lengths(limits.params, x)
    forces = np.array([law.force(length - q) for law, length, q in zip(limits.params.laws, lengths, q_a)])
    return x, forces


@pytest.fixture(scope="module")
def loaded(limits):
    q, _ = _state(limits, [120.0, -60.0, 200.0])
    x, f = _loaded_equilibrium(limits, q, F_LU)
    return q, x, f


def test_free_ankle_gains_match_the_loaded_equilibrium(limits, soft, loaded):
    """dx/dq_a, dF/dq_a, dx/df_lu, dF/df_lu against central differences of the loaded equilibrium."""
    q, x, f = loaded
    gains = soft.free_ankle_gains(x, q, F_LU)
    h, hf = 1e-6, 1e-2                                  # [m], [N]
    for i in range(3):
        dq = np.zeros(3)
        dq[i] = h
        (xp, fp), (xm, fm) = _loaded_equilibrium(limits, q + dq, F_LU, x), _loaded_equilibrium(limits, q - dq, F_LU, x)
        np.testing.assert_allclose((xp - xm) / (2 * h), gains.dx_dq[:, i], rtol=1e-4, atol=1e-3)   # rad/m
        np.testing.assert_allclose((fp - fm) / (2 * h), gains.df_dq[:, i], rtol=1e-4, atol=1.0)    # N/m
    for j in range(2):
        df = np.zeros(2)
        df[j] = hf
        (xp, fp), (xm, fm) = (_loaded_equilibrium(limits, q, F_LU + df, x),
                              _loaded_equilibrium(limits, q, F_LU - df, x))
        np.testing.assert_allclose((xp - xm) / (2 * hf), gains.dx_df[:, j], rtol=1e-4, atol=1e-8)  # rad/N
        np.testing.assert_allclose((fp - fm) / (2 * hf), gains.df_df[:, j], rtol=1e-4, atol=1e-5)  # N/N


def _tight(limits, force: float):
    """Soft limits whose force limit sits 0.5 N above |force| [N]."""
    lim = replace(limits, soft=replace(limits.soft, force_fraction=(abs(force) + 0.5) / limits.max_leg_force))
    return SoftLimits(lim, lim.soft)


def test_free_ankle_step_of_one_leg_that_overloads_another_is_refused(limits, soft, loaded):
    """The 2026-12 fuzz found legs at 520-980 N: a step of one actuator turned the free ankle and
    loaded another leg, which the step's own-leg check did not see. Now every leg is predicted."""
    q, x, f = loaded
    k = int(np.argmax(np.abs(f)))                       # the most loaded leg
    tight = _tight(limits, f[k])
    gains = tight.free_ankle_gains(x, q, F_LU)
    i = max((n for n in range(3) if n != k), key=lambda n: abs(gains.df_dq[k, n]))
    # a step of leg i worth +2 N on |F_k| (linear), far below the own-leg soft limit
    step = np.zeros(3)
    step[i] = 2.0 / (gains.df_dq[k, i] * math.copysign(1.0, f[k]))
    clamps = []
    out = tight.step_vsm(x, q, f, F_LU, q, q + step, False, clamps)
    assert out[i] == q[i], "the step that overloads the other leg was taken"
    assert clamps[0].what == f"vsm_leg_{k + 1}" and clamps[0].quantity == "force"
    assert clamps[0].value == pytest.approx(abs(f[k]) + 2.0, abs=0.05)
    # the physics agrees: the equilibrium after the step has leg k beyond the soft limit
    _, f_after = _loaded_equilibrium(limits, q + step, F_LU, x)
    assert abs(f_after[k]) > tight.force_soft + 1.0
    # with the pose held (load unit in position) leg k does not change: the step is taken
    assert tight.step_vsm(x, q, f, F_LU, q, q + step, True, [])[i] == pytest.approx(q[i] + step[i])
    # and the step back unloads leg k: taken in the free ankle as well
    assert tight.step_vsm(x, q, f, F_LU, q, q - step, False, [])[i] == pytest.approx(q[i] - step[i])


def test_load_force_step_that_overloads_a_leg_is_refused(limits, loaded):
    q, x, f = loaded
    k = int(np.argmax(np.abs(f)))
    tight = _tight(limits, f[k])
    gains = tight.free_ankle_gains(x, q, F_LU)
    j = int(np.argmax(np.abs(gains.df_df[k])))
    dfj = 2.0 / (gains.df_df[k, j] * math.copysign(1.0, f[k]))   # +2 N on |F_k|
    new = F_LU.copy()
    new[j] += dfj
    clamps = []
    out = tight.step_load_force(x, q, f, F_LU, q, F_LU, new, clamps)
    assert out[j] == F_LU[j] and clamps[0].what == f"vsm_leg_{k + 1}"
    _, f_after = _loaded_equilibrium(limits, q, new, x)
    assert abs(f_after[k]) > tight.force_soft + 1.0
    back = F_LU.copy()
    back[j] -= dfj
    assert tight.step_load_force(x, q, f, F_LU, q, F_LU, back, [])[j] == pytest.approx(back[j])
    # the guard applies it in the cycle: force mode, the load drives' force setpoints
    guard = LimitGuard(replace(limits, soft=tight.cfg))
    vsm = [SimpleNamespace(setpoint=float(v)) for v in q]
    load = [SimpleNamespace(setpoint=0.3, force_setpoint=float(v)) for v in new]
    m = SimpleNamespace(pose=x, actuator_positions=q, leg_forces=f, load_forces=F_LU, load_positions=[0.3, 0.3])
    guard.apply(100.0, 0.01, vsm, load, list(q), [0.3, 0.3], m, "force", list(F_LU))
    assert load[j].force_setpoint == F_LU[j] and guard.clamps
