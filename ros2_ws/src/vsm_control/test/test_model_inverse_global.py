"""Global optimality of the inverse problem's multi-minimum objectives (issue #14.1): the weighted
fit and the minimum energy return the global optimum over the admissible preloads on every call,
cold or warm-started from another branch; checked against brute force (dense preload grids solved
with the 'preload' objective, an independent path)."""
from dataclasses import replace

import numpy as np
import pytest

from model_cases import rig
from vsm_control.controller.logic import ControllerConfig
from vsm_control.model import gait as G
from vsm_control.model import quasistatic as Q
from vsm_control.model.gait import offline_limits

DEMO_LOAD_SCALE = 0.064  # the demo's gait load scale (issue #14: targets 800 / 900, the controller's limits)
PER_LEG = {"spring": {"legs": [{"chamber_a": {"p0": 1.3e5}}, {"chamber_b": {"p0": 0.9e5, "V0": 1.3e-5}},
                               {"chamber_a": {"V0": 1.2e-5}}]}}


def _value(res, objective):
    if objective == "min_energy":
        return res.spring_energy
    w = res.targets["weights"]
    k = res.stiffness_matrix
    return (w[0] * (k[0, 0] - res.targets["pitch_stiffness"]) ** 2
            + w[1] * (k[1, 1] - res.targets["roll_stiffness"]) ** 2)


def _brute_force(p, pose, f, objective, res, lim, n=501, argmin=False):
    """Smallest objective value over n evenly spaced admissible preloads (each solved with the
    'preload' objective); argmin=True: (value, preload of it [N], grid spacing [N])."""
    s_lo, s_hi = res.preload_range
    best, s_best = np.inf, np.nan
    for s in np.linspace(s_lo, s_hi, n):
        r = Q.solve_inverse(p, pose, f, "preload", preload=s, limits=lim, report_range=False)
        if objective == "weighted_fit":
            r = _with_targets(r, res)
        v = _value(r, objective)
        if v < best:
            best, s_best = v, s
    return (best, s_best, (s_hi - s_lo) / (n - 1)) if argmin else best


def _with_targets(r, res):
    class View:  # the grid point's stiffness with the fit's targets and weights
        stiffness_matrix = r.stiffness_matrix
        targets = res.targets
    return View


def _random_problems(seed: int, n: int):
    rng = np.random.default_rng(seed)
    rigs = [rig(), rig("intrinsic", True), rig().derive(PER_LEG)]
    out = []
    for i in range(n):
        p = rigs[i % 3]
        offline = i % 4 == 0
        pose = (rng.uniform(-0.45, 0.45), rng.uniform(-0.15, 0.15))
        f = (rng.uniform(-100, 100), rng.uniform(-20, 20)) if offline else (rng.uniform(-30, 30), rng.uniform(-8, 8))
        targets = {"pitch_stiffness": rng.uniform(100, 1500), "roll_stiffness": rng.uniform(100, 1500)}
        out.append((p, pose, f, offline_limits(p) if offline else None, targets))
    return out


@pytest.mark.parametrize("objective", ["weighted_fit", "min_energy"])
def test_global_optimum_cold_and_warm_from_the_other_branch(objective):
    seed = 20260611 if objective == "weighted_fit" else 20260612
    print("seed", seed)
    checked = multi = 0
    # objective above the brute-force minimum; preload distance in grid steps
    worst_dv, worst_ds, worst_warm = -np.inf, 0.0, 0.0
    for p, pose, f, lim, targets in _random_problems(seed, 30):
        kw = targets if objective == "weighted_fit" else {}
        cold = Q.solve_inverse(p, pose, f, objective, limits=lim, **kw)
        if not cold.configuration_valid:
            continue
        best, s_best, step = _brute_force(p, pose, f, objective, cold, lim, argmin=True)
        tol = 1e-9 * max(1.0, abs(best))
        assert _value(cold, objective) <= best + tol, (pose, f, cold.preload, cold.preload_minima)
        worst_dv = max(worst_dv, _value(cold, objective) - best)
        values = sorted(v for _, v in cold.preload_minima)
        if len(values) == 1 or values[1] - values[0] > 1e-6 * max(abs(values[0]), 1e-9):  # no near-tie
            # the grid's best point lies in the global basin, within one grid step of its minimum
            assert abs(cold.preload - s_best) <= 1.0001 * step, (pose, f, cold.preload, s_best, step)
            worst_ds = max(worst_ds, abs(cold.preload - s_best) / step)
        assert min(v for _, v in cold.preload_minima) == pytest.approx(_value(cold, objective), rel=1e-6, abs=1e-12)
        # warm starts from every other local minimum, from the far end and from a result there
        others = [s for s, _ in cold.preload_minima if abs(s - cold.preload) > 1e-6]
        multi += bool(others)
        far = cold.preload_range[0] if cold.preload > 0 else cold.preload_range[1]
        far_result = Q.solve_inverse(p, pose, f, "preload", preload=far, limits=lim)
        for warm in [*others, far, far_result]:
            res = Q.solve_inverse(p, pose, f, objective, limits=lim, warm_start=warm, **kw)
            assert res.preload == pytest.approx(cold.preload, abs=1e-6 * max(1.0, abs(cold.preload)))
            worst_warm = max(worst_warm, abs(res.preload - cold.preload))
            assert _value(res, objective) <= best + tol
        checked += 1
    print(f"{objective}: {checked} problems ({multi} with several minima), cold and warm from every other minimum "
          f"and the far end: objective - brute-force minimum (501 preloads) <= {worst_dv:.3g}; "
          f"preload within {worst_ds:.2f} grid steps (~{step:.2f} N) of the brute-force argmin; "
          f"warm - cold preload <= {worst_warm:.3g} N")
    assert checked >= 20 and (objective == "min_energy" or multi >= 5), (checked, multi)


def test_neutral_pose_warm_start_at_the_maximum():
    # warm_start = 0 at the neutral pose: Phi is even in s and 0 is its local MAXIMUM (K = 72.2 Nm/rad
    # against 800 / 900); the fit must return the best fit (K = weighted mean of the targets), not s = 0
    p = rig()
    w1, w2 = 1 / 800 ** 2, 1 / 900 ** 2
    k_star = (w1 * 800 + w2 * 900) / (w1 + w2)
    for warm in (0.0, None):
        res = Q.solve_inverse(p, (0.0, 0.0), (0.0, 0.0), "weighted_fit", pitch_stiffness=800.0, roll_stiffness=900.0,
                              warm_start=warm)
        assert res.success and res.preload > 100.0
        assert res.stiffness_matrix[0, 0] == pytest.approx(k_star, rel=1e-9)
        assert res.stiffness_matrix[1, 1] == pytest.approx(k_star, rel=1e-9)
        # both twins are listed, with equal values; the larger preload is returned
        (s1, v1), (s2, v2) = res.preload_minima
        assert s1 == pytest.approx(-s2, rel=1e-9) and v1 == pytest.approx(v2, rel=1e-9)
    k0 = Q.solve_inverse(p, (0.0, 0.0), (0.0, 0.0), "preload", preload=0.0).stiffness_matrix
    assert k0[0, 0] == pytest.approx(72.195, rel=1e-4)  # what the old local search returned


def _controller_limits(p):
    m = ControllerConfig().limit_margin        # the controller's planning margin (its default, 0.9)
    return replace(p.limits, max_leg_force=m * p.limits.max_leg_force,
                   max_chamber_pressure=m * p.limits.max_chamber_pressure)


def test_demo_stance_roll_error_does_not_depend_on_the_first_measurement():
    # the demo: 201 stance points, load scale 0.064, weighted fit 800 / 900 Nm/rad, the controller's
    # limits; warm chains started from the load-cell noise's preload (either sign) as the controller does
    p = rig()
    lim = _controller_limits(p)
    profile = G.load_stance_profile()
    _, pitch, torque = profile.sample(201)
    chains = {}
    for s0 in (+3.0, -3.0):
        warm, run = s0, []
        for b, t in zip(pitch, torque):
            res = Q.solve_inverse(p, (b, 0.0), (t * profile.body_mass * DEMO_LOAD_SCALE, 0.0), "weighted_fit",
                                  pitch_stiffness=800.0, roll_stiffness=900.0, limits=lim, warm_start=warm)
            assert res.success, res.reason
            run.append(res)
            warm = res
        chains[s0] = run
    plus, minus = chains[3.0], chains[-3.0]
    # the same (global) branch at every point, whatever the sign of the first measurement
    assert np.allclose([r.preload for r in plus], [r.preload for r in minus], rtol=0.0, atol=1e-6)
    roll_err = np.array([abs(r.stiffness_matrix[1, 1] / 900.0 - 1.0) for r in plus])
    assert np.max(roll_err[1:]) < 0.07  # the good branch (issue: <= 6.7 %; the other reaches 34.7 %)
    # and against brute force at every 40th point
    for i in range(0, 201, 40):
        r = plus[i]
        best = _brute_force(p, tuple(r.pose), tuple(r.external_torque), "weighted_fit", r, lim, n=401)
        assert _value(r, "weighted_fit") <= best + 1e-9
