"""The controller's preload branch logic (controller/branch.py, issue #14): hysteresis against
noise, the rate bound of a branch transition, every intermediate step an equilibrium within the
limits, and the demo stance whose roll stiffness error does not depend on the sign of the first
measured preload.

The rig is the model's forward problem (as in test_controller_logic): the commanded actuator
lengths and the true load give the measured pose and leg forces."""
from dataclasses import replace

import numpy as np
import pytest

from vsm_control.controller.branch import BranchConfig, BranchTracker
from vsm_control.controller.logic import (
    MODE_COMPLIANT, STATUS_OK, ControllerConfig, RigMeasurement, Setpoint, StiffnessController,
)
from vsm_control.model import gait as G
from vsm_control.model import kinematics, quasistatic
from vsm_control.model.params import load_params

DEMO_LOAD_SCALE = 0.064          # the demo's gait load scale (issue #14)
DEMO_TARGETS = (800.0, 900.0)    # [Nm/rad] the demo's pitch / roll targets
STANCE_DURATION = 20.0           # [s] the demo's stance replay (gait_demo --stance-duration)


@pytest.fixture(scope="module")
def params():
    return load_params()


def _limits(params):
    m = ControllerConfig().limit_margin
    return replace(params.limits, max_leg_force=m * params.limits.max_leg_force,
                   max_chamber_pressure=m * params.limits.max_chamber_pressure)


def _fit(params, pose, load, warm=None):
    return quasistatic.solve_inverse(params, pose, load, "weighted_fit", pitch_stiffness=DEMO_TARGETS[0],
                                     roll_stiffness=DEMO_TARGETS[1], limits=_limits(params), warm_start=warm)


def _preload(params, pose, load):
    return lambda s: quasistatic.solve_inverse(params, pose, load, "preload", preload=s, limits=_limits(params),
                                               report_range=False)


def test_noise_on_a_tie_never_toggles_the_branch(params):
    # the neutral pose: Phi(s) is even in s, the twins +-s* tie; load noise of 0.1 Nm (pitch) and
    # 0.05 Nm (roll) rms makes either one the global minimum at random (by up to a few % of Phi)
    seed = 1407
    print("seed", seed)
    rng = np.random.default_rng(seed)
    tracker = BranchTracker(BranchConfig(preload_rate=800.0, switch_rel_advantage=0.3, switch_abs_advantage=1e-4))
    globals_sign, followed, rel_adv = [], [], []
    for _ in range(200):
        load = (rng.normal(0.0, 0.1), rng.normal(0.0, 0.05))
        sol = _fit(params, (0.0, 0.0), load)
        assert sol.success and len(sol.preload_minima) == 2
        out = tracker.follow(sol, 0.01, _preload(params, (0.0, 0.0), load))
        assert out.success
        globals_sign.append(np.sign(sol.preload))
        followed.append(tracker.state.branch)
        (_, v_m), (_, v_p) = sol.preload_minima
        rel_adv.append(abs(v_p - v_m) / max(v_p, v_m))
    flips = int(np.sum(np.diff(globals_sign) != 0))
    print("global minimum changed sign", flips, "times in 200 noisy steps (objective difference of the twins up to "
          f"{100 * max(rel_adv):.1f} % of Phi); followed branch", set(followed))
    assert flips >= 20                       # the noise does toggle the global minimum ...
    assert len(set(followed)) == 1           # ... but not the branch followed
    assert tracker.state.switches == 0 and not tracker.state.transition


def test_switch_needs_the_configured_advantage(params):
    # pitch load f_b: the negative branch gains on the positive one (demo stance, issue #14);
    # the tracker starts on the positive branch and must switch exactly when
    # Phi(+) - Phi(-) > max(rel * Phi(+), abs)
    cfg = BranchConfig(preload_rate=1e6, switch_rel_advantage=0.3, switch_abs_advantage=1e-4)
    tracker = BranchTracker(cfg)
    pose = (0.0, 0.0)
    switched_at = None
    for f_b in np.linspace(0.0, 6.0, 61):
        load = (float(f_b), 0.0)
        sol = _fit(params, pose, load)
        (s_m, v_m), (s_p, v_p) = sol.preload_minima
        out = tracker.follow(sol, 0.01, _preload(params, pose, load))
        assert out.success
        needed = v_p - v_m > max(cfg.switch_rel_advantage * v_p, cfg.switch_abs_advantage)
        if switched_at is None:
            assert (tracker.state.branch == -1) == needed, (f_b, v_m, v_p)
            if needed:
                switched_at = (f_b, v_m, v_p)
        else:
            assert tracker.state.branch == -1  # stays: the advantage only grows
        if tracker.state.branch == 1:
            # on the positive branch while it is not the global one: its own minimum, exactly
            assert out.preload == pytest.approx(s_p, abs=1e-9 * abs(s_p))
    assert switched_at is not None
    print("switched at f_b = %.2f Nm: Phi(-) = %.5f, Phi(+) = %.5f (advantage %.1f %% of Phi(+))"
          % (switched_at[0], switched_at[1], switched_at[2], 100 * (switched_at[2] - switched_at[1]) / switched_at[2]))
    assert tracker.state.switches == 1


def _neutral_rig(params, preload_noise: float, stamp: float = 0.0):
    """The rig at rest at the neutral pose, leg forces = load-cell noise along the kernel."""
    sol = quasistatic.solve_inverse(params, (0.0, 0.0), (0.0, 0.0), "min_energy")
    n = kinematics.kernel_direction(params, np.zeros(2))
    return sol.actuator_lengths.copy(), RigMeasurement(stamp=stamp, pose=np.zeros(2), leg_forces=preload_noise * n,
                                                       actuator_positions=sol.actuator_lengths.copy(),
                                                       enabled=True, faulted=False)


def test_transition_is_rate_limited_and_every_step_is_a_valid_equilibrium(params):
    # the controller on the positive twin at the neutral pose; then a pitch load makes the negative
    # branch the global one by far: the preload ramps at the configured rate, each step the
    # 'preload' solution of the same pose and load (equilibrium, limits, stability), then it lands
    # exactly on the negative branch's minimum
    rate, dt = 800.0, 0.01
    cfg = ControllerConfig(max_pose_rate=1.0, max_actuator_speed=0.05, branch=BranchConfig(preload_rate=rate))
    ctrl = StiffnessController(params, cfg)
    q_a, meas = _neutral_rig(params, 0.0)
    ctrl.update_rig(meas)
    assert ctrl.set_setpoint(Setpoint(0.0, 0.0, *DEMO_TARGETS)) == (STATUS_OK, "ok")
    now = 0.0
    for _ in range(3):
        now += dt
        ctrl.update_rig(replace(meas, stamp=now))
        res = ctrl.step(now)
    assert res.status == STATUS_OK and res.branch.branch == 1 and not res.branch.transition
    load = (2.0, 0.0)  # Phi(+) = 0.020, Phi(-) = 0.0006; both minima inside the admissible preloads
    assert ctrl.set_setpoint(Setpoint(0.0, 0.0, *DEMO_TARGETS, feedforward_torque=load)) == (STATUS_OK, "ok")
    lim = _limits(params)
    preloads, steps, progress = [res.solution.preload], 0, []
    while True:
        now += dt
        ctrl.update_rig(replace(meas, stamp=now))
        res = ctrl.step(now)
        assert res.status == STATUS_OK, res.status_text
        sol = res.solution
        steps += 1
        preloads.append(sol.preload)
        progress.append(res.branch.progress)
        # every step: an equilibrium of the pose and load, within the controller's limits, stable
        assert sol.success and sol.configuration_valid and not sol.violations
        assert sol.residuals["equilibrium"] < 1e-9 and np.allclose(sol.external_torque, load, atol=1e-12)
        assert sol.stiffness_eigenvalues[0] > 0.0
        assert np.all(np.abs(sol.leg_forces) <= lim.max_leg_force)
        assert np.all(sol.chamber_pressures <= lim.max_chamber_pressure * (1 + 1e-9))
        if not res.branch.transition:
            break
        assert steps < 1000
    ds = np.abs(np.diff(preloads))
    print(f"transition {preloads[0]:.1f} -> {preloads[-1]:.1f} N in {steps} steps of {dt} s, "
          f"max step {ds.max():.3f} N (bound {rate * dt:.3f} N)")
    assert ds.max() <= rate * dt * (1 + 1e-12)
    assert preloads[0] > 600.0 and preloads[-1] < -600.0
    assert steps >= int((preloads[0] - preloads[-1]) / (rate * dt))
    assert np.all(np.diff(progress[:-1]) > 0.0) and res.branch.progress == 1.0
    assert res.branch.branch == -1 and res.branch.switches == 1
    glob = _fit(params, (0.0, 0.0), load)
    assert res.solution.preload == pytest.approx(glob.preload, abs=1e-9 * abs(glob.preload))
    # the actuators moved by centimetres, never faster than the commanded preload ramp requires
    q_start = quasistatic.solve_inverse(params, (0.0, 0.0), load, "preload", preload=preloads[0], limits=lim)
    moved = np.abs(res.solution.actuator_lengths - q_start.actuator_lengths)
    print("actuator travel of the switch [mm]", np.round(1e3 * moved, 2))
    assert np.all(moved > 0.01)


def _stance_run(params, preload_noise: float):
    """The demo's stance replayed through the controller logic offline: setpoints (pose, targets,
    feed-forward load at DEMO_LOAD_SCALE) at 201 points over STANCE_DURATION, 10 control steps per
    point, compliant mode. The rig reports rest at the neutral pose with leg forces =
    preload_noise along the kernel: the controller's first warm start is that measured preload."""
    profile = G.load_stance_profile()
    _, pitch, torque = profile.sample(201)
    dt = STANCE_DURATION / 200
    ctrl = StiffnessController(params, ControllerConfig())
    q_a, meas = _neutral_rig(params, preload_noise)
    ctrl.update_rig(meas)
    out, now = [], 0.0
    for b, t in zip(pitch, torque):
        load = (float(t * profile.body_mass * DEMO_LOAD_SCALE), 0.0)
        status, reason = ctrl.set_setpoint(Setpoint(float(b), 0.0, *DEMO_TARGETS, feedforward_torque=load,
                                                    mode=MODE_COMPLIANT))
        assert status == STATUS_OK, reason
        for _ in range(10):  # the controller's 100 Hz between the setpoints
            now += dt / 10
            ctrl.update_rig(replace(meas, stamp=now))
            res = ctrl.step(now)
            assert res.status == STATUS_OK, res.status_text
            assert res.solution.configuration_valid
        out.append((res.solution, res.branch))
    return out


def test_demo_stance_roll_error_does_not_depend_on_the_first_measured_preload(params):
    runs = {s0: _stance_run(params, s0) for s0 in (+3.0, -3.0)}
    errs = {s0: np.array([sol.stiffness_matrix[1, 1] / DEMO_TARGETS[1] - 1.0 for sol, _ in run])
            for s0, run in runs.items()}
    diff = np.abs(errs[3.0] - errs[-3.0])
    print("per-point roll error difference between +3 N and -3 N first measurement: "
          "max %.3g (rms error %.2f %% / %.2f %%)"
          % (diff.max(), 100 * np.sqrt(np.mean(errs[3.0] ** 2)), 100 * np.sqrt(np.mean(errs[-3.0] ** 2))))
    assert diff.max() < 1e-6  # relative roll stiffness error, per stance point
    # outside the branch transitions the controller is on the global minimum of the fit
    plus = runs[3.0]
    steady = [i for i, (_, br) in enumerate(plus) if not br.transition]
    trans = len(plus) - len(steady)
    print(f"{trans} of 201 stance points within a branch transition; switches {plus[-1][1].switches}; "
          f"|roll error| off-transition max {100 * np.max(np.abs(errs[3.0][steady])):.2f} %, "
          f"rms {100 * np.sqrt(np.mean(errs[3.0][steady] ** 2)):.2f} %")
    assert trans < 40
    off_global = 0
    for i in steady:
        sol = plus[i][0]
        glob = _fit(params, tuple(sol.pose), tuple(sol.external_torque))
        phi = lambda r: sum(w * (r.stiffness_matrix[a, a] - t) ** 2  # noqa: E731
                            for a, (t, w) in enumerate(zip(DEMO_TARGETS, glob.targets["weights"])))
        adv = phi(sol) - phi(glob)
        # either the global minimum or held on the other branch within the hysteresis
        bc = ControllerConfig().branch
        assert adv <= max(bc.switch_rel_advantage * phi(sol), bc.switch_abs_advantage) + 1e-12, (i, adv)
        off_global += abs(sol.preload - glob.preload) > 1e-6 * abs(glob.preload)
    print(f"{off_global} off-transition points held on the non-global branch by the hysteresis")
