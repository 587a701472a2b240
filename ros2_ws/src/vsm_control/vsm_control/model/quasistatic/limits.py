"""Limits of the inverse and forward problems: every per-leg limit as an interval of the preload,
and the re-check of a configuration.

Per leg i (each with its own spring law): the chamber pressure limit and the spring stroke limit
bound q_f (SpringLaw.deflection_for_pressure, Limits.spring_strokes), hence the leg force
τ_i = F_i(q_f) (F decreasing), with the leg force limit |τ_i| <= max_leg_force; the actuator range
bounds q_f = l_i - q_a,i at a pose. With τ_i = tp_i + s n_i every bound is an interval of s (exact).
"""
from __future__ import annotations

import math

from ..params import Limits

LIMIT_SLACK = 1e-9          # relative slack when re-checking limits on the final solution


def vec(value, n: int, name: str, unit: str) -> tuple:
    """`n` finite floats from `value` (ValueError naming `name` and its unit otherwise)."""
    try:
        if n == 2:
            a, b = value
            arr = (float(a), float(b))
        elif n == 3:
            a, b, c = value
            arr = (float(a), float(b), float(c))
        else:
            arr = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be {n} numbers [{unit}], got {value!r}") from None
    if len(arr) != n:
        raise ValueError(f"{name}: must be {n} numbers [{unit}], got {value!r}")
    for v in arr:
        if v - v != 0.0:  # nan or inf
            raise ValueError(f"{name}: must be finite, got {value!r}")
    return arr


def stroke_limits(limits: Limits, spring_stroke_limits=None) -> tuple:
    """Per-leg |q_f| limits [m]: limits.spring_strokes, tightened by `spring_stroke_limits` (3,)."""
    base = tuple(float(v) for v in limits.spring_strokes)
    if spring_stroke_limits is None:
        return base
    per_leg = vec(spring_stroke_limits, 3, "spring_stroke_limits", "m")
    for i, v in enumerate(per_leg):
        if not v > 0.0:
            raise ValueError(f"spring_stroke_limits[{i}]: must be > 0, got {v!r}")
    return tuple(min(s, v) for s, v in zip(base, per_leg))


def pose_violation(limits: Limits, beta: float, gamma: float) -> str | None:
    (b0, b1), (g0, g1) = limits.pitch_range, limits.roll_range
    if not b0 <= beta <= b1:
        return f"pitch {beta:.6g} rad outside the work range [{b0:.6g}, {b1:.6g}] rad"
    if not g0 <= gamma <= g1:
        return f"roll {gamma:.6g} rad outside the work range [{g0:.6g}, {g1:.6g}] rad"
    return None


class LimitTable:
    """Everything the inverse solver needs from the limits, as plain floats, computed once per
    (spring laws, limits, spring stroke limits) and cached (limit_table):

    legs: per leg (q_lo, why, tau_hi, why, q_hi, why, tau_lo, why): the deflection bounds [m] from
        the chamber pressure and spring stroke limits and the force bounds [N] from those (F is
        decreasing: tau_hi = F(q_lo), tau_lo = F(q_hi)) and the leg force limit; bounds: the same
        without the reasons;
    amin, amax: actuator range [m] per leg (the pose-dependent bound on q_f = l - q_a);
    check, force_max, chamber_force_max: the bounds of the final re-check widened by LIMIT_SLACK:
        per leg (q_a min, q_a max, |q_f| max) [m], |τ| max [N], per leg chamber force A p max [N].
    """

    __slots__ = ("laws", "lim", "stroke", "legs", "bounds", "amin", "amax", "check", "force_max",
                 "chamber_force_max")

    def __init__(self, laws, lim: Limits, stroke: tuple):
        self.laws = laws
        self.lim = lim
        self.stroke = stroke
        p_max = float(lim.max_chamber_pressure)
        fmax = float(lim.max_leg_force)
        legs = []
        for law, st in zip(laws, stroke):
            q_plo, q_phi = law.deflection_for_pressure(p_max)
            q_lo, why_qlo = (q_plo, "chamber pressure limit") if q_plo >= -st else (-st, "spring stroke limit")
            q_hi, why_qhi = (q_phi, "chamber pressure limit") if q_phi <= st else (st, "spring stroke limit")
            t_hi, why_thi = law.force(q_lo), why_qlo
            t_lo, why_tlo = law.force(q_hi), why_qhi
            if fmax < t_hi:
                t_hi, why_thi = fmax, "leg force limit"
            if -fmax > t_lo:
                t_lo, why_tlo = -fmax, "leg force limit"
            legs.append((q_lo, why_qlo, t_hi, why_thi, q_hi, why_qhi, t_lo, why_tlo))
        self.legs = tuple(legs)
        self.bounds = tuple((q_lo, t_hi, q_hi, t_lo) for q_lo, _, t_hi, _, q_hi, _, t_lo, _ in legs)
        self.amin, self.amax = lim.actuator_bounds
        lo_s, hi_s = 1.0 - LIMIT_SLACK, 1.0 + LIMIT_SLACK
        self.check = tuple((lo * lo_s, hi * hi_s, st * hi_s) for lo, hi, st in zip(self.amin, self.amax, stroke))
        self.force_max = fmax * hi_s
        self.chamber_force_max = tuple(p_max * hi_s * law.area for law in laws)


_LIMIT_TABLES: dict = {}


def limit_table(laws: tuple, lim: Limits, stroke: tuple) -> LimitTable:
    """The cached LimitTable (identity of laws and limits checked: ids may be reused)."""
    key = id(lim)
    table = _LIMIT_TABLES.get(key)
    if table is not None and table.laws is laws and table.lim is lim and table.stroke == stroke:
        return table
    key = (key, id(laws), stroke)  # other stroke limits with the same limits: second level
    table = _LIMIT_TABLES.get(key)
    if table is None or table.laws is not laws or table.lim is not lim:
        if len(_LIMIT_TABLES) > 64:
            _LIMIT_TABLES.clear()
        table = LimitTable(laws, lim, stroke)
        _LIMIT_TABLES[key] = table
        first = _LIMIT_TABLES.get(id(lim))
        if first is None or first.lim is not lim:
            _LIMIT_TABLES[id(lim)] = table
    return table


def preload_interval(table: LimitTable, lengths, n, tp) -> tuple:
    """Admissible preload interval (s_lo, s_hi) [N] at this pose and load: every per-leg limit
    (actuator range, spring stroke, chamber pressure, leg force) bounds the leg force
    tau_i = tp_i + s n_i, hence s (exact). On infeasibility (None, reason, (s_lo, s_hi)).
    Fast path for the common case (no actuator bound tighter than the spring's, no leg outside
    the kernel); everything else, and the reasons, in preload_interval_explained."""
    amin, amax = table.amin, table.amax
    s_lo, s_hi = -math.inf, math.inf
    i = 0
    for q_lo, t_hi, q_hi, t_lo in table.bounds:
        ni = n[i]
        if lengths[i] - amax[i] > q_lo or lengths[i] - amin[i] < q_hi or -1e-12 < ni < 1e-12:
            return preload_interval_explained(table, lengths, n, tp)
        a = (t_lo - tp[i]) / ni
        b = (t_hi - tp[i]) / ni
        if ni < 0.0:
            a, b = b, a
        if a > s_lo:
            s_lo = a
        if b < s_hi:
            s_hi = b
        i += 1
    if s_lo > s_hi:
        return preload_interval_explained(table, lengths, n, tp)
    return s_lo, s_hi


def preload_interval_explained(table: LimitTable, lengths, n, tp) -> tuple:
    """preload_interval with every case and the binding limit named (see there)."""
    amin, amax = table.amin, table.amax
    s_lo, s_hi = -math.inf, math.inf
    lo_leg = hi_leg = 0
    lo_why = hi_why = ""
    for i, (q_lo, why_qlo, t_hi, why_thi, q_hi, why_qhi, t_lo, why_tlo) in enumerate(table.legs):
        # the actuator range bounds q_f = l - q_a (pose dependent)
        q_act_lo = lengths[i] - amax[i]
        q_act_hi = lengths[i] - amin[i]
        if q_act_lo > q_lo or q_act_hi < q_hi:
            if q_act_lo > q_lo:
                q_lo, why_qlo = q_act_lo, "actuator maximum length"
            if q_act_hi < q_hi:
                q_hi, why_qhi = q_act_hi, "actuator minimum length"
            if q_lo >= q_hi:
                return None, (f"leg {i + 1}: no spring deflection is admissible at this pose ({why_qlo} needs "
                              f"q_f >= {q_lo:.6g} m, {why_qhi} needs q_f <= {q_hi:.6g} m)"), (math.nan, math.nan)
            law = table.laws[i]
            if why_qlo == "actuator maximum length":
                force = law.force(q_lo)
                if force < t_hi:
                    t_hi, why_thi = force, why_qlo
            if why_qhi == "actuator minimum length":
                force = law.force(q_hi)
                if force > t_lo:
                    t_lo, why_tlo = force, why_qhi
        ni = n[i]
        if -1e-12 < ni < 1e-12:
            if not t_lo <= tp[i] <= t_hi:
                return None, (f"leg {i + 1}: force {tp[i]:.6g} N is fixed by the load and violates the "
                              f"{why_tlo if tp[i] < t_lo else why_thi}"), (math.nan, math.nan)
            continue
        a = (t_lo - tp[i]) / ni
        b = (t_hi - tp[i]) / ni
        wa, wb = why_tlo, why_thi
        if ni < 0.0:
            a, b, wa, wb = b, a, wb, wa
        if a > s_lo:
            s_lo, lo_leg, lo_why = a, i, wa
        if b < s_hi:
            s_hi, hi_leg, hi_why = b, i, wb
    if s_lo > s_hi:
        return None, (f"no internal preload satisfies all limits under this load: leg {lo_leg + 1} {lo_why} needs "
                      f"s >= {s_lo:.6g} N, leg {hi_leg + 1} {hi_why} needs s <= {s_hi:.6g} N"), (s_lo, s_hi)
    return s_lo, s_hi


def limit_check(lim: Limits, q_a, q_f, taus, pressures, stroke) -> tuple:
    """Fast re-check of every limit on a configuration (floats); details only when violated."""
    amin, amax = lim.actuator_bounds
    fmax = lim.max_leg_force * (1.0 + LIMIT_SLACK)
    pmax = lim.max_chamber_pressure * (1.0 + LIMIT_SLACK)
    lo_s = 1.0 - LIMIT_SLACK
    hi_s = 1.0 + LIMIT_SLACK
    for i in (0, 1, 2):
        if (not amin[i] * lo_s <= q_a[i] <= amax[i] * hi_s or abs(q_f[i]) > stroke[i] * hi_s
                or abs(taus[i]) > fmax or pressures[2 * i] > pmax or pressures[2 * i + 1] > pmax):
            break
    else:
        return ()
    out = []
    for i in (0, 1, 2):
        leg = i + 1
        if not amin[i] * lo_s <= q_a[i] <= amax[i] * hi_s:
            out.append(f"leg {leg}: actuator length {q_a[i]:.6g} m outside [{amin[i]:.6g}, {amax[i]:.6g}] m")
        if abs(q_f[i]) > stroke[i] * hi_s:
            out.append(f"leg {leg}: spring deflection {q_f[i]:.6g} m beyond the stroke limit {stroke[i]:.6g} m")
        if abs(taus[i]) > fmax:
            out.append(f"leg {leg}: force {taus[i]:.6g} N beyond the limit {lim.max_leg_force:.6g} N")
        p = max(pressures[2 * i], pressures[2 * i + 1])
        if p > pmax:
            out.append(f"leg {leg}: chamber pressure {p:.6g} Pa beyond the limit {lim.max_chamber_pressure:.6g} Pa")
    return tuple(out)


