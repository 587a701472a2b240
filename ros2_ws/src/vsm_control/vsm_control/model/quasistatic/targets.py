"""Stiffness targets over the preload: the single-target solver, reachable ranges, and the
weighted fit's reachability rule.

K_vv(s) (v = pitch or roll, PreloadFamily.kvv) is convex in the preload s, so a target has at
most two solutions (one each side of the minimum of K_vv) and the reachable range over
[s_lo, s_hi] is [min K_vv, max(K_vv(s_lo), K_vv(s_hi))].
"""
from __future__ import annotations

import math

from ..kinematics import PITCH, ROLL
from .preload import PreloadFamily
from .scalar import convex_min, final_step, model_step, rtsafe

TARGET_RTOL = 1e-9          # relative tolerance on stiffness targets
_PROBE_TOWARD_MIN = 0.5     # reachability probe: this far from the model's root towards its minimum
AXIS_NAMES = ((PITCH, "pitch_stiffness"), (ROLL, "roll_stiffness"))


def solve_stiffness_target(prob: PreloadFamily, t: float, s_lo: float, s_hi: float, s0: float, report_range: bool):
    """Preload s with K_vv(s) = t, K_vv = prob.kvv convex in s (returns K, dK/ds, d2K/ds2).

    Returns (s, reached, range or None). Branch rule: the root on the side of the minimum where s0
    lies (tie: the positive side); if that side cannot reach t within [s_lo, s_hi], the other side.
    """
    tol = TARGET_RTOL * max(1.0, abs(t))
    hist = prob.hist = []  # every evaluation, for _convex_min
    fun = prob.kvv
    k0, d1, d2 = fun(s0)
    cache = {}

    def end(side):
        if side not in cache:
            cache[side] = fun(s_hi if side > 0 else s_lo)
        return cache[side]

    ok = False
    s = s0
    if abs(k0 - t) <= tol:
        ok = True
    elif k0 > t:
        # outside the sublevel set: Newton downhill converges monotonically on a convex function;
        # passing the minimum (slope sign flip) or reaching an end above t proves t < min K.
        k, dk, dd = k0, d1, d2
        for _ in range(100):
            if dk == 0.0:
                break
            s_new = s - (k - t) / dk
            if s_new <= s_lo or s_new >= s_hi:
                side = 1 if s_new >= s_hi else -1
                kb, db_, ddb = end(side)
                if kb > t:
                    break
                s, _, _ = rtsafe(fun, t, s_hi if side > 0 else s_lo, s, s_hi if side > 0 else s_lo, kb, db_, tol,
                                  d2=ddb, other=(s, dd))
                ok = True
                break
            k_new, dk_new, d2_new = fun(s_new)
            if abs(k_new - t) <= tol:
                s, ok = s_new, True
                break
            if k_new < t:  # crossed (rounding or weak non-convexity): bracketed finish
                s, _, _ = rtsafe(fun, t, s_new, s, s_new, k_new, dk_new, tol, d2=d2_new, other=(s, dd))
                ok = True
                break
            if dk_new * dk < 0.0:  # passed the minimum while still above t
                s = s_new
                break
            xf = final_step(s_new, k_new - t, dk_new, d2_new, tol, s_new, s_lo if dk_new > 0.0 else s_hi, (s, dd))
            if xf is not None:
                s, ok = xf, True
                break
            s, k, dk, dd = s_new, k_new, dk_new, d2_new
    else:
        # inside the sublevel set: step towards the chosen side (quadratic model) until t is
        # exceeded, then finish inside the bracket.
        scale = abs(d2) * max(s_hi - s_lo, 1.0)
        first = 1 if d1 >= -1e-12 * scale else -1
        for side in (first, -first):
            s_end = s_hi if side > 0 else s_lo
            s_in, k_in, g1, g2 = s0, k0, d1, d2
            for _ in range(60):
                if g2 > 0.0:
                    disc = g1 * g1 + 2.0 * g2 * (t - k_in)
                    step = (-g1 + side * math.sqrt(disc if disc > 0.0 else 0.0)) / g2
                elif g1 * side > 0.0:
                    step = (t - k_in) / g1
                else:
                    step = s_end - s_in
                x = s_in + step
                if (x - s_end) * side >= 0.0 or x * side <= s_in * side:
                    x = s_end
                kx, gx1, gx2 = fun(x) if x != s_end else end(side)
                if abs(kx - t) <= tol:
                    s, ok = x, True
                    break
                if kx >= t:
                    s, _, _ = rtsafe(fun, t, s_in, x, x, kx, gx1, tol, d2=gx2, other=(s_in, g2))
                    ok = True
                    break
                xf = final_step(x, kx - t, gx1, gx2, tol, x, s_end, (s_in, g2))
                if xf is not None:
                    s, ok = xf, True
                    break
                if x == s_end:
                    break
                s_in, k_in, g1, g2 = x, kx, gx1, gx2
            if ok:
                break
        if not ok:  # target above the maximum: the stiffer end is nearest
            s = s_hi if end(1)[0] >= end(-1)[0] else s_lo
    rng = None
    if report_range or not ok:
        lo_v, hi_v = end(-1), end(1)
        s_min, k_min = convex_min(fun, hist, s_lo, s_hi, lo_v, hi_v, tol)
        rng = (min(k_min, lo_v[0], hi_v[0]), max(lo_v[0], hi_v[0]))
        if not ok and t < rng[0]:
            s = s_min
    return s, ok, rng


def fit_targets_unreachable(prob: PreloadFamily, targets, s: float, s_lo: float, s_hi: float, at_fit=None) -> list:
    """Names of the weighted-fit targets that lie outside their own reachable range.

    Rule: with pose and load fixed one preload s remains, so the pitch and roll targets can in
    general not both be met; the weighted fit is then a compromise and succeeds. A target counts
    as reachable when it lies within the range of its own stiffness over the admissible preloads,
    min K_vv <= t_v <= max K_vv on [s_lo, s_hi] (1e-6 relative tolerance, as the single-target
    objectives); targets with weight 0 are not checked. targets: ((t_pitch, w_pitch), (t_roll, w_roll)).
    Cheap: an axis the fit meets within the tolerance is reachable without further work; the others
    are decided from the fit preload by convexity (target_reachable), typically 0-2 evaluations.
    at_fit: both_entries(s) when the caller has it.
    """
    out = []
    if at_fit is None:
        at_fit = prob.both_entries(s)  # (K, dK/ds, d2K/ds2) of pitch and roll at the fit
    for (t, w), (axis, name), here in zip(targets, AXIS_NAMES, at_fit):
        tol = 1e3 * TARGET_RTOL * max(1.0, t)
        if w > 0.0 and abs(here[0] - t) > tol and not target_reachable(prob, axis, t, s, s_lo, s_hi, tol, here):
            out.append(name)
    return out


def target_reachable(prob: PreloadFamily, axis: int, t: float, s: float, s_lo: float, s_hi: float,
                      tol: float, here, max_iter: int = 60) -> bool:
    """Whether K_vv (axis PITCH or ROLL) reaches t within tol somewhere on [s_lo, s_hi],
    decided from preload s where here = (K_vv, dK_vv/ds, d2K_vv/ds2). K_vv is convex in s, so its
    tangent at any point is a lower bound:
      K(s) < t: the maximum lies at an end; an end whose tangent value reaches t proves it,
          else the ends are evaluated.
      K(s) > t: a tangent that stays above t over the whole interval proves unreachable; else a
          probe at the root of the quadratic model (beyond the Newton point, which never crosses
          the root of a convex function from above), moved halfway towards the model's minimum,
          either finds K <= t (reachable) or becomes the next iterate; a Newton step that passes
          the minimum above t proves unreachable.
    """
    prob.select(axis)
    fun = prob.kvv
    v, d1, d2 = here
    if abs(v - t) <= tol:
        return True
    if v < t:
        if v + d1 * (s_lo - s) >= t - tol or v + d1 * (s_hi - s) >= t - tol:
            return True
        return fun(s_hi)[0] >= t - tol or fun(s_lo)[0] >= t - tol
    for _ in range(max_iter):
        if d1 == 0.0 or v + d1 * ((s_lo if d1 > 0.0 else s_hi) - s) > t + tol:
            return False
        x_n = min(max(s - (v - t) / d1, s_lo), s_hi)
        step = model_step(v - t, d1, d2)
        x_p = s + step if step is not None else x_n
        if d2 > 0.0:  # deeper into the sublevel set: halfway from the model's root to its minimum
            x_p += _PROBE_TOWARD_MIN * (s - d1 / d2 - x_p)
        if (x_p - x_n) * (x_n - s) < 0.0:  # the probe never stops short of the Newton point
            x_p = x_n
        x_p = min(max(x_p, s_lo), s_hi)
        if x_p == s:
            return False  # at the downhill end, above t
        v_p, d1_p, d2_p = fun(x_p)
        if v_p <= t + tol:
            return True
        if d1_p * d1 > 0.0:  # still descending towards t: continue from the probe
            s, v, d1, d2 = x_p, v_p, d1_p, d2_p
            continue
        if x_p == x_n:  # the Newton step passed the minimum while above t: min K > t
            return False
        v_n, d1_n, d2_n = fun(x_n)  # the probe overshot the minimum: the safe Newton point
        if v_n <= t + tol:
            return True
        if d1_n * d1 <= 0.0:
            return False
        s, v, d1, d2 = x_n, v_n, d1_n, d2_n
    return False


def range_of(src, axis: int) -> tuple[float, float]:
    """(min, max) of K_vv (axis PITCH or ROLL) over the admissible preloads (lazy range);
    src = (laws, lengths, jac, hess, n, tp, s_lo, s_hi)."""
    laws, lengths, jac, hess, n, tp, s_lo, s_hi = src
    prob = PreloadFamily(laws, lengths, jac, hess, n, tp, axis)
    fun = prob.kvv
    hist = []

    def f(s):
        r = fun(s)
        hist.append((s, r[0], r[1], r[2]))
        return r

    lo_v, hi_v = f(s_lo), f(s_hi)
    _, k_min = convex_min(f, hist, s_lo, s_hi, lo_v, hi_v, TARGET_RTOL * max(1.0, lo_v[0], hi_v[0]))
    return (min(k_min, lo_v[0], hi_v[0]), max(lo_v[0], hi_v[0]))


