"""Pneumatic spring of a VSM leg: the closed double-acting cylinder of thesis 3.4.

Force law (eq. 3.16, isentropic eq. 3.15), q = q_f spring deflection [m], q > 0 = extended:

    F(q) = c_a (d_a + q)^-kappa - c_b (d_b - q)^-kappa,   c_a = A p0_a d_a^kappa, c_b = A p0_b d_b^kappa,

d_a = V0_a / A, d_b = V0_b / A. For the symmetric spring (p0_a = p0_b = p0, d_a = d_b = d0) this is
eq. 3.17, F = c0 [(d0 + q)^-kappa - (d0 - q)^-kappa], c0 = p0 A d0^kappa.
Sign (eq. 3.17): positive F = the leg pushes; the force is restoring, so an extended spring (q > 0)
gives a negative (pulling) force and the rate dF/dq is negative everywhere. The model is valid
for -d_a < q < d_b; every public function raises ValueError outside it or on NaN.

Each leg has its own spring (``VSMParams.springs``, rig.yaml ``spring.legs``). The vectorised
functions take a :class:`SpringParams` and a float or an array and return the same shape.
:class:`SpringLaw` (``SpringParams.law``) is the scalar fast path (plain floats, math module) the
solvers use; :meth:`SpringLaw.leg_state` is the one Newton pass of the inverse law they all share.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from vsm_control.config import ConfigError, number as _float

_NEWTON_MAX_ITER = 60
# leg_state: Taylor predictor for force moves below this fraction of the chamber gap
PREDICT_GAP = 0.02
# leg_state: Newton acceptance |step| <= this fraction of the gap (remaining error ~1e-12 of it)
LEG_TOL = 1e-6
_PREDICT_GAP2 = PREDICT_GAP * PREDICT_GAP
_LEG_TOL2 = LEG_TOL * LEG_TOL
_asinh = math.asinh


@dataclass(frozen=True)
class SpringParams:
    """Double-acting closed pneumatic spring (eq. 3.16; eq. 3.17 when symmetric).

    kappa [-], area A [m^2], p0_a / p0_b filling pressures at q_f = 0 [Pa], V0_a / V0_b chamber
    volumes at q_f = 0 [m^3], d0 rated half stroke [m] (end stops at q_f = +-d0). Chamber a pushes
    the leg apart, chamber b pulls it together; q_f > 0 = spring extended. ``where`` names the
    YAML section in error messages (e.g. 'spring.legs[1]'). Equal fields = equal springs.
    """

    kappa: float
    area: float
    p0_a: float
    p0_b: float
    V0_a: float
    V0_b: float
    d0: float

    def __post_init__(self) -> None:
        self.check("spring")

    def check(self, where: str) -> None:
        """Validate; ConfigError messages start with `where` (the YAML section)."""
        k = _float(self.kappa, f"{where}.kappa")
        if not k > 1.0:
            raise ConfigError(f"{where}.kappa: must be > 1 (isentropic exponent), got {self.kappa!r}")
        _float(self.area, f"{where}.area", positive=True)
        _float(self.p0_a, f"{where}.chamber_a.p0", positive=True)
        _float(self.p0_b, f"{where}.chamber_b.p0", positive=True)
        _float(self.V0_a, f"{where}.chamber_a.V0", positive=True)
        _float(self.V0_b, f"{where}.chamber_b.V0", positive=True)
        _float(self.d0, f"{where}.d0", positive=True)
        tol = 1e-12 * self.d0
        for side, length in (("a", self.d_a), ("b", self.d_b)):
            if length < self.d0 - tol:
                raise ConfigError(f"{where}.chamber_{side}.V0: chamber length V0/area = {length:.6g} m is shorter "
                                  f"than d0 = {self.d0:.6g} m")

    @property
    def d_a(self) -> float:
        """Length of chamber a at q_f = 0, V0_a / A [m]."""
        return self.V0_a / self.area

    @property
    def d_b(self) -> float:
        """Length of chamber b at q_f = 0, V0_b / A [m]."""
        return self.V0_b / self.area

    @property
    def c_a(self) -> float:
        """Pneumatic constant of chamber a, A p0_a d_a^kappa [N m^kappa]."""
        return self.area * self.p0_a * self.d_a ** self.kappa

    @property
    def c_b(self) -> float:
        """Pneumatic constant of chamber b, A p0_b d_b^kappa [N m^kappa]."""
        return self.area * self.p0_b * self.d_b ** self.kappa

    @property
    def is_symmetric(self) -> bool:
        """True when eq. 3.16 reduces to eq. 3.17 (equal p0, V0 = A d0 on both sides)."""
        rel = 1e-12
        return (abs(self.p0_a - self.p0_b) <= rel * self.p0_a
                and abs(self.d_a - self.d0) <= rel * self.d0
                and abs(self.d_b - self.d0) <= rel * self.d0)

    @property
    def p0(self) -> float:
        """Filling pressure of the symmetric spring [Pa] (mean of both chambers otherwise)."""
        return self.p0_a if self.is_symmetric else 0.5 * (self.p0_a + self.p0_b)

    @property
    def c0(self) -> float:
        """Pneumatic constant c0 = p0 A d0^kappa of eq. 3.17 [N m^kappa] (symmetric spring only)."""
        if not self.is_symmetric:
            raise ValueError("c0 is defined for the symmetric spring of eq. 3.17 only; use c_a / c_b")
        return self.area * self.p0_a * self.d0 ** self.kappa

    @cached_property
    def law(self) -> "SpringLaw":
        """Scalar fast evaluator of this spring law."""
        return SpringLaw(self)

    def to_dict(self) -> dict:
        out = {"kappa": self.kappa, "area": self.area, "p0": self.p0, "d0": self.d0,
               "p0_a": self.p0_a, "p0_b": self.p0_b, "V0_a": self.V0_a, "V0_b": self.V0_b,
               "symmetric": self.is_symmetric}
        if self.is_symmetric:
            out["c0"] = self.c0
        return out

    def to_yaml(self) -> dict:
        """The rig.yaml ``spring:`` mapping of this spring."""
        return {"kappa": float(self.kappa), "area": float(self.area), "d0": float(self.d0),
                "chamber_a": {"p0": float(self.p0_a), "V0": float(self.V0_a)},
                "chamber_b": {"p0": float(self.p0_b), "V0": float(self.V0_b)}}


class SpringLaw:
    """Scalar evaluator of eq. 3.16 with precomputed constants (no checks: callers keep q in range).

    Constants: kappa, area, c_a, c_b, d_a, d_b, p0_a, p0_b [SI]; q_inflection (F convex below,
    concave above) and f_inflection = F(q_inflection); e_a0, e_b0 = d_a^(1-kappa), d_b^(1-kappa);
    q_zero_force: the deflection with F = 0 [m] and energy_min = e(q_zero_force) <= 0 [J] (the
    minimum of the energy, convex in q); energy_convex_forces (τ_lo, τ_hi) [N]: the stored energy as
    a function of the force, e(F⁻¹(τ)), is convex for τ_lo <= τ <= τ_hi (d²e/dτ² = (k² - τ F'') / k³;
    it turns concave beyond);
    energy_curvature_floor(τ1, τ2): a lower bound of that curvature over a force interval."""

    __slots__ = ("kappa", "area", "c_a", "c_b", "d_a", "d_b", "p0_a", "p0_b", "q_inflection", "f_inflection",
                 "e_a0", "e_b0", "q_zero_force", "energy_min", "energy_convex_forces", "_c2", "_c3", "_tab_poly",
                 "_tab_inv_scale", "_tab_u0", "_tab_inv_du", "_tab_last",
                 "_curv_cells", "_curv_minima", "_curv_floor")

    def __init__(self, spring: SpringParams):
        k = float(spring.kappa)
        self.kappa = k
        self.area = float(spring.area)
        self.c_a = float(spring.c_a)
        self.c_b = float(spring.c_b)
        self.d_a = float(spring.d_a)
        self.d_b = float(spring.d_b)
        self.p0_a = float(spring.p0_a)
        self.p0_b = float(spring.p0_b)
        # F is convex for q < q_inflection and concave above: Newton started on the correct side of
        # the root converges monotonically (used by deflection_safe()).
        rho = (self.c_b / self.c_a) ** (1.0 / (k + 2.0))
        self.q_inflection = (self.d_b - rho * self.d_a) / (1.0 + rho)
        self.f_inflection = self.force(self.q_inflection)
        self.e_a0 = self.d_a ** (1.0 - k)
        self.e_b0 = self.d_b ** (1.0 - k)
        self._c2 = k * (k + 1.0)
        self._c3 = -k * (k + 1.0) * (k + 2.0)
        self._build_table()
        self.q_zero_force = self.deflection_safe(0.0)
        self.energy_min = self.energy(self.q_zero_force)
        self.energy_convex_forces = self._energy_convex_forces()
        self._build_curvature_floor()

    def _energy_convex_forces(self) -> tuple[float, float]:
        """(τ_lo, τ_hi): the forces where k² = τ F'' (bisection in q on each side of F = 0)."""
        def g(q):
            rate, curv = self.rate_and_curvature(q)
            return rate * rate - self.force(q) * curv

        q0 = self.q_zero_force
        out = []
        for end in (-self.d_a, self.d_b):
            inside, outside = q0, q0 + (end - q0) * (1.0 - 1e-9)
            if g(outside) > 0.0:  # convex up to the chamber end
                out.append(self.force(outside))
                continue
            for _ in range(60):
                mid = 0.5 * (inside + outside)
                if g(mid) > 0.0:
                    inside = mid
                else:
                    outside = mid
            out.append(self.force(inside))
        return min(out), max(out)

    def energy_curvature(self, q: float) -> float:
        """d²e/dτ² = (k² - τ F'') / k³ [J/N²] at deflection q (τ = F(q), k = -F'(q)): the curvature of
        the stored energy as a function of the leg force."""
        rate, curv = self.rate_and_curvature(q)
        return (rate * rate - self.force(q) * curv) / -(rate * rate * rate)

    def _build_curvature_floor(self) -> None:
        """Per cell of the deflection table (force nodes τ_j = scale sinh(u_j)) a lower bound of
        d²e/dτ² over the cell: the smaller node value where the curvature is monotone over the
        cell, the refined local minimum (golden section in u, less a 1e-6 relative margin) in the
        two cells around a node that is a local minimum; beyond the table the smallest of all."""
        scale = 1.0 / self._tab_inv_scale
        du = 1.0 / self._tab_inv_du
        n = self._tab_last + 1
        tau = [scale * math.sinh(self._tab_u0 + j * du) for j in range(n)]
        h = [self.energy_curvature(self.deflection_safe(t)) for t in tau]
        cells = [min(h[j], h[j + 1]) for j in range(n - 1)]
        minima = []
        for j in range(1, n - 1):
            if h[j] < h[j - 1] and h[j] <= h[j + 1]:
                a, b = self._tab_u0 + (j - 1) * du, self._tab_u0 + (j + 1) * du
                f = lambda u: self.energy_curvature(self.deflection_safe(scale * math.sinh(u)))  # noqa: E731
                g = 0.5 * (math.sqrt(5.0) - 1.0)
                for _ in range(60):
                    c, d = b - g * (b - a), a + g * (b - a)
                    if f(c) < f(d):
                        b = d
                    else:
                        a = c
                m = min(f(0.5 * (a + b)), h[j])
                m -= 1e-6 * abs(m)
                cells[j - 1] = min(cells[j - 1], m)
                cells[j] = min(cells[j], m)
                minima.append((tau[j - 1], tau[j + 1], m))
        self._curv_cells = tuple(cells)
        self._curv_minima = tuple(minima)
        self._curv_floor = min(min(cells), 0.0)

    def energy_curvature_floor(self, t1: float, t2: float) -> float:
        """A lower bound of d²e/dτ² [J/N²] over the leg forces [t1, t2] (t1 <= t2): the curvature is
        unimodal between its local extrema (located on the table's nodes at construction), so its
        minimum over an interval is at an end (bounded by the end's cell) or at a local minimum
        inside (_build_curvature_floor)."""
        cells, last = self._curv_cells, self._tab_last
        p1 = (_asinh(t1 * self._tab_inv_scale) - self._tab_u0) * self._tab_inv_du
        p2 = (_asinh(t2 * self._tab_inv_scale) - self._tab_u0) * self._tab_inv_du
        if not (0.0 <= p1 < last and 0.0 <= p2 < last):
            return self._curv_floor
        lb = cells[int(p1)]
        other = cells[int(p2)]
        if other < lb:
            lb = other
        for lo, hi, m in self._curv_minima:
            if lo <= t2 and t1 <= hi and m < lb:
                lb = m
        return lb

    # ---- the law at a deflection ------------------------------------------------------------
    def force(self, q: float) -> float:
        """F(q) [N], eq. 3.16."""
        k = self.kappa
        return self.c_a * (self.d_a + q) ** -k - self.c_b * (self.d_b - q) ** -k

    def rate(self, q: float) -> float:
        """dF/dq [N/m] (negative)."""
        k = self.kappa
        return -k * (self.c_a * (self.d_a + q) ** (-k - 1.0) + self.c_b * (self.d_b - q) ** (-k - 1.0))

    def chamber_forces(self, q: float) -> tuple[float, float]:
        """(A p_a, A p_b) [N]: the chamber forces c_a a^-kappa, c_b b^-kappa (F = their difference)."""
        k = self.kappa
        return self.c_a * (self.d_a + q) ** -k, self.c_b * (self.d_b - q) ** -k

    def chamber_state(self, q: float) -> tuple[float, float, float, float]:
        """(A p_a [N], A p_b [N], k = -dF/dq [N/m], e(q) [J]) at deflection q: the chamber forces
        (F = A p_a - A p_b), the spring stiffness and the stored energy, from one pair of powers."""
        k = self.kappa
        a = self.d_a + q
        b = self.d_b - q
        fa = self.c_a * a ** -k
        fb = self.c_b * b ** -k
        return (fa, fb, k * (fa / a + fb / b),
                (fa * a + fb * b - self.c_a * self.e_a0 - self.c_b * self.e_b0) / (k - 1.0))

    def force_and_rate(self, q: float) -> tuple[float, float]:
        """(F [N], dF/dq [N/m])."""
        k = self.kappa
        a = self.d_a + q
        b = self.d_b - q
        fa = self.c_a * a ** -k
        fb = self.c_b * b ** -k
        return fa - fb, -k * (fa / a + fb / b)

    def rate_and_curvature(self, q: float) -> tuple[float, float]:
        """(dF/dq [N/m], d2F/dq2 [N/m^2])."""
        k = self.kappa
        a = self.d_a + q
        b = self.d_b - q
        fa = self.c_a * a ** -k
        fb = self.c_b * b ** -k
        return -k * (fa / a + fb / b), self._c2 * (fa / (a * a) - fb / (b * b))

    def energy(self, q: float) -> float:
        """Stored energy relative to q = 0 [J]: e(q) = -int_0^q F dq (so de/dq = -F)."""
        k1 = self.kappa - 1.0
        return (self.c_a * ((self.d_a + q) ** -k1 - self.e_a0) + self.c_b * ((self.d_b - q) ** -k1 - self.e_b0)) / k1

    def pressures(self, q: float) -> tuple[float, float]:
        """Absolute chamber pressures (p_a, p_b) [Pa], eq. 3.15."""
        k = self.kappa
        return self.p0_a * (self.d_a / (self.d_a + q)) ** k, self.p0_b * (self.d_b / (self.d_b - q)) ** k

    def deflection_for_pressure(self, p_max: float) -> tuple[float, float]:
        """Deflection interval (q_lo, q_hi) [m] in which both chamber pressures stay <= p_max [Pa]."""
        k = self.kappa
        if math.isinf(p_max):
            return -self.d_a, self.d_b
        q_lo = self.d_a * ((self.p0_a / p_max) ** (1.0 / k) - 1.0)  # chamber a compressed
        q_hi = self.d_b * (1.0 - (self.p0_b / p_max) ** (1.0 / k))  # chamber b compressed
        return q_lo, q_hi

    # ---- the inverse law -----------------------------------------------------------------------
    def leg_state(self, tau: float, dtau=None, q: float = 0.0, k: float = 0.0, f2: float = 0.0):
        """The leg at force tau [N]: (q, k, F2, F3) with F(q) = tau, k = -dF/dq [N/m], F2, F3 =
        d2F/dq2, d3F/dq3. The one Newton pass of every solver.

        Start: with dtau given, the second-order Taylor predictor q - δ + δ² F2/(2k), δ = dtau/k,
        from the state (q, k, F2) at force tau - dtau, for moves below PREDICT_GAP of the chamber
        gap; else the Hermite table (deflection_estimate). Newton until |step| <= LEG_TOL of the
        gap; the derivatives are those before the last step, updated to first order, and q gets
        the second-order (Halley) term, so q is at rounding level. A step leaving the chamber
        range or no convergence falls back to the monotone deflection_safe()."""
        da = self.d_a
        db = self.d_b
        x = None
        if dtau is not None:
            dq = dtau / k
            g = da + q if da + q < db - q else db - q  # gap to the nearer chamber end
            if dq * dq < _PREDICT_GAP2 * g * g:
                x = q - dq + 0.5 * dq * dq * f2 / k
        if x is None:  # the Hermite table (deflection_estimate, inline: the solvers' inner loop)
            pos = (_asinh(tau * self._tab_inv_scale) - self._tab_u0) * self._tab_inv_du
            if 0.0 <= pos < self._tab_last:
                j = int(pos)
                t = pos - j
                c0, c1, c2, c3 = self._tab_poly[j]
                x = c0 + t * (c1 + t * (c2 + t * c3))
            else:
                x = self.deflection_safe(tau)
        kap = self.kappa
        mkap = -kap
        ca = self.c_a
        cb = self.c_b
        tol2 = _LEG_TOL2
        for _ in range(8):
            a = da + x
            b = db - x
            ia = 1.0 / a
            ib = 1.0 / b
            fa = ca * a ** mkap * ia  # chamber force / chamber length
            fb = cb * b ** mkap * ib
            kk = kap * (fa + fb)
            step = (fa * a - fb * b - tau) / kk
            x += step
            if step * step <= tol2 * a * b:
                break
            if not -da < x < db:
                break
        else:
            x = math.nan  # no convergence: the fallback below
        if not -da < x < db:
            x = self.deflection_safe(tau)
            a = da + x
            b = db - x
            ia = 1.0 / a
            ib = 1.0 / b
            fa = ca * a ** mkap * ia
            fb = cb * b ** mkap * ib
            kk = kap * (fa + fb)
            step = 0.0
        fa *= ia
        fb *= ib
        c2 = self._c2 * (fa - fb)
        c3 = self._c3 * (fa * ia + fb * ib)
        return x + 0.5 * c2 * step * step / kk, kk - c2 * step, c2 + c3 * step, c3

    def deflection_estimate(self, force: float) -> float:
        """Start value for the inverse law: q(force) [m] from the cubic Hermite table over
        u = asinh(force / scale), within ~1e-6 of the gap to the nearer chamber end (the solvers'
        Newton passes finish it); outside the table the converged :meth:`deflection_safe`.
        (leg_state has this lookup inline.)"""
        pos = (math.asinh(force * self._tab_inv_scale) - self._tab_u0) * self._tab_inv_du
        if 0.0 <= pos < self._tab_last:
            j = int(pos)
            t = pos - j
            c0, c1, c2, c3 = self._tab_poly[j]
            return c0 + t * (c1 + t * (c2 + t * c3))
        return self.deflection_safe(force)

    def deflection(self, force: float, q_guess: float | None = None) -> float:
        """q with F(q) = force [m] (inverse of eq. 3.16), converged to ~1e-15 of the gap to the
        nearer chamber end: leg_state() from the table, or the monotone deflection_safe() from
        q_guess when one is given."""
        if q_guess is None:
            return self.leg_state(force)[0]
        return self.deflection_safe(force, q_guess)

    def deflection_safe(self, force: float, q_guess: float | None = None) -> float:
        """q with F(q) = force [m]: Newton from a one-sided bound, monotone, to ~1e-15 relative.

        Without a guess the start is the root of a bounding law (exact at F(q_inflection) and for
        |F| -> inf), so it never overshoots the chamber ends. ``q_guess`` is used only when it lies
        on the safe side of the root (monotone convergence preserved).
        """
        k = self.kappa
        qi = self.q_inflection
        upper = force <= self.f_inflection  # root at q >= qi: concave branch, approach from above
        q = None
        if q_guess is not None and -self.d_a < q_guess < self.d_b:
            f = self.force(q_guess)
            if upper and qi <= q_guess and f <= force:
                q = q_guess
            elif not upper and q_guess <= qi and f >= force:
                q = q_guess
        if q is None:
            if upper:
                q = self.d_b - ((self.c_a * (self.d_a + qi) ** -k - force) / self.c_b) ** (-1.0 / k)
            else:
                q = -self.d_a + ((self.c_b * (self.d_b - qi) ** -k + force) / self.c_a) ** (-1.0 / k)
        # quadratic convergence: once |step| <= 1e-8 of the gap to the nearer chamber end the
        # remaining error is below ~1e-15 of that gap, so the step is applied and the loop ends.
        da, db, ca, cb = self.d_a, self.d_b, self.c_a, self.c_b
        for _ in range(_NEWTON_MAX_ITER):
            a = da + q
            b = db - q
            fa = ca * a ** -k
            fb = cb * b ** -k
            step = (fa - fb - force) / (k * (fa / a + fb / b))
            q += step
            if abs(step) <= 1e-8 * (a if a < b else b):
                break
        return q

    def _build_table(self, n_nodes: int = 257, span: float = 1e3) -> None:
        """Hermite table of q(u), u = asinh(F / scale), for |F| <= span * A (p0_a + p0_b)."""
        k = self.kappa
        force_scale = self.c_a * self.d_a ** -k + self.c_b * self.d_b ** -k  # A (p0_a + p0_b) [N]
        scale = 0.05 * force_scale
        u_max = math.asinh(span * force_scale / scale)
        du = 2.0 * u_max / (n_nodes - 1)
        qs, ms = [], []
        for j in range(n_nodes):
            u = -u_max + j * du
            f = scale * math.sinh(u)
            q = self.deflection_safe(f)
            # dq/du = (dq/dF) (dF/du) = scale cosh(u) / F'(q), times du for the unit interval
            ms.append(scale * math.cosh(u) / self.rate(q) * du)
            qs.append(q)
        # per interval the Hermite cubic in Horner form: q = c0 + t (c1 + t (c2 + t c3)), t in [0, 1)
        self._tab_poly = tuple((q0, m0, 3.0 * (q1 - q0) - 2.0 * m0 - m1, 2.0 * (q0 - q1) + m0 + m1)
                               for q0, q1, m0, m1 in zip(qs, qs[1:], ms, ms[1:]))
        self._tab_inv_scale = 1.0 / scale
        self._tab_u0 = -u_max
        self._tab_inv_du = 1.0 / du
        self._tab_last = n_nodes - 1


# --------------------------------------------------------------------------------------------
# vectorised public API
# --------------------------------------------------------------------------------------------
def _as_q(spring: SpringParams, q_f, name: str = "q_f") -> np.ndarray:
    q = np.asarray(q_f, dtype=float)
    if not np.all(np.isfinite(q)):
        raise ValueError(f"{name}: must be finite, got {q_f!r}")
    if np.any(q <= -spring.d_a) or np.any(q >= spring.d_b):
        raise ValueError(
            f"{name}: {q_f!r} m outside the spring's chamber range (-{spring.d_a:.6g}, {spring.d_b:.6g}) m")
    return q


def _out(x: np.ndarray):
    return float(x) if x.ndim == 0 else x


def spring_force(spring: SpringParams, q_f):
    """Leg force F(q_f) [N] of eq. 3.16/3.17; positive = the leg pushes (q_f > 0 gives F < 0)."""
    q = _as_q(spring, q_f)
    k = spring.kappa
    return _out(spring.c_a * (spring.d_a + q) ** -k - spring.c_b * (spring.d_b - q) ** -k)


def spring_rate(spring: SpringParams, q_f):
    """dF/dq_f [N/m] (negative for this restoring law)."""
    q = _as_q(spring, q_f)
    k = spring.kappa
    return _out(-k * (spring.c_a * (spring.d_a + q) ** (-k - 1.0) + spring.c_b * (spring.d_b - q) ** (-k - 1.0)))


def spring_stiffness(spring: SpringParams, q_f):
    """Axial spring stiffness -dF/dq_f [N/m] (positive)."""
    return _out(-np.asarray(spring_rate(spring, q_f)))


def spring_energy(spring: SpringParams, q_f):
    """Stored energy relative to q_f = 0 [J], e = -int_0^q_f F dq (integral of eq. 3.16)."""
    q = _as_q(spring, q_f)
    k1 = spring.kappa - 1.0
    e = (spring.c_a * ((spring.d_a + q) ** -k1 - spring.d_a ** -k1)
         + spring.c_b * ((spring.d_b - q) ** -k1 - spring.d_b ** -k1)) / k1
    return _out(e)


def chamber_pressures(spring: SpringParams, q_f):
    """Absolute chamber pressures (p_a, p_b) [Pa] (eq. 3.15); arrays of q_f's shape."""
    q = _as_q(spring, q_f)
    k = spring.kappa
    p_a = spring.p0_a * (spring.d_a / (spring.d_a + q)) ** k
    p_b = spring.p0_b * (spring.d_b / (spring.d_b - q)) ** k
    return _out(p_a), _out(p_b)


def spring_deflection(spring: SpringParams, force):
    """Inverse law: deflection q_f [m] with F(q_f) = force [N]; any finite force (F is a bijection
    onto R over the chamber range). Converges monotonically from a bounding start (SpringLaw)."""
    f = np.asarray(force, dtype=float)
    if not np.all(np.isfinite(f)):
        raise ValueError(f"force: must be finite, got {force!r}")
    law: SpringLaw = spring.law
    k = law.kappa
    qi = law.q_inflection
    upper = f <= law.f_inflection
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        q_up = law.d_b - ((law.c_a * (law.d_a + qi) ** -k - f) / law.c_b) ** (-1.0 / k)
        q_lo = -law.d_a + ((law.c_b * (law.d_b - qi) ** -k + f) / law.c_a) ** (-1.0 / k)
    q = np.where(upper, q_up, q_lo)
    for _ in range(_NEWTON_MAX_ITER):
        a = law.d_a + q
        b = law.d_b - q
        fa = law.c_a * a ** -k
        fb = law.c_b * b ** -k
        step = (fa - fb - f) / (k * (fa / a + fb / b))
        q = q + step
        if np.all(np.abs(step) <= 1e-8 * np.minimum(a, b)):
            break
    return _out(q)


def leg_deflections(springs, forces) -> np.ndarray:
    """Per-leg inverse law: q_f,i with F_i(q_f,i) = forces[i] [m] for the legs' springs (3,)."""
    f = np.asarray(forces, dtype=float)
    if f.shape != (len(springs),):
        raise ValueError(f"forces: must be {len(springs)} leg forces [N], got {forces!r}")
    return np.array([float(spring_deflection(sp, fi)) for sp, fi in zip(springs, f)])


def deflection_limits(spring: SpringParams, limits, leg: int | None = None) -> tuple[float, float]:
    """Admissible spring deflection interval [m]: |q_f| <= the spring stroke limit (of `leg`, else
    the common limits.max_spring_stroke) and both chamber pressures <= max_chamber_pressure."""
    q_lo, q_hi = spring.law.deflection_for_pressure(limits.max_chamber_pressure)
    s = limits.max_spring_stroke if leg is None else limits.spring_strokes[leg]
    return max(q_lo, -s), min(q_hi, s)
