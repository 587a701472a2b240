"""The inverse quasi-static problem (Table 2, Alg. 4/5 replaced): x, f (+ objective) -> q_a, q_f.

With pose and load fixed the leg forces are τ = tp + s n (vsm_control.model.quasistatic.preload);
the limits make an interval [s_lo, s_hi] of the preload s (limits.py); the objective picks s:
  pitch_stiffness / roll_stiffness  K_vv(s) = t (convex K_vv: targets.solve_stiffness_target,
      branch by the reference preload), 'weighted_fit' and 'min_energy' by the global 1-D search
      (scalar.global_minimize: the warm start only seeds it; the energy first by damped Newton from
      the seed, then pruned by its per-leg bound, and done without a grid where the live interval is
      certified convex, _energy_convex_on), 'min_force' exactly (piecewise
      linear), 'preload' given. The configuration at s is then computed to rounding level and
      verified (finish_inverse).
"""
from __future__ import annotations

import math
from functools import partial

from ..kinematics import PITCH, ROLL, _pose, leg_geometry_scalar
from ..params import Limits, VSMParams
from ..stiffness import stiffness_parts_scalar
from .limits import limit_check, limit_table, pose_violation, preload_interval, stroke_limits, vec
from .preload import PreloadFamily
from .results import EQUILIBRIUM_TOL, SPRING_TOL, InverseResult, Layout, make
from .scalar import convex_min, global_minimize
from .targets import AXIS_NAMES, TARGET_RTOL, fit_targets_unreachable, range_of, solve_stiffness_target, \
    target_reachable

OBJECTIVES = ("pitch_stiffness", "roll_stiffness", "weighted_fit", "min_energy", "min_force", "preload")
GLOBAL_OBJECTIVES = ("weighted_fit", "min_energy")   # several local minima possible: global search
TIE_RTOL = 1e-9             # minima whose values agree to this (relative) are a tie: the larger preload wins
_FORCE_RTOL = 1e-14         # final spring solve: |F(q_f) - τ| below this fraction of the chamber forces (~50 ulp)
_NAN3 = (math.nan, math.nan, math.nan)
INVERSE_ARRAYS = Layout(("pose", (2,)), ("external_torque", (2,)), ("actuator_lengths", (3,)),
                        ("spring_deflections", (3,)), ("leg_forces", (3,)), ("leg_lengths", (3,)),
                        ("kernel_direction", (3,)), ("stiffness_matrix", (2, 2)), ("stiffness_active", (2, 2)),
                        ("stiffness_passive", (2, 2)), ("stiffness_eigenvalues", (2,)), ("chamber_pressures", (3, 2)))


def _finite_or_none(value, name: str, positive: bool = False):
    if value is None:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name}: must be finite, got {value!r}")
    if positive and not v > 0.0:
        raise ValueError(f"{name}: must be > 0, got {value!r}")
    return v


def _infer_objective(objective, pitch_stiffness, roll_stiffness, preload) -> str:
    if objective is not None:
        if objective not in OBJECTIVES:
            raise ValueError(f"objective: must be one of {OBJECTIVES}, got {objective!r}")
        return objective
    if pitch_stiffness is not None and roll_stiffness is not None:
        return "weighted_fit"
    if pitch_stiffness is not None:
        return "pitch_stiffness"
    if roll_stiffness is not None:
        return "roll_stiffness"
    if preload is not None:
        return "preload"
    return "min_energy"


def _targets(objective, t_pitch, t_roll, weights, s_given) -> dict:
    if objective in ("pitch_stiffness", "roll_stiffness"):
        t = t_pitch if objective == "pitch_stiffness" else t_roll
        if t is None:
            raise ValueError(f"{objective}: required by objective '{objective}'")
        return {objective: t}
    if objective == "weighted_fit":
        if t_pitch is None or t_roll is None:
            raise ValueError("pitch_stiffness, roll_stiffness: both required by objective 'weighted_fit'")
        w = (1.0 / t_pitch ** 2, 1.0 / t_roll ** 2) if weights is None else vec(weights, 2, "weights", "(rad/Nm)^2")
        if w[0] < 0.0 or w[1] < 0.0 or w[0] + w[1] == 0.0:
            raise ValueError(f"weights: must be >= 0 and not both 0, got {weights!r}")
        return {"pitch_stiffness": t_pitch, "roll_stiffness": t_roll, "weights": list(w)}
    if objective == "preload":
        if s_given is None:
            raise ValueError("preload: required by objective 'preload'")
        return {"preload": s_given}
    return {}


def _reference(warm_start) -> tuple[float, tuple]:
    """(reference preload [N], seeds of the global search) of a warm start."""
    if warm_start is None:
        return 0.0, ()
    if isinstance(warm_start, InverseResult):
        s = warm_start.preload if math.isfinite(warm_start.preload) else 0.0
        return s, tuple(m[0] for m in warm_start.preload_minima) + (s,)
    s = _finite_or_none(warm_start, "warm_start")
    return s, (s,)


def _global_choice(minima) -> float:
    """The global minimum's preload; on a tie (values within TIE_RTOL) the larger preload.
    ArithmeticError when no minimum has a number for its value (the objective overflowed: NaN)."""
    valued = [(s, v) for s, v in minima if not math.isnan(v)]
    if not valued:
        raise ArithmeticError("the preload search found no minimum with a finite objective (NaN: a "
                              "stiffness target or load beyond what the model can evaluate)")
    best = min(v for _, v in valued)
    return max(s for s, v in valued if v <= best + TIE_RTOL * max(abs(best), 1e-12))


def _kernel_and_min_norm(jac, f):
    """(unit kernel n of J†ᵀ with sum(n) >= 0, minimum-norm forces tp = J† (J†ᵀJ†)⁻¹ f) or None
    at a singular pose."""
    (jb0, jg0), (jb1, jg1), (jb2, jg2) = jac
    n0 = jb1 * jg2 - jb2 * jg1  # cross product of J†'s two columns
    n1 = jb2 * jg0 - jb0 * jg2
    n2 = jb0 * jg1 - jb1 * jg0
    nn = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    m11 = jb0 * jb0 + jb1 * jb1 + jb2 * jb2
    m12 = jb0 * jg0 + jb1 * jg1 + jb2 * jg2
    m22 = jg0 * jg0 + jg1 * jg1 + jg2 * jg2
    det = m11 * m22 - m12 * m12
    if not nn > 1e-12 * (m11 + m22) or not det > 1e-24 * (m11 + m22) ** 2:
        return None
    if n0 + n1 + n2 < 0.0:
        nn = -nn
    y0 = (m22 * f[0] - m12 * f[1]) / det
    y1 = (m11 * f[1] - m12 * f[0]) / det
    return (n0 / nn, n1 / nn, n2 / nn), (jb0 * y0 + jg0 * y1, jb1 * y0 + jg1 * y1, jb2 * y0 + jg2 * y1)


def solve_inverse(params: VSMParams, pose, external_torque=(0.0, 0.0), objective: str | None = None, *,
                  pitch_stiffness: float | None = None, roll_stiffness: float | None = None,
                  weights=None, preload: float | None = None, warm_start=None,
                  limits: Limits | None = None, spring_stroke_limits=None,
                  report_range: bool = True) -> InverseResult:
    """Actuator lengths q_a and spring deflections q_f that hold pose x [rad] under the load
    f = external_torque [Nm] (J†ᵀτ = f), with the internal preload chosen for ``objective``.

    objective: one of OBJECTIVES (None: inferred from the targets given; default 'min_energy').
    pitch_stiffness / roll_stiffness: targets for K_bb / K_gg [Nm/rad] (both: 'weighted_fit').
    weights: (w_b, w_g) of 'weighted_fit' [(rad/Nm)²] (default 1/t²). preload: s [N] for 'preload'.
    warm_start: a previous InverseResult or a preload value [N]: picks the stiffness branch of a
        single target; seeds (only speeds up) the global search of 'weighted_fit' / 'min_energy'.
    limits: override of params.limits (e.g. relaxed limits for an offline study).
    spring_stroke_limits: per-leg |q_f| limits (3,) [m] tighter than limits.spring_strokes.
    report_range: make reachable_range (pitch and roll) available, computed on first access; False:
        not available except when the solve needed it (unreachable target, weighted_fit).

    Failure codes: 'pose_outside_workspace', 'singular_pose', 'infeasible_limits',
    'stiffness_target_unreachable', 'preload_outside_range', 'unstable_equilibrium',
    'no_convergence'. On 'stiffness_target_unreachable' the nearest admissible configuration
    (weighted_fit: the best fit; a target counts as unreachable when it lies outside its own
    reachable range) is returned with the reachable ranges in ``reason`` and ``reachable_range``
    (success False, configuration_valid True): callers must check ``success`` before commanding it.
    """
    beta, gamma = _pose(pose)
    f = vec(external_torque, 2, "external_torque", "Nm")
    objective = _infer_objective(objective, pitch_stiffness, roll_stiffness, preload)
    t_pitch = _finite_or_none(pitch_stiffness, "pitch_stiffness", True)
    t_roll = _finite_or_none(roll_stiffness, "roll_stiffness", True)
    s_given = _finite_or_none(preload, "preload")
    targets = _targets(objective, t_pitch, t_roll, weights, s_given)
    s_ref, seeds = _reference(warm_start)
    lim = params.limits if limits is None else limits
    stroke = stroke_limits(lim, spring_stroke_limits)
    violation = pose_violation(lim, beta, gamma)
    if violation:
        return _fail_inverse(objective, beta, gamma, f, "pose_outside_workspace", violation, targets=targets)

    laws = params.laws
    lengths, jac, hess = leg_geometry_scalar(params, beta, gamma)
    kernel = _kernel_and_min_norm(jac, f)
    if kernel is None:
        return _fail_inverse(objective, beta, gamma, f, "singular_pose", "J† loses rank at this pose",
                             targets=targets, lengths=lengths)
    n, tp = kernel
    table = limit_table(laws, lim, stroke)
    bounds = preload_interval(table, lengths, n, tp)
    if bounds[0] is None:
        return _fail_inverse(objective, beta, gamma, f, "infeasible_limits", bounds[1], targets=targets,
                             lengths=lengths, n=n, preload_range=bounds[2])
    s_lo, s_hi = bounds
    prob = PreloadFamily(laws, lengths, jac, hess, n, tp, ROLL if objective == "roll_stiffness" else PITCH)
    reachable: dict = {}
    status, reason, fit_unreachable, minima = "ok", "", None, ()

    if objective in ("pitch_stiffness", "roll_stiffness"):
        t = targets[objective]
        s, ok, rng = solve_stiffness_target(prob, t, s_lo, s_hi, min(max(s_ref, s_lo), s_hi), False)
        if rng is not None:
            reachable[objective] = rng
        if not ok:
            status = "stiffness_target_unreachable"
            reason = (f"{objective.replace('_', ' ')} target {t:.6g} Nm/rad is outside the reachable range "
                      f"[{rng[0]:.6g}, {rng[1]:.6g}] Nm/rad at this pose and load; nearest admissible returned")
    elif objective == "weighted_fit":
        s, minima, fit_unreachable = _weighted_fit(prob, targets, s_lo, s_hi, seeds, reachable)
    elif objective == "min_energy":
        minima = tuple(global_minimize(prob.energy, s_lo, s_hi, (min(max(0.0, s_lo), s_hi), *seeds),
                                       scale=_preload_scale(laws, n),
                                       bound=partial(_energy_bound, table, n, tp),
                                       convex_on=partial(_energy_convex_on, laws, n, tp), descend=True)[0])
        s = _global_choice(minima)
    elif objective == "min_force":
        s = _min_max_force(tp, n, s_lo, s_hi)
    else:  # preload
        s = s_given
        if not s_lo <= s <= s_hi:
            status = "preload_outside_range"
            reason = f"preload {s:.6g} N outside the admissible range [{s_lo:.6g}, {s_hi:.6g}] N"
            s = min(max(s, s_lo), s_hi)
    iterations = prob.evals
    src = (laws, lengths, jac, hess, n, tp, s_lo, s_hi)  # for the lazy reachable_range
    return finish_inverse(table, objective, beta, gamma, f, prob, s, (s_lo, s_hi), targets, reachable, status,
                          reason, iterations, partial(range_of, src) if report_range else None, fit_unreachable,
                          minima)


def _weighted_fit(prob: PreloadFamily, targets: dict, s_lo: float, s_hi: float, seeds, reachable: dict):
    """Global minimum of Phi(s) = w_b (K_bb - t_b)² + w_g (K_gg - t_g)² on [s_lo, s_hi]:
    (s, minima, unreachable-target reason or None). The reachability rule (fit_targets_unreachable)
    is decided from the search's samples where they suffice: max K_vv is at an end (convexity), and
    a sample at or below the target proves min K_vv <= t."""
    t_b, t_g = targets["pitch_stiffness"], targets["roll_stiffness"]
    w0, w1 = targets["weights"]
    samples = []

    def fun(s):
        both = prob.both_entries(s)
        samples.append((s, both))
        (vb, b1, b2), (vg, g1, g2) = both
        eb, eg = vb - t_b, vg - t_g
        return (w0 * eb * eb + w1 * eg * eg, 2.0 * (w0 * eb * b1 + w1 * eg * g1),
                2.0 * (w0 * (b1 * b1 + eb * b2) + w1 * (g1 * g1 + eg * g2)))

    def bound(best):
        """Preloads outside which Phi > best: K_vv is convex, so its tangent at any sample is a
        lower bound; where a tangent exceeds t_v + sqrt(best / w_v), Phi exceeds best."""
        lo, hi = -math.inf, math.inf
        root = math.sqrt(best) * (1.0 + 1e-9)
        for axis, t, w in ((PITCH, t_b, w0), (ROLL, t_g, w1)):
            if w > 0.0:
                r = t + root / math.sqrt(w) + 1e-12 * t
                for x, both in samples:
                    k, d1, _ = both[axis]
                    if d1 < 0.0:
                        c = x + (r - k) / d1
                        if c > lo:
                            lo = c
                    elif d1 > 0.0:
                        c = x + (r - k) / d1
                        if c < hi:
                            hi = c
        return lo, hi

    # cold: the interval's ends seed the search (their tangents bound it); warm: the previous
    # minima alone (their tangents bound it tighter, the ends are sampled only if still live)
    minima = tuple(global_minimize(fun, s_lo, s_hi, tuple(seeds) or (s_lo, s_hi),
                                   scale=_preload_scale(prob.laws, prob.n), bound=bound)[0])
    s = _global_choice(minima)
    unmet = []
    for (axis, name), t, w in zip(AXIS_NAMES, (t_b, t_g), (w0, w1)):
        if w == 0.0:
            continue
        tol = 1e3 * TARGET_RTOL * max(1.0, t)
        # samples at or below and at or above t: K_vv is continuous, so t is reached in between
        if any(both[axis][0] <= t + tol for _, both in samples) and \
                any(both[axis][0] >= t - tol for _, both in samples):
            continue
        for x in (s_lo, s_hi):  # the rest of the rule needs the ends (max K_vv is at one of them)
            if not any(y == x for y, _ in samples):
                fun(x)
        ends = [both for x, both in samples if x == s_lo or x == s_hi]
        if ends and t > max(e[axis][0] for e in ends) + tol:
            unmet.append(name)
            continue
        if len(ends) == 2 and any(both[axis][0] <= t + tol for _, both in samples):
            continue
        x, both = min(samples, key=lambda item: item[1][axis][0])
        if not target_reachable(prob, axis, t, x, s_lo, s_hi, tol, both[axis]):
            unmet.append(name)
    if s_lo == s_hi:  # degenerate interval: the general rule
        unmet = fit_targets_unreachable(prob, ((t_b, w0), (t_g, w1)), s, s_lo, s_hi)
    if not unmet:
        return s, minima, None
    for axis, name in AXIS_NAMES:
        reachable[name] = _range_from_samples(prob, axis, samples, s_lo, s_hi)
    reason = "; ".join(
        f"{name.replace('_', ' ')} target {targets[name]:.6g} Nm/rad is outside its reachable range "
        f"[{reachable[name][0]:.6g}, {reachable[name][1]:.6g}] Nm/rad" for name in unmet)
    # reported only if the best fit is otherwise a valid configuration (checked by the finish)
    return s, minima, reason + " at this pose and load; best weighted fit returned"


def _range_from_samples(prob: PreloadFamily, axis: int, samples, s_lo: float, s_hi: float) -> tuple[float, float]:
    """(min, max) of K_vv (axis PITCH or ROLL) over [s_lo, s_hi] as targets.range_of, reusing the
    weighted fit's samples [(s, both_entries(s))] (the ends among them) as the convex minimisation's
    history; range_of when the ends were not sampled (degenerate interval)."""
    hist = [(x, *both[axis]) for x, both in samples]
    ends = {x: h[1:] for x, *h in ((x, x, *both[axis]) for x, both in samples) if x == s_lo or x == s_hi}
    if len(ends) != 2:
        return range_of((prob.laws, prob.lengths, prob.jac, prob.hess, prob.n, prob.tp, s_lo, s_hi), axis)
    lo_v, hi_v = ends[s_lo], ends[s_hi]
    prob.select(axis)
    _, k_min = convex_min(prob.kvv, hist, s_lo, s_hi, lo_v, hi_v, TARGET_RTOL * max(1.0, lo_v[0], hi_v[0]))
    return (min(k_min, lo_v[0], hi_v[0]), max(lo_v[0], hi_v[0]))


def _preload_scale(laws, n) -> float:
    """Preload scale [N] over which the objectives bend most: the smallest spring force scale
    (A (p0_a + p0_b) / 2, the chamber force at the filling pressure) over the kernel component."""
    return min(0.5 * law.area * (law.p0_a + law.p0_b) / max(abs(ni), 1e-3) for law, ni in zip(laws, n))


def _energy_bound(table, n, tp, best: float, newton_steps: int = 4) -> tuple[float, float]:
    """Preloads outside which the stored energy E(s) = sum e_i(τ_i(s)) exceeds `best` [J]: each
    e_i is convex in q with its minimum e_i,min at F_i(q) = 0, so E >= e_i + sum_j≠i e_j,min and
    e_i(q) <= best - sum_j≠i e_j,min bounds q, hence τ_i and s. The q bounds come from Newton
    steps on e_i from the admissible deflection range inwards (monotone: they stay outside the
    root, so the bound is conservative); e_i and F_i = -e_i' from one pair of chamber powers."""
    laws = table.laws
    e_sum = sum(law.energy_min for law in laws)
    lo, hi = -math.inf, math.inf
    for i, law in enumerate(laws):
        ni = n[i]
        if -1e-12 < ni < 1e-12:
            continue
        budget = best - (e_sum - law.energy_min)
        q0 = law.q_zero_force
        q_lo, _, q_hi, _ = table.bounds[i]
        da, db, ca, cb, mk, k1 = law.d_a, law.d_b, law.c_a, law.c_b, -law.kappa, law.kappa - 1.0
        e0 = ca * law.e_a0 + cb * law.e_b0
        forces = []
        for q, side in ((q_lo, -1.0), (q_hi, 1.0)):  # e'(q) = -F(q); the root lies between q0 and q
            if (q - q0) * side > 0.0:
                for _ in range(newton_steps):
                    pa = ca * (da + q) ** mk
                    pb = cb * (db - q) ** mk
                    e = (pa * (da + q) + pb * (db - q) - e0) / k1
                    if e <= budget:
                        break
                    q += (e - budget) / (pa - pb)
            else:
                q = q0
            forces.append(ca * (da + q) ** mk - cb * (db - q) ** mk)
        t_hi, t_lo = forces  # F decreasing: the force bounds of the deflection bounds
        a, b = (t_lo - tp[i]) / ni, (t_hi - tp[i]) / ni
        if ni < 0.0:
            a, b = b, a
        if a > lo:
            lo = a
        if b < hi:
            hi = b
    return lo, hi


def _energy_convex_on(laws, n, tp, lo: float, hi: float, depth: int = 3) -> bool:
    """Whether E(s) is convex on [lo, hi]. E'' = sum n_i² e_i''(τ_i) with e_i'' = d²e_i/dτ² (E is a
    sum of the e_i composed with affine τ_i(s)): convex when every leg's force stays where its e(τ)
    is convex (SpringLaw.energy_convex_forces), else when sum n_i² (lower bound of e_i'' over the
    leg's force range, SpringLaw.energy_curvature_floor) > 0 on [lo, hi] or on both halves of it
    (recursively, `depth` levels: the legs' worst cases lie at different preloads)."""
    ranges = []
    inside = True
    for law, ni, ti in zip(laws, n, tp):
        t_lo, t_hi = law.energy_convex_forces
        a, b = ti + lo * ni, ti + hi * ni
        if a > b:
            a, b = b, a
        if inside and not (t_lo <= a and b <= t_hi):
            inside = False
        ranges.append((a, b))
    if inside or sum(ni * ni * law.energy_curvature_floor(a, b) for law, ni, (a, b) in zip(laws, n, ranges)) > 0.0:
        return True
    mid = 0.5 * (lo + hi)
    return depth > 0 and _energy_convex_on(laws, n, tp, lo, mid, depth - 1) and \
        _energy_convex_on(laws, n, tp, mid, hi, depth - 1)


def _min_max_force(tp, n, s_lo: float, s_hi: float) -> float:
    """argmin_s max_i |tp_i + s n_i| on [s_lo, s_hi] (convex piecewise linear: exact by candidates)."""
    cands = [s_lo, s_hi]
    for i in range(3):
        if n[i] != 0.0:
            cands.append(-tp[i] / n[i])
        for j in range(i + 1, 3):
            for sign in (1.0, -1.0):
                den = n[i] - sign * n[j]
                if den != 0.0:
                    cands.append((sign * tp[j] - tp[i]) / den)
    best_s, best_v = s_lo, math.inf
    for s in cands:
        if s_lo <= s <= s_hi:
            v = max(abs(tp[i] + s * n[i]) for i in range(3))
            if v < best_v:
                best_s, best_v = s, v
    return best_s


def _fail_inverse(objective, beta, gamma, f, status, reason, *, targets=None, reachable=None,
                  preload_range=(math.nan, math.nan), iterations=0, n=_NAN3, lengths=_NAN3) -> InverseResult:
    nan = math.nan
    flat = [beta, gamma, f[0], f[1], *_NAN3, *_NAN3, *_NAN3, *lengths, *n]
    arrays = INVERSE_ARRAYS.split(flat + [nan] * (INVERSE_ARRAYS.size - len(flat)))
    return InverseResult(success=False, status=status, reason=reason, objective=objective, preload=nan,
                         preload_range=tuple(preload_range), spring_energy=nan, targets=dict(targets or {}),
                         iterations=iterations, residuals={}, violations=(), _reachable=dict(reachable or {}),
                         **arrays)


def finish_inverse(table, objective, beta, gamma, f, prob: PreloadFamily, s, s_range, targets, reachable, status,
                   reason, iterations, range_source=None, fit_unreachable: str | None = None,
                   minima=()) -> InverseResult:
    """The configuration at preload s, computed exactly and verified: deflections solved to rounding
    level (SpringLaw.leg_state from the last evaluation, then the force residual checked against
    _FORCE_RTOL of the chamber forces, the monotone inverse if it is not met), forces, pressures,
    energy and K from them; residuals, every limit, stability and the stiffness target checked.
    fit_unreachable: the weighted fit's unreachable-target reason, reported when the configuration
    passes the checks (a limit violation, non-convergence or instability is the more basic failure)."""
    n, tp, lengths, jac, hess, laws = prob.n, prob.tp, prob.lengths, prob.jac, prob.hess, prob.laws
    prob.legs(s)
    check, force_max, chamber_max = table.check, table.force_max, table.chamber_force_max
    q_f, q_a, taus, ks, pressures = [0.0] * 3, [0.0] * 3, [0.0] * 3, [0.0] * 3, [0.0] * 6
    res_spring = energy = t_b = t_g = 0.0
    within = True
    for i in (0, 1, 2):
        law = laws[i]
        tau_req = tp[i] + s * n[i]
        x = prob.q[i]
        fa, fb, k, e = law.chamber_state(x)
        r = fa - fb - tau_req
        tol = _FORCE_RTOL * (fa + fb)
        if r > tol or r < -tol:
            x = law.deflection_safe(tau_req)
            fa, fb, k, e = law.chamber_state(x)
            r = fa - fb - tau_req
        # the state of the final pass as computed (no extrapolation)
        tau = fa - fb
        qa = lengths[i] - x
        q_f[i] = x
        q_a[i] = qa
        taus[i] = tau
        ks[i] = k
        inv_area = 1.0 / law.area
        pressures[2 * i] = fa * inv_area
        pressures[2 * i + 1] = fb * inv_area
        if r < 0.0:
            r = -r
        if r > res_spring:
            res_spring = r
        energy += e
        t_b += tau * jac[i][0]
        t_g += tau * jac[i][1]
        qa_min, qa_max, qf_max = check[i]
        if not (qa_min <= qa <= qa_max and -qf_max <= x <= qf_max and -force_max <= tau <= force_max
                and fa <= chamber_max[i] and fb <= chamber_max[i]):
            within = False
    res_kin = max(abs(lengths[0] - q_a[0] - q_f[0]), abs(lengths[1] - q_a[1] - q_f[1]),
                  abs(lengths[2] - q_a[2] - q_f[2]))
    (a11, a12, a22), (p11, p12, p22) = stiffness_parts_scalar(jac, hess, taus, ks)
    k11, k12, k22 = a11 + p11, a12 + p12, a22 + p22
    mean = 0.5 * (k11 + k22)
    rad = math.hypot(0.5 * (k11 - k22), k12)
    e_lo, e_hi = mean - rad, mean + rad  # eigenvalues as eig_sym2; eigenvectors on first access
    res_eq = math.hypot(t_b - f[0], t_g - f[1])
    residuals = {"equilibrium": res_eq, "spring": res_spring, "kinematic": res_kin}
    if objective in ("pitch_stiffness", "roll_stiffness"):
        residuals["target"] = (k11 if objective == "pitch_stiffness" else k22) - targets[objective]
    elif objective == "weighted_fit":
        residuals["target"] = math.hypot(k11 - targets["pitch_stiffness"], k22 - targets["roll_stiffness"])
    violations = () if within else limit_check(table.lim, q_a, q_f, taus, pressures, table.stroke)
    if status == "ok":
        if violations:
            status, reason = "infeasible_limits", "; ".join(violations)
        elif not (res_eq < EQUILIBRIUM_TOL and res_spring < SPRING_TOL):
            status, reason = "no_convergence", (
                f"equilibrium residual {res_eq:.3g} Nm, spring residual {res_spring:.3g} N")
        elif not e_lo > 0.0:
            status, reason = "unstable_equilibrium", (
                f"stiffness eigenvalues ({e_lo:.6g}, {e_hi:.6g}) Nm/rad: the configuration is not stable")
        elif objective in ("pitch_stiffness", "roll_stiffness") and \
                abs(residuals["target"]) > 1e3 * TARGET_RTOL * max(1.0, targets[objective]):
            status, reason = "no_convergence", f"stiffness target residual {residuals['target']:.3g} Nm/rad"
        elif fit_unreachable is not None:
            status, reason = "stiffness_target_unreachable", fit_unreachable
    arrays = INVERSE_ARRAYS.split((beta, gamma, f[0], f[1], *q_a, *q_f, *taus, *lengths, *n, k11, k12, k12, k22,
                                   a11, a12, a12, a22, p11, p12, p12, p22, e_lo, e_hi, *pressures))
    arrays.update(success=status == "ok", status=status, reason=reason, objective=objective, preload=float(s),
                  preload_range=(float(s_range[0]), float(s_range[1])), spring_energy=energy, targets=targets,
                  iterations=iterations, residuals=residuals, violations=violations, preload_minima=tuple(minima),
                  _reachable=reachable, _range_source=range_source)
    return make(InverseResult, arrays)
