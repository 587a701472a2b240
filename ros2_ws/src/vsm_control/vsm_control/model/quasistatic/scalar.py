"""The 1-D scalar solvers of the inverse problem (functions of the preload s [N]).

Every `fun` returns (value, d1, d2): the value and its first and second derivatives.
  model_step / final_step / rtsafe: safeguarded quadratic-model (then Newton) root finding in a
      bracket, with the last step taken without evaluation when its predicted residual is small;
  convex_min: minimum of a convex function reusing earlier evaluations;
  global_minimize: every local minimum of a smooth function on an interval (sampling with a
      curvature-aware check between samples, then safeguarded Newton in each bracket), so the
      caller gets the global one; a stationary point counts as a minimum only with d2 > 0.
"""
from __future__ import annotations

import bisect
import math

# global_minimize: the largest gap between the initial samples, as a fraction of the interval
GLOBAL_MAX_GAP = 0.25
# global_minimize: Newton in a bracket stops when the predicted decrease d1^2 / (2 d2) is below
# this fraction of max(1, |value|); the last step is then taken without evaluation (its error is
# second order in that step)
GLOBAL_FTOL = 1e-10
GLOBAL_MAX_EVALS = 200


def model_step(g: float, d1: float, d2: float):
    """Step to the root of the local quadratic model g + d1 δ + d2 δ²/2 that lies in the Newton
    direction (the root nearest 0, written without cancellation); the Newton step -g/d1 when the
    model has no real root; None when d1 = 0."""
    if d1 == 0.0:
        return None
    disc = d1 * d1 - 2.0 * d2 * g
    if disc <= 0.0:
        return -g / d1
    return -2.0 * g / (d1 + math.copysign(math.sqrt(disc), d1))


def final_step(x: float, g: float, d1: float, d2: float, tol: float, lo: float, hi: float, other=None):
    """The point of a last step from x (residual g = value - target, derivatives d1, d2) if it
    lands in [lo, hi] (any order) and its predicted residual is small, else None. The caller
    does not evaluate there: the final configuration is computed and verified by the inverse's finish.

    Without an earlier point: the Newton step if its predicted residual |d2/2 δ²| < tol/10. With
    other = (s, d2) of an earlier evaluation also: the root of the quadratic model (_model_step)
    corrected by one Newton step on the cubic term d3 δ³/6, d3 = (d2 - d2_other) / (x - s_other),
    if |d3 δ³/6| < tol/20 (the finite-difference d3 is only an estimate: half the Newton margin)."""
    if d1 == 0.0:
        return None
    step = -g / d1
    if 0.5 * d2 * step * step > 0.1 * tol or 0.5 * d2 * step * step < -0.1 * tol:
        if other is None or other[0] == x:
            return None
        disc = d1 * d1 - 2.0 * d2 * g  # _model_step, inline (hot path)
        if disc > 0.0:
            step = -2.0 * g / (d1 + math.copysign(math.sqrt(disc), d1))
        cubic = (d2 - other[1]) / (x - other[0]) * step * step * step / 6.0
        if cubic > 0.05 * tol or cubic < -0.05 * tol:
            return None
        slope = d1 + d2 * step
        if slope * d1 <= 0.0:
            return None
        step -= cubic / slope
    x_new = x + step
    if lo < hi:
        return x_new if lo <= x_new <= hi else None
    return x_new if hi <= x_new <= lo else None


def rtsafe(fun, target: float, lo: float, hi: float, x: float, val: float, d1: float, tol_f: float,
            max_iter: int = 60, d2: float = math.inf, other=None):
    """Root of fun(x)[0] = target between lo (value < target) and hi (value > target), in any
    order: quadratic-model (then Newton) steps safeguarded by bisection, starting at x with known
    (val, d1, d2); other = (s, d2) of an earlier evaluation (see final_step). fun returns
    (value, d1, d2). Returns (x, value, iterations); value is nan when the last step was taken
    without evaluation (see final_step)."""
    for it in range(1, max_iter + 1):
        g = val - target
        if abs(g) <= tol_f:
            return x, val, it
        if g < 0.0:
            lo = x
        else:
            hi = x
        xf = final_step(x, g, d1, d2, tol_f, lo, hi, other)
        if xf is not None:
            return xf, math.nan, it
        a, b = (lo, hi) if lo < hi else (hi, lo)
        step = model_step(g, d1, d2) if d2 != math.inf else None
        x_new = x + step if step is not None else math.nan
        if not a < x_new < b:
            x_new = x - g / d1 if d1 != 0.0 else math.nan
            if not a < x_new < b:
                x_new = 0.5 * (a + b)
        if abs(x_new - x) <= 1e-15 * max(1.0, abs(x)):
            return x_new, fun(x_new)[0], it
        other = (x, d2)
        x = x_new
        val, d1, d2 = fun(x)
    return x, val, max_iter


def convex_min(fun, hist, s_lo: float, s_hi: float, lo_v, hi_v, tol: float, max_iter: int = 60):
    """(argmin, min) of a convex fun (value, d1, d2) on [s_lo, s_hi], reusing the evaluations in
    hist [(s, value, d1, d2)]: Newton on fun' from the known point of smallest slope, bracketed;
    stops when the predicted remaining decrease d1²/(2 d2) is below tol (value extrapolated)."""
    if lo_v[1] >= 0.0:
        return s_lo, lo_v[0]
    if hi_v[1] <= 0.0:
        return s_hi, hi_v[0]
    a, b = s_lo, s_hi  # fun'(a) < 0 < fun'(b)
    best = None
    for s, v, g1, g2 in hist:
        if g1 < 0.0 and s > a:
            a = s
        elif g1 > 0.0 and s < b:
            b = s
    for item in hist:
        if a <= item[0] <= b and (best is None or abs(item[2]) < abs(best[2])):
            best = item
    x, v, g1, g2 = best if best is not None else (0.5 * (a + b), *fun(0.5 * (a + b)))
    for _ in range(max_iter):
        if g2 > 0.0:
            step = g1 / g2
            if 0.5 * g1 * step <= tol and a <= x - step <= b:
                return x - step, v - 0.5 * g1 * step
            x_new = x - step
        else:
            x_new = math.nan
        if not a < x_new < b:
            x_new = 0.5 * (a + b)
        if b - a <= 1e-13 * max(1.0, abs(x_new)):
            return x_new, fun(x_new)[0]
        x = x_new
        v, g1, g2 = fun(x)
        if g1 < 0.0:
            a = x
        else:
            b = x
    return x, v




# --------------------------------------------------------------------------------------------
# global minimisation on an interval
# --------------------------------------------------------------------------------------------
def _slope_right(d1: float, d2: float) -> int:
    """Sign of fun' just right of a point with fun' = d1, fun'' = d2 (0: undecided)."""
    if d1 != 0.0:
        return 1 if d1 > 0.0 else -1
    return 1 if d2 > 0.0 else (-1 if d2 < 0.0 else 0)


def _slope_left(d1: float, d2: float) -> int:
    """Sign of fun' just left of a point."""
    if d1 != 0.0:
        return 1 if d1 > 0.0 else -1
    return -1 if d2 > 0.0 else (1 if d2 < 0.0 else 0)


def hidden_stationary_point(x0: float, g0: float, c0: float, x1: float, g1: float, c1: float):
    """A point inside (x0, x1) where fun' may change sign although the end slopes g0, g1 do not
    say so, else None. Model: the cubic Hermite interpolant of fun' from (g0, c0) at x0 and (g1, c1)
    at x1 (c = fun''); when it has more sign changes than the ends imply, its interior extremum of
    largest magnitude is returned (a sample there separates the hidden stationary points)."""
    h = x1 - x0
    m0, m1 = h * c0, h * c1
    b = 3.0 * (g1 - g0) - 2.0 * m0 - m1
    c = 2.0 * (g0 - g1) + m0 + m1
    # p(t) = g0 + m0 t + b t^2 + c t^3, p'(t) = m0 + 2 b t + 3 c t^2: its extrema in (0, 1)
    if c != 0.0:
        disc = b * b - 3.0 * c * m0
        if disc < 0.0:
            return None
        r = math.sqrt(disc)
        ta, tb = (-b - r) / (3.0 * c), (-b + r) / (3.0 * c)
        if ta > tb:
            ta, tb = tb, ta
    elif b != 0.0:
        ta = tb = -m0 / (2.0 * b)
    else:
        return None
    ext = [(t, g0 + t * (m0 + t * (b + t * c))) for t in ((ta, tb) if ta != tb else (ta,)) if 0.0 < t < 1.0]
    if not ext:
        return None
    changes = 0
    u = g0
    for _, v in ext:
        changes += (u < 0.0 < v) or (v < 0.0 < u)
        u = v
    changes += (u < 0.0 < g1) or (g1 < 0.0 < u)
    if changes <= ((g0 < 0.0 < g1) or (g1 < 0.0 < g0)):
        return None
    t = ext[0][0] if len(ext) == 1 or abs(ext[0][1]) >= abs(ext[1][1]) else ext[1][0]
    return x0 + t * h


def _hermite_root(x0: float, g0: float, c0: float, x1: float, g1: float, c1: float) -> float:
    """Root in (x0, x1) of the cubic Hermite model of fun' (g = fun', c = fun'' at both ends,
    g0 < 0 < g1): a few Newton steps on the cubic from its linear-interpolation root, kept inside
    the interval (bisection of the model otherwise)."""
    h = x1 - x0
    m0, m1 = h * c0, h * c1
    b = 3.0 * (g1 - g0) - 2.0 * m0 - m1
    c = 2.0 * (g0 - g1) + m0 + m1
    lo, hi = 0.0, 1.0
    t = g0 / (g0 - g1)
    for _ in range(8):
        p = g0 + t * (m0 + t * (b + t * c))
        if p < 0.0:
            lo = t
        else:
            hi = t
        dp = m0 + t * (2.0 * b + 3.0 * t * c)
        tn = t - p / dp if dp > 0.0 else 0.5 * (lo + hi)
        if not lo < tn < hi:
            tn = 0.5 * (lo + hi)
        if abs(tn - t) < 1e-12:
            break
        t = tn
    return x0 + t * h


def converged_step(x: float, v: float, g: float, c: float, ftol: float, lo: float, hi: float):
    """(x*, value*) of the last Newton step from x (value v, fun' = g, fun'' = c) when its predicted
    decrease g² / (2c) is below ftol max(1, |v|) and x* lies in (lo, hi), else None: the step is
    then taken without evaluation (its error is second order in the step)."""
    if c > 0.0:
        dec = 0.5 * g * g / c
        if dec <= ftol * (v if v > 1.0 else (-v if v < -1.0 else 1.0)):
            xn = x - g / c
            if lo < xn < hi:
                return xn, v - dec
    return None


def _refine_bracket(fun, lo: float, lo_v, hi: float, hi_v, ftol: float, budget: int):
    """Local minimum inside (lo, hi) where fun'(lo) < 0 < fun'(hi): the converged Newton step of
    the end nearer the minimum when there is one (no evaluation), else first the root of the cubic
    Hermite model of fun' over the bracket, then Newton on fun' from the best point, safeguarded
    by bisection; the last Newton step is taken without evaluation once its predicted decrease
    d1^2/(2 d2) is below ftol max(1, |value|). Returns (x, value, evaluations)."""
    x, (v, g, c) = (lo, lo_v) if abs(lo_v[1]) <= abs(hi_v[1]) else (hi, hi_v)
    done = converged_step(x, v, g, c, ftol, lo, hi)
    if done is not None:
        return done[0], done[1], 0
    evals = 0
    xn = _hermite_root(lo, lo_v[1], lo_v[2], hi, hi_v[1], hi_v[2])
    while True:
        if evals:
            done = converged_step(x, v, g, c, ftol, lo, hi)
            if done is not None:
                return done[0], done[1], evals
            if c > 0.0:
                xn = x - g / c
        if not lo < xn < hi:
            xn = 0.5 * (lo + hi)
        if hi - lo <= 1e-13 * max(1.0, abs(xn)) or evals >= budget:
            return x, v, evals
        v, g, c = fun(xn)
        evals += 1
        x = xn
        if g < 0.0:
            lo = x
        elif g > 0.0 or c <= 0.0:  # a stationary point that is no minimum: fun' > 0 just left of it
            hi = x
        else:
            return x, v, evals
        xn = math.nan


def _descend(fun, done: dict, a: float, b: float, ftol: float, max_step: float, max_evals: int = 6) -> None:
    """Damped Newton steps on fun' from the best sample in `done` (steps at most max_step long,
    halved once when they do not descend) inside [a, b] until one has converged (converged_step:
    it is not evaluated); every evaluation is added to `done`."""
    x = min(done, key=lambda s: done[s][0])
    v, g, c = done[x]
    for _ in range(max_evals):
        if c <= 0.0 or converged_step(x, v, g, c, ftol, a, b) is not None:
            return
        step = -g / c
        if step > max_step or step < -max_step:
            step = max_step if step > 0.0 else -max_step
        xn = min(max(x + step, a), b)
        if xn == x or xn in done:
            return
        r = done[xn] = fun(xn)
        if not r[0] < v:
            xn = 0.5 * (x + xn)
            if xn in done:
                return
            r = done[xn] = fun(xn)
            if not r[0] < v:
                return
        x, (v, g, c) = xn, r


def _live_minimum(done: dict, lo: float, hi: float, ftol: float):
    """On a live interval where fun is certified convex: the converged Newton step of a sample
    inside it (the unique stationary point, hence the minimum there), else None."""
    for x, (v, g, c) in done.items():
        if lo < x < hi:
            out = converged_step(x, v, g, c, ftol, lo, hi)
            if out is not None:
                return out
    return None


def global_minimize(fun, a: float, b: float, seeds=(), *, center: float = 0.0, scale: float | None = None,
                    bound=None, convex_on=None, descend: bool = False, max_gap: float = GLOBAL_MAX_GAP,
                    ftol: float = GLOBAL_FTOL, max_evals: int = GLOBAL_MAX_EVALS):
    """Every local minimum of a smooth fun (value, d1, d2) on [a, b] that can be the global one:
    (minima, evaluations), minima a list of (x, value) in increasing x (the global one is the
    smallest value).

    Samples: `seeds` (default: `center`; e.g. the previous solution's minima: they only make it faster),
    with `descend` damped Newton steps from the best of them (a good incumbent for the bound; steps
    at most `scale` long), the ends of
    the live interval and a grid whose gaps are at most max_gap of it in
    u = asinh((x - center) / scale) (uniform in x without a scale): dense where the objective bends
    (near center), sparse far out. The live interval is [a, b], or, with bound(best) (optional, from
    the caller's structure, rigorous: an interval outside which fun > best), the part of it the
    bound leaves, shrunk again after each grid until it stops shrinking. convex_on(lo, hi)
    (optional, rigorous) certifies fun convex on the live interval: then no grid is needed, and a
    sample inside it whose Newton step has converged is the minimum (no further evaluation).
    Between neighbouring samples fun' is modelled by its cubic Hermite
    interpolant from (fun', fun'') at both ends; where that model changes sign more often than the
    end slopes imply, a sample at the model's extremum is added (repeatedly). Then every bracket
    with fun' going from - to + holds a local minimum, found by safeguarded Newton
    (_refine_bracket); an end is a minimum when fun' points into the interval there; a sample with
    fun' = 0 is one only if fun'' > 0 (the curvature check: a maximum is never returned).
    Assumption (checked by the brute-force tests): no feature narrower than the cubic model
    resolves between samples (the objectives are sums of three smooth spring terms)."""
    if not b - a > 1e-12 * max(1.0, abs(a), abs(b)):
        x = 0.5 * (a + b)
        return [(x, fun(x)[0])], 1
    inv = 0.0 if scale is None else 1.0 / scale
    asinh, sinh = math.asinh, math.sinh
    done = {}
    for x in seeds or (center,):
        if x is not None and x - x == 0.0:
            x = a if x < a else (b if x > b else x)
            if x not in done:
                done[x] = fun(x)
    if descend:
        _descend(fun, done, a, b, ftol, (b - a) if scale is None else scale)
    best = min(r[0] for r in done.values())
    lo, hi = a, b
    if bound is not None:
        nlo, nhi = bound(best)
        if max(nlo, a) <= min(nhi, b):
            lo, hi = max(nlo, a), min(nhi, b)
    for _ in range(6):  # grid the live interval, shrink it by the bound, until it holds
        convex = convex_on is not None and convex_on(lo, hi)
        if convex:
            found = _live_minimum(done, lo, hi, ftol)
            if found is not None:
                return [found], len(done)
        if convex:
            for x in (lo, hi):
                if x not in done:
                    done[x] = fun(x)
            break
        if scale is None:
            ulo, uhi = lo, hi
        else:
            ulo, uhi = asinh((lo - center) * inv), asinh((hi - center) * inv)
        gap = max_gap * (uhi - ulo)
        # the ends of the live interval: a sample already within one grid gap outside an end
        # anchors the grid there instead (every gap between samples over the live interval stays
        # <= gap; outside it fun > best, the bound's guarantee), else the end is evaluated
        below, above = -math.inf, math.inf  # the nearest samples at or beyond lo and hi
        for y in done:
            if below < y <= lo:
                below = y
            elif hi <= y < above:
                above = y
        u0 = below if scale is None else asinh((below - center) * inv)
        if not ulo - u0 <= gap:
            r = done[lo] = fun(lo)
            if r[0] < best:
                best = r[0]
            u0 = ulo
        u_end = above if scale is None else asinh((above - center) * inv)
        if not u_end - uhi <= gap:
            if hi not in done:
                r = done[hi] = fun(hi)
                if r[0] < best:
                    best = r[0]
            u_end = uhi
        if scale is None:
            us = sorted(x for x in done if lo < x < hi)
        else:
            us = sorted(asinh((x - center) * inv) for x in done if lo < x < hi)
        us.append(u_end)
        for u1 in us:
            k = int(math.ceil((u1 - u0) / gap - 1e-9))
            for j in range(1, k):
                u = u0 + (u1 - u0) * j / k
                x = u if scale is None else center + scale * sinh(u)
                x = a if x < a else (b if x > b else x)
                if x not in done:
                    r = done[x] = fun(x)
                    if r[0] < best:
                        best = r[0]
            u0 = u1
        if bound is None or len(done) >= max_evals:
            break
        nlo, nhi = bound(best)
        nlo, nhi = max(nlo, a), min(nhi, b)
        if not nlo <= nhi or (nhi - nlo) >= 0.5 * (hi - lo):  # holds (or rounding at the incumbent)
            break
        lo, hi = max(lo, nlo), min(hi, nhi)
    xs = sorted(done)
    # the samples that matter: those in [lo, hi] and the nearest one outside on each side
    i0 = max(0, bisect.bisect_left(xs, lo) - 1)
    i1 = min(len(xs), bisect.bisect_right(xs, hi) + 1)
    samples = [(x, done[x]) for x in xs[i0:i1]]
    evals = len(done)
    # split where the slope model hides stationary points
    i = 0
    min_width = 1e-6 * (hi - lo)
    while i < len(samples) - 1 and evals < max_evals:
        (x0, (_, g0, c0)), (x1, (_, g1, c1)) = samples[i], samples[i + 1]
        h = x1 - x0
        # quick exclusion: the Hermite basis bounds the slope model by the end values
        # -+ (4/27) h |fun''| terms; a model that cannot change sign needs no closer look
        if g0 > 0.0 and g1 > 0.0:
            quiet = (g0 if g0 < g1 else g1) > 0.1481481481481482 * h * ((-c0 if c0 < 0.0 else 0.0)
                                                                        + (c1 if c1 > 0.0 else 0.0))
        elif g0 < 0.0 and g1 < 0.0:
            quiet = (g0 if g0 > g1 else g1) < -0.1481481481481482 * h * ((c0 if c0 > 0.0 else 0.0)
                                                                         + (-c1 if c1 < 0.0 else 0.0))
        else:
            quiet = False
        if not quiet and h > min_width:
            xm = hidden_stationary_point(x0, g0, c0, x1, g1, c1)
            if xm is not None and x0 + 0.5 * min_width < xm < x1 - 0.5 * min_width:
                samples.insert(i + 1, (xm, fun(xm)))
                evals += 1
                continue
        i += 1
    minima = []
    x0, r0 = samples[0]
    if x0 == a and _slope_right(r0[1], r0[2]) > 0:
        minima.append((x0, r0[0]))
    xl, rl = x0, r0
    for k in range(1, len(samples)):
        xr, rr = samples[k]
        gl, gr = rl[1], rr[1]
        if k > 1 and gl == 0.0 and rl[2] > 0.0:
            minima.append((xl, rl[0]))
        if (gl < 0.0 or (gl == 0.0 and rl[2] < 0.0)) and (gr > 0.0 or (gr == 0.0 and rr[2] < 0.0)):
            x, v, n = _refine_bracket(fun, xl, rl, xr, rr, ftol, max(1, max_evals - evals))
            evals += n
            minima.append((x, v))
        xl, rl = xr, rr
    xb, rb = samples[-1]
    if xb == b and _slope_left(rb[1], rb[2]) < 0:
        minima.append((xb, rb[0]))
    if not minima:  # only reachable through max_evals: the best sample
        minima.append(min(((x, r[0]) for x, r in samples), key=lambda m: m[1]))
    minima.sort()
    return minima, evals
