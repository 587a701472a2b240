"""Quasi-static problems of the VSM (thesis 3.6, Table 2, Alg. 2-5), solved exactly and robustly.

Model: leg lengths l(x) = q_a + q_f (eq. 3.4), leg forces τ_i = F(q_f,i) (eq. 3.16/3.17, positive =
the leg pushes), equilibrium (thesis 3.6)

    J†(x)ᵀ τ - f = 0,

with f = [f_beta, f_gamma] [Nm] the *external torque* in the thesis's sense: the load torque the
mechanism carries, i.e. the generalised torque the legs exert on the end-effector (eq. 3.12). The
environment (ground, load unit) acts on the end-effector with -f. Stiffness K = -df/dx at fixed
q_a (positive definite when stable, see vsm_control.model.stiffness).

Problems (Table 2):
  solve_forward       q_a, f  -> x, q_f      (Alg. 2): 2-D damped Newton on the potential
                      Pi(x) = sum e(l_i(x) - q_a,i) + fᵀx (grad Pi = -(J†ᵀτ - f), Hessian = K), so it
                      finds the stable equilibrium and never leaves the chamber range.
  solve_forward_full  q_a, q_f -> x, f       (Alg. 3): rigid forward kinematics on l = q_a + q_f, then f.
  solve_inverse       x, f (+ objective) -> q_a, q_f (Alg. 4/5 replaced): with pose and load fixed the
                      leg forces are τ = τ_p + s n, τ_p = J† (J†ᵀJ†)⁻¹ f the minimum-norm solution and
                      n the unit kernel direction of J†ᵀ (Fig. 3.6); the single internal preload s [N]
                      is the only free parameter. Every limit maps to an interval of s (exact), and
                      s is chosen for the objective by 1-D bracketed Newton:
        'pitch_stiffness'  K_beta_beta = pitch_stiffness   [Nm/rad]
        'roll_stiffness'   K_gamma_gamma = roll_stiffness  [Nm/rad]
        'weighted_fit'     min w_b (K_bb - t_b)² + w_g (K_gg - t_g)² (default w = 1/t²: relative errors)
        'min_energy'       min stored spring energy sum e(q_f,i) (thesis's future-work criterion)
        'min_force'        min max_i |τ_i| (keeps the drives furthest from their force limit)
        'preload'          s = preload [N] given directly
      K_vv(s) is convex in s (the spring stiffness is log-convex in q_f), so each stiffness target has
      at most two solutions; the one on the side of the stiffness minimum where the reference preload
      lies is returned (reference = the warm start's preload, else 0 = minimum-norm forces; on a tie
      the positive, compressive branch). The weighted fit and the minimum energy are found globally
      without a warm start (weighted fit: from the exact roots/minima of K_bb and K_gg; energy: grid
      plus Newton) and by local descent from the warm start's preload with one (continuation, as in
      the gait). reachable_range gives the K_bb and K_gg range over the admissible preloads (computed
      on first access).

Every result has success, status ('ok' or a failure code), reason, iterations and residuals; limit
violations are never silent. Malformed input (NaN, wrong shapes) raises ValueError.
Tolerances: equilibrium residual |J†ᵀτ(q_f) - f| < 1e-6 Nm for success (typically 1e-12), spring
law residual < 1e-6 N, kinematic residual |l - q_a - q_f| < 1e-12 m; stiffness targets are solved to
~1e-10 relative and success requires 1e-6 relative.
"""
from __future__ import annotations

import math
import numpy as np

from .kinematics import _pose, forward_kinematics, leg_geometry_scalar
from .params import Limits, VSMParams
from .stiffness import eig_sym2, stiffness_parts_scalar
from .spring import SpringLaw

OBJECTIVES = ("pitch_stiffness", "roll_stiffness", "weighted_fit", "min_energy", "min_force", "preload")

EQUILIBRIUM_TOL = 1e-6      # [Nm] success threshold on |J†ᵀτ - f|
SPRING_TOL = 1e-6           # [N] success threshold on |F(q_f) - τ|
TARGET_RTOL = 1e-9          # relative tolerance on stiffness targets
LIMIT_SLACK = 1e-9          # relative slack when re-checking limits on the final solution
_NAN3 = (math.nan, math.nan, math.nan)


# --------------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------------
class _LazyArray:
    """Read-only numpy view into a result's flat data, created on first access and then cached in
    the instance (numpy object creation dominates the cost of tiny results)."""

    __slots__ = ("name", "start", "shape", "size")

    def __init__(self, name: str, start: int, shape: tuple):
        self.name = name
        self.start = start
        self.shape = shape
        self.size = int(np.prod(shape))

    def __get__(self, obj, owner=None):
        if obj is None:
            return self
        d = obj.__dict__
        arr = d.get("_array")
        if arr is None:
            arr = np.array(d["_flat"], dtype=float)
            arr.setflags(write=False)
            d["_array"] = arr
        view = arr[self.start:self.start + self.size]
        if len(self.shape) > 1:
            view = view.reshape(self.shape)
        d[self.name] = view
        return view


class _Result:
    """Immutable solver result: scalar fields plus numpy array fields (see _ARRAYS)."""

    _SCALARS: tuple = ()
    _ARRAYS: tuple = ()  # ((name, shape), ...) in the order of the flat data

    def __init__(self, flat, **scalars):
        # every name in _SCALARS must be given (to_dict reads them all); not re-checked here: hot path
        d = self.__dict__
        d.update(scalars)
        d["_flat"] = flat

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        pos = 0
        for name, shape in cls._ARRAYS:
            setattr(cls, name, _LazyArray(name, pos, shape))
            pos += int(np.prod(shape))
        cls._FLAT_SIZE = pos

    def __setattr__(self, name, value):
        raise AttributeError(f"{type(self).__name__} is immutable")

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(success={self.success}, status={self.status!r}, "
                f"pose={self.pose.tolist()}, iterations={self.iterations})")

    def to_dict(self) -> dict:
        """Plain JSON-able dict of every field (SI units)."""
        out = {name: _plain(getattr(self, name)) for name in self._SCALARS}
        for name, _ in self._ARRAYS:
            out[name] = getattr(self, name).tolist()
        return out


class InverseResult(_Result):
    """Solution of the inverse quasi-static problem (SI units; see the module docstring).

    success, status ('ok' or a failure code), reason (text, '' when ok), objective;
    pose [beta, gamma] [rad]; external_torque f [Nm] (f = J†ᵀ τ); actuator_lengths q_a (3,) [m];
    spring_deflections q_f (3,) [m]; leg_forces τ (3,) [N] (sign of eq. 3.17); leg_lengths (3,) [m];
    preload s [N] along kernel_direction n (3,); preload_range admissible (s_min, s_max) [N];
    stiffness_matrix K, stiffness_active, stiffness_passive (2,2) [Nm/rad]; stiffness_eigenvalues
    ascending (2,), stiffness_eigenvectors (columns); chamber_pressures (3,2) (p_a, p_b) [Pa];
    spring_energy [J]; targets, achieved, reachable_range ({'pitch_stiffness': (lo, hi)} [Nm/rad]);
    iterations (function evaluations of the 1-D problem); residuals (equilibrium [Nm], spring [N],
    kinematic [m], target); violations (text per violated limit).
    """

    _SCALARS = ("success", "status", "reason", "objective", "preload", "preload_range", "spring_energy",
                "targets", "achieved", "reachable_range", "iterations", "residuals", "violations")

    @property
    def reachable_range(self) -> dict:
        """{'pitch_stiffness': (lo, hi), 'roll_stiffness': (lo, hi)} [Nm/rad]: K_bb and K_gg over the
        admissible preloads at this pose and load. Computed on first access (then cached) unless the
        solve already needed it; empty when the solve was asked not to report it or failed early."""
        d = self.__dict__
        full = d.get("_reachable_full")
        if full is None:
            full = dict(d.get("_reachable") or {})
            src = d.get("_range_source")
            if src is not None:
                for name, which in (("pitch_stiffness", 0), ("roll_stiffness", 2)):
                    if name not in full:
                        full[name] = _range_of(src, which)
            d["_reachable_full"] = full
        return full
    _ARRAYS = (("pose", (2,)), ("external_torque", (2,)), ("actuator_lengths", (3,)),
               ("spring_deflections", (3,)), ("leg_forces", (3,)), ("leg_lengths", (3,)),
               ("kernel_direction", (3,)), ("stiffness_matrix", (2, 2)), ("stiffness_active", (2, 2)),
               ("stiffness_passive", (2, 2)), ("stiffness_eigenvalues", (2,)),
               ("stiffness_eigenvectors", (2, 2)), ("chamber_pressures", (3, 2)))


class ForwardResult(_Result):
    """Solution of the forward quasi-static problem (Alg. 2).

    success, status, reason; pose [rad]; external_torque f [Nm] (input); actuator_lengths q_a
    (input) [m]; spring_deflections q_f, leg_forces τ, leg_lengths; stiffness_matrix K [Nm/rad] with
    eigenvalues/eigenvectors; chamber_pressures (3,2) [Pa]; spring_energy [J]; iterations (Newton
    steps); residual |J†ᵀτ - f| [Nm]; residuals; violations.
    """

    _SCALARS = ("success", "status", "reason", "spring_energy", "iterations", "residual", "residuals",
                "violations")
    _ARRAYS = (("pose", (2,)), ("external_torque", (2,)), ("actuator_lengths", (3,)),
               ("spring_deflections", (3,)), ("leg_forces", (3,)), ("leg_lengths", (3,)),
               ("stiffness_matrix", (2, 2)), ("stiffness_eigenvalues", (2,)), ("stiffness_eigenvectors", (2, 2)),
               ("chamber_pressures", (3, 2)))


class ForwardFullResult(_Result):
    """Solution of the full forward problem (Alg. 3): pose from l = q_a + q_f, load f = J†ᵀ τ(q_f).

    success, status, reason; pose [rad]; external_torque f [Nm]; actuator_lengths, spring_deflections
    (inputs) [m]; leg_forces [N]; iterations; residual rms leg-length mismatch [m]; residuals.
    """

    _SCALARS = ("success", "status", "reason", "iterations", "residual", "residuals")
    _ARRAYS = (("pose", (2,)), ("external_torque", (2,)), ("actuator_lengths", (3,)),
               ("spring_deflections", (3,)), ("leg_forces", (3,)))


def _plain(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (tuple, list)):
        return [_plain(x) for x in v]
    return v


# --------------------------------------------------------------------------------------------
# input checks
# --------------------------------------------------------------------------------------------
def _vec(value, n: int, name: str, unit: str) -> tuple:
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


def _pose_violation(limits: Limits, beta: float, gamma: float) -> str | None:
    (b0, b1), (g0, g1) = limits.pitch_range, limits.roll_range
    if not b0 <= beta <= b1:
        return f"pitch {beta:.6g} rad outside the work range [{b0:.6g}, {b1:.6g}] rad"
    if not g0 <= gamma <= g1:
        return f"roll {gamma:.6g} rad outside the work range [{g0:.6g}, {g1:.6g}] rad"
    return None


def _stroke_limits(params: VSMParams, limits: Limits, spring_stroke_limits) -> tuple:
    s = float(limits.max_spring_stroke)
    if spring_stroke_limits is None:
        return (s, s, s)
    per_leg = _vec(spring_stroke_limits, 3, "spring_stroke_limits", "m")
    for i, v in enumerate(per_leg):
        if not v > 0.0:
            raise ValueError(f"spring_stroke_limits[{i}]: must be > 0, got {v!r}")
    return tuple(min(s, v) for v in per_leg)


# --------------------------------------------------------------------------------------------
# the 1-D inverse problem
# --------------------------------------------------------------------------------------------
class _Preload:
    """Pose and load fixed: everything as a function of the internal preload s [N].

    Leg forces tau_i(s) = tp_i + s n_i, deflections q_i(s) = F^-1(tau_i) (inverse spring law, Newton
    warm-started with the first-order predictor dq_i/ds = -n_i / k_i from the previous evaluation),
    spring stiffness k_i = -F'(q_i) and the second/third derivatives of F needed for dK/ds, d2K/ds2.
    """

    __slots__ = ("law", "lengths", "jac", "hess", "n", "tp", "q", "k", "f2", "f3", "tau", "s_prev", "evals",
                 "tol", "which")

    def __init__(self, law: SpringLaw, lengths, jac, hess, n, tp, s0: float, which: int = 0):
        self.law = law
        self.lengths = lengths
        self.jac = jac
        self.hess = hess
        self.n = n
        self.tp = tp
        self.evals = 0
        self.tol = 1e-7  # relative to the gap to the nearer chamber end
        self.q = [0.0, 0.0, 0.0]
        self.k = [0.0, 0.0, 0.0]
        self.f2 = [0.0, 0.0, 0.0]
        self.f3 = [0.0, 0.0, 0.0]
        self.tau = [0.0, 0.0, 0.0]
        self.which = which
        self.s_prev = None  # first evaluation: cold (monotone) inverse spring law

    def eval(self, s: float):
        """(q, tau, k, F2, F3) per leg at preload s; k = -dF/dq [N/m], F2, F3 = d2F/dq2, d3F/dq3."""
        self.evals += 1
        law = self.law
        kap = law.kappa
        da, db, ca, cb = law.d_a, law.d_b, law.c_a, law.c_b
        c2 = kap * (kap + 1.0)
        c3 = c2 * (kap + 2.0)
        tol = self.tol
        cold = self.s_prev is None
        ds = 0.0 if cold else s - self.s_prev
        if not cold and ds == 0.0:
            return self.q, self.tau, self.k, self.f2, self.f3
        qs, ks, n, tp = self.q, self.k, self.n, self.tp
        taus, f2s, f3s = self.tau, self.f2, self.f3
        for i in (0, 1, 2):
            tau = tp[i] + s * n[i]
            ia = ib = fa = fb = kk = step = 0.0
            ok = False
            if cold:
                x = 0.0
            else:
                dq = n[i] / ks[i]
                x = qs[i] - ds * dq + 0.5 * ds * ds * dq * dq * f2s[i] / ks[i]  # 2nd-order predictor
            for _ in range(0 if cold else 8):
                a = da + x
                b = db - x
                if a <= 0.0 or b <= 0.0:
                    break
                ia = 1.0 / a
                ib = 1.0 / b
                fa = ca * a ** -kap
                fb = cb * b ** -kap
                kk = kap * (fa * ia + fb * ib)
                step = (fa - fb - tau) / kk
                x += step
                # quadratic convergence: remaining error ~ (step/gap)^2 * gap
                if abs(step) <= tol * (a if a < b else b):
                    ok = True
                    break
            if not ok:  # predictor failed: robust monotone start
                x = law.deflection(tau)
                ia = 1.0 / (da + x)
                ib = 1.0 / (db - x)
                fa = ca * ia ** kap
                fb = cb * ib ** kap
                kk = kap * (fa * ia + fb * ib)
                step = 0.0
            fa2 = fa * ia * ia
            fb2 = fb * ib * ib
            f2 = c2 * (fa2 - fb2)
            f3 = -c3 * (fa2 * ia + fb2 * ib)
            # derivatives were taken before the last step: first-order update to x
            qs[i] = x
            ks[i] = kk - f2 * step
            f2s[i] = f2 + f3 * step
            f3s[i] = f3
            taus[i] = tau
        self.s_prev = s
        return qs, taus, ks, f2s, f3s

    def kvv(self, s: float):
        """(K_vv, dK_vv/ds, d2K_vv/ds2) at preload s for the entry chosen by ``self.which``
        (0: pitch K_beta_beta, 2: roll K_gamma_gamma); the leg state is updated as in eval().
        Fused copy of eval() + the K accumulation: this is the inverse solver's inner loop."""
        self.evals += 1
        law = self.law
        kap = law.kappa
        da, db, ca, cb = law.d_a, law.d_b, law.c_a, law.c_b
        c2 = kap * (kap + 1.0)
        c3 = c2 * (kap + 2.0)
        tol = self.tol
        cold = self.s_prev is None
        ds = 0.0 if cold else s - self.s_prev
        qs, ks, f2s, f3s, taus = self.q, self.k, self.f2, self.f3, self.tau
        n, tp = self.n, self.tp
        col = 0 if self.which == 0 else 1
        which = self.which
        jac, hess = self.jac, self.hess
        val = d1 = d2 = 0.0
        for i in (0, 1, 2):
            ni = n[i]
            tau = tp[i] + s * ni
            ia = ib = fa = fb = kk = step = 0.0
            ok = False
            iters = 0
            x = 0.0
            if not cold:
                kp = ks[i]
                x0 = qs[i]
                dq = ds * ni / kp
                # small moves: 2nd-order predictor + Newton; big jumps: the table start below
                g0 = da + x0 if da + x0 < db - x0 else db - x0
                if -0.8 * g0 < dq < 0.8 * g0:
                    x = x0 - dq + 0.5 * dq * dq * f2s[i] / kp
                    iters = 6
            for _ in range(iters):
                a = da + x
                b = db - x
                if a <= 0.0 or b <= 0.0:
                    break
                ia = 1.0 / a
                ib = 1.0 / b
                fa = ca * a ** -kap
                fb = cb * b ** -kap
                kk = kap * (fa * ia + fb * ib)
                step = (fa - fb - tau) / kk
                x += step
                lim = tol * (a if a < b else b)
                if -lim <= step <= lim:
                    ok = True
                    break
            if not ok:
                x = law.deflection(tau)
                ia = 1.0 / (da + x)
                ib = 1.0 / (db - x)
                fa = ca * ia ** kap
                fb = cb * ib ** kap
                kk = kap * (fa * ia + fb * ib)
                step = 0.0
            fa2 = fa * ia * ia
            fb2 = fb * ib * ib
            f2 = c2 * (fa2 - fb2)
            f3 = -c3 * (fa2 * ia + fb2 * ib)
            k = kk - f2 * step
            f2 += f3 * step
            qs[i] = x
            ks[i] = k
            f2s[i] = f2
            f3s[i] = f3
            taus[i] = tau
            j = jac[i][col]
            h = hess[i][which]
            j2 = j * j
            val += j2 * k - tau * h
            d1 += j2 * f2 * ni / k - ni * h
            d2 -= j2 * ni * ni * (f3 * k + f2 * f2) / (k * k * k)
        self.s_prev = s
        return val, d1, d2

    def both_entries(self, s: float):
        """((K_bb, d1, d2), (K_gg, d1, d2)) in one evaluation."""
        _, taus, ks, f2s, f3s = self.eval(s)
        vb = b1 = b2 = vg = g1 = g2 = 0.0
        for i in (0, 1, 2):
            jb, jg = self.jac[i]
            hbb, _, hgg = self.hess[i]
            n = self.n[i]
            k = ks[i]
            dk = f2s[i] * n / k
            ddk = -n * n * (f3s[i] * k + f2s[i] * f2s[i]) / (k * k * k)
            vb += jb * jb * k - taus[i] * hbb
            b1 += jb * jb * dk - n * hbb
            b2 += jb * jb * ddk
            vg += jg * jg * k - taus[i] * hgg
            g1 += jg * jg * dk - n * hgg
            g2 += jg * jg * ddk
        return (vb, b1, b2), (vg, g1, g2)

    def energy(self, s: float):
        """(E, dE/ds, d2E/ds2) of the stored spring energy [J, J/N, J/N^2]."""
        qs, taus, ks, f2s, _ = self.eval(s)
        law = self.law
        e = d1 = d2 = 0.0
        for i in (0, 1, 2):
            n = self.n[i]
            k = ks[i]
            e += law.energy(qs[i])
            d1 += taus[i] * n / k
            d2 += n * n * (1.0 / k - taus[i] * f2s[i] / (k * k * k))
        return e, d1, d2


def _newton_final(x: float, g: float, d1: float, d2: float, tol: float, lo: float, hi: float):
    """x - g/d1 if that Newton step lands inside (lo, hi) and its predicted residual
    |d2/2 (g/d1)^2| is below tol/10 (quadratic convergence), else None. The caller does not
    evaluate there: the final configuration is computed and verified by _finish_inverse."""
    if d1 == 0.0:
        return None
    step = g / d1
    if abs(0.5 * d2 * step * step) > 0.1 * tol:
        return None
    x_new = x - step
    a, b = (lo, hi) if lo < hi else (hi, lo)
    return x_new if a <= x_new <= b else None


def _rtsafe(fun, target: float, lo: float, hi: float, x: float, val: float, d1: float, tol_f: float,
            max_iter: int = 60, d2: float = math.inf):
    """Root of fun(x)[0] = target between lo (value < target) and hi (value > target), in any
    order: Newton safeguarded by bisection, starting at x with known (val, d1, d2). fun returns
    (value, d1, d2). Returns (x, value, iterations); value is nan when the last Newton step was
    taken without evaluation (see _newton_final)."""
    for it in range(1, max_iter + 1):
        g = val - target
        if abs(g) <= tol_f:
            return x, val, it
        if g < 0.0:
            lo = x
        else:
            hi = x
        xf = _newton_final(x, g, d1, d2, tol_f, lo, hi)
        if xf is not None:
            return xf, math.nan, it
        a, b = (lo, hi) if lo < hi else (hi, lo)
        x_new = x - g / d1 if d1 != 0.0 else math.nan
        if not a < x_new < b:
            x_new = 0.5 * (a + b)
        if abs(x_new - x) <= 1e-15 * max(1.0, abs(x)):
            return x_new, fun(x_new)[0], it
        x = x_new
        val, d1, d2 = fun(x)
    return x, val, max_iter


def _minimize_1d(fun, a: float, b: float, x_start: float, n_grid: int = 9, max_iter: int = 60):
    """Global-ish minimiser of a smooth fun (value, d1, d2) on [a, b]: a grid locates the basin,
    Newton on fun' safeguarded by bisection refines it. Returns (x, value, iterations)."""
    if b - a <= 1e-12 * max(1.0, abs(a), abs(b)):
        x = 0.5 * (a + b)
        return x, fun(x)[0], 1
    xs = [a + (b - a) * i / (n_grid - 1) for i in range(n_grid)]
    if a < x_start < b:
        xs.append(x_start)
        xs.sort()
    vals = [fun(x) for x in xs]
    best = min(range(len(xs)), key=lambda i: vals[i][0])
    lo = xs[max(best - 1, 0)]
    hi = xs[min(best + 1, len(xs) - 1)]
    x = xs[best]
    val, d1, d2 = vals[best]
    it = 0
    if x == a and d1 >= 0.0 or x == b and d1 <= 0.0:
        return x, val, len(xs)
    for it in range(1, max_iter + 1):
        if d1 < 0.0:
            lo = x
        else:
            hi = x
        x_new = x - d1 / d2 if d2 > 0.0 else math.nan
        if not (lo < x_new < hi):
            x_new = 0.5 * (lo + hi)
        if abs(x_new - x) <= 1e-13 * max(1.0, abs(x)) or hi - lo <= 1e-13 * max(1.0, abs(x)):
            x = x_new
            break
        x = x_new
        val, d1, d2 = fun(x)
    val = fun(x)[0]
    # the refined point must not be worse than the best sample (a non-convex basin edge)
    if val > vals[best][0]:
        return xs[best], vals[best][0], len(xs) + it
    return x, val, len(xs) + it


def _weighted_fit_global(prob: _Preload, fun, targets, s_lo: float, s_hi: float, s_ref: float) -> float:
    """Global minimiser of the weighted fit Phi(s) = sum w (K_vv(s) - t_v)²: K_bb and K_gg are convex in
    s, so the minimum lies near a root of K_vv = t_v (at most two per axis), near a minimum of K_vv
    or at an end. Those candidates are found exactly, then refined by local descent from the best."""
    cands = [s_lo, s_hi, s_ref]
    for which, t in ((0, targets[0]), (2, targets[1])):
        prob.which = which
        hist = []

        def kf(s):
            r = prob.kvv(s)
            hist.append((s, r[0], r[1], r[2]))
            return r

        lo_v, hi_v = kf(s_lo), kf(s_hi)
        s_min, k_min = _convex_min(kf, hist, s_lo, s_hi, lo_v, hi_v, TARGET_RTOL * max(1.0, t))
        cands.append(s_min)
        if k_min < t:
            tol = TARGET_RTOL * max(1.0, t)
            m = kf(s_min)
            if lo_v[0] > t:  # root on the decreasing branch
                cands.append(_rtsafe(kf, t, s_min, s_lo, s_lo, lo_v[0], lo_v[1], tol, d2=lo_v[2])[0])
            if hi_v[0] > t:  # root on the increasing branch
                cands.append(_rtsafe(kf, t, s_min, s_hi, s_hi, hi_v[0], hi_v[1], tol, d2=hi_v[2])[0])
            del m
    cands = [min(max(c, s_lo), s_hi) for c in cands]
    vals = sorted((fun(c)[0], c) for c in cands)
    found = []
    for _, c in vals[:3]:
        s = _minimize_local(fun, s_lo, s_hi, c)
        found.append((fun(s)[0], s))
    best_v = min(v for v, _ in found)
    # twins (equal fit, e.g. +-s at the symmetric neutral pose): the compressive (larger) preload
    return max(s for v, s in found if v <= best_v + 1e-9 * max(best_v, 1e-12))


def _minimize_local(fun, a: float, b: float, x0: float, max_iter: int = 80) -> float:
    """Local minimiser of a smooth fun (value, d1, d2) on [a, b] from x0 (warm start: follows the
    basin of the previous solution, as a continuation would). Monotone descent: Newton steps where
    fun'' > 0, gradient-sign steps otherwise, inside a trust radius that grows on success and
    shrinks on failure, so the iterate never jumps into another basin."""
    x = x0
    v, g, h = fun(x)
    delta = 0.02 * (b - a)
    for _ in range(max_iter):
        if g == 0.0:
            return x
        step = -g / h if h > 0.0 else -math.copysign(delta, g)
        if h > 0.0 and abs(step) <= 1e-12 * max(1.0, abs(x)):
            return min(max(x + step, a), b)
        if abs(step) > delta:
            step = math.copysign(delta, step)
        x_new = min(max(x + step, a), b)
        if x_new == x:
            return x  # at a bound, the minimum lies beyond it
        v_new, g_new, h_new = fun(x_new)
        if v_new <= v + 1e-14 * max(1.0, abs(v)):
            delta = max(delta, 2.0 * abs(x_new - x))
            x, v, g, h = x_new, v_new, g_new, h_new
        else:
            delta = 0.5 * abs(x_new - x)
            if delta <= 1e-12 * max(1.0, abs(x)):
                return x
    return x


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
    flat = [beta, gamma, f[0], f[1], *_NAN3, *_NAN3, *_NAN3, *lengths, *n] + [nan] * 24
    return InverseResult(
        flat, success=False, status=status, reason=reason, objective=objective, preload=nan,
        preload_range=tuple(preload_range), spring_energy=nan, targets=dict(targets or {}), achieved={},
        _reachable=dict(reachable or {}), iterations=iterations, residuals={}, violations=())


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
    warm_start: a previous InverseResult or a preload value [N]: picks the stiffness branch / start.
    limits: override of params.limits (e.g. relaxed limits for an offline study).
    spring_stroke_limits: per-leg |q_f| limits (3,) [m] tighter than limits.max_spring_stroke.
    report_range: make reachable_range (pitch and roll) available, computed on first access; False:
        not available except when the solve needed it (unreachable target, weighted_fit).

    Failure codes: 'pose_outside_workspace', 'singular_pose', 'infeasible_limits',
    'stiffness_target_unreachable', 'preload_outside_range', 'unstable_equilibrium',
    'no_convergence'. On 'stiffness_target_unreachable' the nearest admissible configuration is
    returned (success False): callers must check ``success`` before commanding it.
    """
    beta, gamma = _pose(pose)
    f = _vec(external_torque, 2, "external_torque", "Nm")
    objective = _infer_objective(objective, pitch_stiffness, roll_stiffness, preload)
    t_pitch = _finite_or_none(pitch_stiffness, "pitch_stiffness", positive=True)
    t_roll = _finite_or_none(roll_stiffness, "roll_stiffness", positive=True)
    s_given = _finite_or_none(preload, "preload")
    targets: dict = {}
    if objective == "pitch_stiffness":
        if t_pitch is None:
            raise ValueError("pitch_stiffness: required by objective 'pitch_stiffness'")
        targets = {"pitch_stiffness": t_pitch}
    elif objective == "roll_stiffness":
        if t_roll is None:
            raise ValueError("roll_stiffness: required by objective 'roll_stiffness'")
        targets = {"roll_stiffness": t_roll}
    elif objective == "weighted_fit":
        if t_pitch is None or t_roll is None:
            raise ValueError("pitch_stiffness, roll_stiffness: both required by objective 'weighted_fit'")
        w = (1.0 / t_pitch ** 2, 1.0 / t_roll ** 2) if weights is None else _vec(weights, 2, "weights", "(rad/Nm)^2")
        if w[0] < 0.0 or w[1] < 0.0 or w[0] + w[1] == 0.0:
            raise ValueError(f"weights: must be >= 0 and not both 0, got {weights!r}")
        targets = {"pitch_stiffness": t_pitch, "roll_stiffness": t_roll, "weights": list(w)}
    elif objective == "preload":
        if s_given is None:
            raise ValueError("preload: required by objective 'preload'")
        targets = {"preload": s_given}
    if warm_start is None:
        s_ref = 0.0
    elif isinstance(warm_start, InverseResult):
        s_ref = warm_start.preload if math.isfinite(warm_start.preload) else 0.0
    else:
        s_ref = _finite_or_none(warm_start, "warm_start")
    lim = params.limits if limits is None else limits
    stroke = _stroke_limits(params, lim, spring_stroke_limits)

    bad_pose = _pose_violation(lim, beta, gamma)
    if bad_pose:
        return _fail_inverse(objective, beta, gamma, f, "pose_outside_workspace", bad_pose, targets=targets)

    law: SpringLaw = params.spring.law
    lengths, jac, hess = leg_geometry_scalar(params, beta, gamma)
    (jb0, jg0), (jb1, jg1), (jb2, jg2) = jac
    # kernel of J†ᵀ: cross product of its two columns
    n0 = jb1 * jg2 - jb2 * jg1
    n1 = jb2 * jg0 - jb0 * jg2
    n2 = jb0 * jg1 - jb1 * jg0
    nn = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    m11 = jb0 * jb0 + jb1 * jb1 + jb2 * jb2
    m12 = jb0 * jg0 + jb1 * jg1 + jb2 * jg2
    m22 = jg0 * jg0 + jg1 * jg1 + jg2 * jg2
    det = m11 * m22 - m12 * m12
    if not nn > 1e-12 * (m11 + m22) or not det > 1e-24 * (m11 + m22) ** 2:
        return _fail_inverse(objective, beta, gamma, f, "singular_pose", "J† loses rank at this pose",
                             targets=targets, lengths=lengths)
    if n0 + n1 + n2 < 0.0:
        nn = -nn
    n = (n0 / nn, n1 / nn, n2 / nn)
    y0 = (m22 * f[0] - m12 * f[1]) / det
    y1 = (m11 * f[1] - m12 * f[0]) / det
    tp = tuple(jb * y0 + jg * y1 for jb, jg in jac)

    # admissible preload interval from every per-leg limit (exact)
    fixed = _fixed_bounds(law, float(lim.max_chamber_pressure), stroke)
    s_lo, s_hi = -math.inf, math.inf
    lo_why = hi_why = ""
    fmax = float(lim.max_leg_force)
    amin, amax = lim.actuator_bounds
    for i in range(3):
        leg = i + 1
        q_lo, why_qlo, f_at_qlo, q_hi, why_qhi, f_at_qhi = fixed[i]
        if lengths[i] - amax[i] > q_lo:
            q_lo, why_qlo, f_at_qlo = lengths[i] - amax[i], "actuator maximum length", None
        if lengths[i] - amin[i] < q_hi:
            q_hi, why_qhi, f_at_qhi = lengths[i] - amin[i], "actuator minimum length", None
        if q_lo >= q_hi:
            return _fail_inverse(
                objective, beta, gamma, f, "infeasible_limits",
                f"leg {leg}: no spring deflection is admissible at this pose ({why_qlo} needs q_f >= {q_lo:.6g} m, "
                f"{why_qhi} needs q_f <= {q_hi:.6g} m)", targets=targets, lengths=lengths, n=n)
        t_lo, why_tlo = law.force(q_hi) if f_at_qhi is None else f_at_qhi, why_qhi
        t_hi, why_thi = law.force(q_lo) if f_at_qlo is None else f_at_qlo, why_qlo
        if -fmax > t_lo:
            t_lo, why_tlo = -fmax, "leg force limit"
        if fmax < t_hi:
            t_hi, why_thi = fmax, "leg force limit"
        ni = n[i]
        if abs(ni) < 1e-12:
            if not t_lo <= tp[i] <= t_hi:
                return _fail_inverse(objective, beta, gamma, f, "infeasible_limits",
                                     f"leg {leg}: force {tp[i]:.6g} N is fixed by the load and violates the "
                                     f"{why_tlo if tp[i] < t_lo else why_thi}", targets=targets, lengths=lengths, n=n)
            continue
        a = (t_lo - tp[i]) / ni
        b = (t_hi - tp[i]) / ni
        wa, wb = why_tlo, why_thi
        if ni < 0.0:
            a, b, wa, wb = b, a, wb, wa
        if a > s_lo:
            s_lo, lo_why = a, f"leg {leg} {wa}"
        if b < s_hi:
            s_hi, hi_why = b, f"leg {leg} {wb}"
    if s_lo > s_hi:
        return _fail_inverse(
            objective, beta, gamma, f, "infeasible_limits",
            f"no internal preload satisfies all limits under this load: {lo_why} needs s >= {s_lo:.6g} N, "
            f"{hi_why} needs s <= {s_hi:.6g} N", targets=targets, lengths=lengths, n=n,
            preload_range=(s_lo, s_hi))

    s_ref_c = min(max(s_ref, s_lo), s_hi)
    prob = _Preload(law, lengths, jac, hess, n, tp, s_ref_c)
    reachable: dict = {}
    status, reason = "ok", ""

    if objective in ("pitch_stiffness", "roll_stiffness"):
        prob.which = 0 if objective == "pitch_stiffness" else 2
        t = t_pitch if prob.which == 0 else t_roll
        s, ok, rng = _solve_stiffness_target(prob.kvv, t, s_lo, s_hi, s_ref_c, False)
        if rng is not None:
            reachable[objective] = rng
        if not ok:
            status = "stiffness_target_unreachable"
            reason = (f"{objective.replace('_', ' ')} target {t:.6g} Nm/rad is outside the reachable range "
                      f"[{rng[0]:.6g}, {rng[1]:.6g}] Nm/rad at this pose and load; nearest admissible returned")
    elif objective == "weighted_fit":
        w0, w1 = targets["weights"]

        def fun(s):
            (vb, b1, b2), (vg, g1, g2) = prob.both_entries(s)
            eb, eg = vb - t_pitch, vg - t_roll
            return (w0 * eb * eb + w1 * eg * eg, 2.0 * (w0 * eb * b1 + w1 * eg * g1),
                    2.0 * (w0 * (b1 * b1 + eb * b2) + w1 * (g1 * g1 + eg * g2)))

        s = (_minimize_local(fun, s_lo, s_hi, s_ref_c) if warm_start is not None
             else _weighted_fit_global(prob, fun, (t_pitch, t_roll), s_lo, s_hi, s_ref_c))
    elif objective == "min_energy":
        s = (_minimize_local(prob.energy, s_lo, s_hi, s_ref_c) if warm_start is not None
             else _minimize_1d(prob.energy, s_lo, s_hi, s_ref_c)[0])
    elif objective == "min_force":
        s = _min_max_force(tp, n, s_lo, s_hi)
    else:  # preload
        s = s_given
        if not s_lo <= s <= s_hi:
            status = "preload_outside_range"
            reason = f"preload {s:.6g} N outside the admissible range [{s_lo:.6g}, {s_hi:.6g}] N"
            s = min(max(s, s_lo), s_hi)
    iterations = prob.evals
    return _finish_inverse(params, lim, stroke, objective, beta, gamma, f, prob, s, (s_lo, s_hi), targets,
                           reachable, status, reason, iterations, report_range)


def _range_of(src, which: int) -> tuple[float, float]:
    """(min, max) of K_vv (which = 0: pitch, 2: roll) over the admissible preloads (lazy range)."""
    law, lengths, jac, hess, n, tp, s_lo, s_hi = src
    prob = _Preload(law, lengths, jac, hess, n, tp, s_lo, which)
    fun = prob.kvv
    hist = []

    def f(s):
        r = fun(s)
        hist.append((s, r[0], r[1], r[2]))
        return r

    lo_v, hi_v = f(s_lo), f(s_hi)
    _, k_min = _convex_min(f, hist, s_lo, s_hi, lo_v, hi_v, TARGET_RTOL * max(1.0, lo_v[0], hi_v[0]))
    return (min(k_min, lo_v[0], hi_v[0]), max(lo_v[0], hi_v[0]))


_FIXED_BOUNDS: dict = {}


def _fixed_bounds(law: SpringLaw, p_max: float, stroke: tuple) -> tuple:
    """Per leg (q_lo, why, F(q_lo), q_hi, why, F(q_hi)) from the pose-independent limits (chamber
    pressure, spring stroke); cached per spring law and limits."""
    key = (id(law), p_max, stroke)
    hit = _FIXED_BOUNDS.get(key)
    if hit is not None and hit[0] is law:
        return hit[1]
    q_plo, q_phi = law.deflection_for_pressure(p_max)
    out = []
    for s in stroke:
        q_lo, why_lo = (q_plo, "chamber pressure limit") if q_plo >= -s else (-s, "spring stroke limit")
        q_hi, why_hi = (q_phi, "chamber pressure limit") if q_phi <= s else (s, "spring stroke limit")
        out.append((q_lo, why_lo, law.force(q_lo), q_hi, why_hi, law.force(q_hi)))
    if len(_FIXED_BOUNDS) > 64:
        _FIXED_BOUNDS.clear()
    _FIXED_BOUNDS[key] = (law, tuple(out))
    return tuple(out)


def _solve_stiffness_target(fun, t: float, s_lo: float, s_hi: float, s0: float, report_range: bool):
    """Preload s with K_vv(s) = t, K_vv convex in s (fun returns K, dK/ds, d2K/ds2).

    Returns (s, reached, range or None). Branch rule: the root on the side of the minimum where s0
    lies (tie: the positive side); if that side cannot reach t within [s_lo, s_hi], the other side.
    """
    tol = TARGET_RTOL * max(1.0, abs(t))
    hist = []
    raw_fun = fun

    def fun(s):
        r = raw_fun(s)
        hist.append((s, r[0], r[1], r[2]))
        return r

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
        k, dk = k0, d1
        for _ in range(100):
            if dk == 0.0:
                break
            s_new = s - (k - t) / dk
            if s_new <= s_lo or s_new >= s_hi:
                side = 1 if s_new >= s_hi else -1
                kb, db_, _ = end(side)
                if kb > t:
                    break
                s, _, _ = _rtsafe(fun, t, s_hi if side > 0 else s_lo, s, s_hi if side > 0 else s_lo, kb, db_, tol)
                ok = True
                break
            k_new, dk_new, d2_new = fun(s_new)
            if abs(k_new - t) <= tol:
                s, ok = s_new, True
                break
            if k_new < t:  # crossed (rounding or weak non-convexity): bracketed finish
                s, _, _ = _rtsafe(fun, t, s_new, s, s_new, k_new, dk_new, tol, d2=d2_new)
                ok = True
                break
            if dk_new * dk < 0.0:  # passed the minimum while still above t
                s = s_new
                break
            xf = _newton_final(s_new, k_new - t, dk_new, d2_new, tol, s_new, s_lo if dk_new > 0.0 else s_hi)
            if xf is not None:
                s, ok = xf, True
                break
            s, k, dk = s_new, k_new, dk_new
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
                    s, _, _ = _rtsafe(fun, t, s_in, x, x, kx, gx1, tol, d2=gx2)
                    ok = True
                    break
                xf = _newton_final(x, kx - t, gx1, gx2, tol, x, s_end)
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
        s_min, k_min = _convex_min(fun, hist, s_lo, s_hi, lo_v, hi_v, tol)
        rng = (min(k_min, lo_v[0], hi_v[0]), max(lo_v[0], hi_v[0]))
        if not ok and t < rng[0]:
            s = s_min
    return s, ok, rng


def _convex_min(fun, hist, s_lo: float, s_hi: float, lo_v, hi_v, tol: float, max_iter: int = 60):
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


def _limit_check(lim: Limits, q_a, q_f, taus, pressures, stroke) -> tuple:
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


def _finish_inverse(params, lim, stroke, objective, beta, gamma, f, prob: _Preload, s, s_range, targets,
                    reachable, status, reason, iterations, report_range=True) -> InverseResult:
    law = prob.law
    n, tp, lengths, jac, hess = prob.n, prob.tp, prob.lengths, prob.jac, prob.hess
    range_source = (law, lengths, jac, hess, n, tp, s_range[0], s_range[1]) if report_range else None
    kap = law.kappa
    da, db, ca, cb, p0a, p0b = law.d_a, law.d_b, law.c_a, law.c_b, law.p0_a, law.p0_b
    q_f = [0.0, 0.0, 0.0]
    q_a = [0.0, 0.0, 0.0]
    taus = [0.0, 0.0, 0.0]
    pressures = [0.0] * 6
    res_spring = res_kin = 0.0
    energy = 0.0
    a11 = a12 = a22 = p11 = p12 = p22 = fb_ = fg_ = 0.0
    k1 = kap - 1.0
    inv_area = 1.0 / law.area
    e0 = ca * law._e_a0 + cb * law._e_b0
    warm = prob.s_prev is not None
    ds = s - prob.s_prev if warm else 0.0
    tol = prob.tol
    for i in (0, 1, 2):
        ni = n[i]
        tau_req = tp[i] + s * ni
        # deflection for the final preload: predictor from the last evaluation, then Newton
        x = 0.0
        ok = False
        if warm and ds == 0.0:
            x = prob.q[i]  # converged at this preload by the last evaluation
            ok = True
        elif warm:
            kp = prob.k[i]
            dq = ni / kp
            x = prob.q[i] - ds * dq + 0.5 * ds * ds * dq * dq * prob.f2[i] / kp
            for _ in range(8):
                a = da + x
                b = db - x
                if a <= 0.0 or b <= 0.0:
                    break
                fa = ca * a ** -kap
                fb = cb * b ** -kap
                step = (fa - fb - tau_req) / (kap * (fa / a + fb / b))
                x += step
                if abs(step) <= tol * (a if a < b else b):
                    ok = True
                    break
        if not ok:
            x = law.deflection(tau_req)
        # exact spring state at the final deflection
        a = da + x
        b = db - x
        fa = ca * a ** -kap
        fb = cb * b ** -kap
        tau = fa - fb
        k = kap * (fa / a + fb / b)
        q_f[i] = x
        taus[i] = tau
        q_a[i] = lengths[i] - x
        r = abs(lengths[i] - q_a[i] - x)
        if r > res_kin:
            res_kin = r
        r = abs(tau - tau_req)
        if r > res_spring:
            res_spring = r
        pressures[2 * i] = fa * inv_area      # c_a a^-kappa = A p_a
        pressures[2 * i + 1] = fb * inv_area
        energy += fa * a + fb * b             # c a^(1-kappa) terms of e(q)
        jb, jg = jac[i]
        hbb, hbg, hgg = hess[i]
        a11 -= tau * hbb
        a12 -= tau * hbg
        a22 -= tau * hgg
        p11 += k * jb * jb
        p12 += k * jb * jg
        p22 += k * jg * jg
        fb_ += tau * jb
        fg_ += tau * jg
    energy = (energy - 3.0 * e0) / k1
    k11, k12, k22 = a11 + p11, a12 + p12, a22 + p22
    (e_lo, e_hi), (v_lo, v_hi) = eig_sym2(k11, k12, k22)
    res_eq = math.hypot(fb_ - f[0], fg_ - f[1])
    achieved = {"pitch_stiffness": k11, "roll_stiffness": k22, "preload": s, "spring_energy": energy,
                "max_leg_force": max(abs(taus[0]), abs(taus[1]), abs(taus[2]))}
    residuals = {"equilibrium": res_eq, "spring": res_spring, "kinematic": res_kin}
    if objective == "pitch_stiffness" or objective == "roll_stiffness":
        residuals["target"] = achieved[objective] - targets[objective]
    elif objective == "weighted_fit":
        residuals["target"] = math.hypot(k11 - targets["pitch_stiffness"], k22 - targets["roll_stiffness"])
    violations = _limit_check(lim, q_a, q_f, taus, pressures, stroke)
    if status == "ok":
        if violations:
            status, reason = "infeasible_limits", "; ".join(violations)
        elif not (res_eq < EQUILIBRIUM_TOL and res_spring < SPRING_TOL):
            status, reason = "no_convergence", f"equilibrium residual {res_eq:.3g} Nm, spring residual {res_spring:.3g} N"
        elif not e_lo > 0.0:
            status, reason = "unstable_equilibrium", (
                f"stiffness eigenvalues ({e_lo:.6g}, {e_hi:.6g}) Nm/rad: the configuration is not stable")
        elif (objective == "pitch_stiffness" or objective == "roll_stiffness") and \
                abs(residuals["target"]) > 1e3 * TARGET_RTOL * max(1.0, targets[objective]):
            status, reason = "no_convergence", f"stiffness target residual {residuals['target']:.3g} Nm/rad"
    flat = [beta, gamma, f[0], f[1], *q_a, *q_f, *taus, *lengths, *n, k11, k12, k12, k22, a11, a12, a12, a22,
            p11, p12, p12, p22, e_lo, e_hi, v_lo[0], v_hi[0], v_lo[1], v_hi[1], *pressures]
    return InverseResult(
        flat, success=status == "ok", status=status, reason=reason, objective=objective, preload=float(s),
        preload_range=(float(s_range[0]), float(s_range[1])), spring_energy=energy, targets=targets,
        achieved=achieved, _reachable=reachable, _range_source=range_source, iterations=iterations,
        residuals=residuals,
        violations=violations)


# --------------------------------------------------------------------------------------------
# forward problems
# --------------------------------------------------------------------------------------------
def _uniform_start(params, q_a):
    """Pose with equal deflection c in every leg (l_i(x) - q_a,i = c): Newton on (beta, gamma, c)."""
    beta = gamma = 0.0
    lengths, _, _ = leg_geometry_scalar(params, 0.0, 0.0, second_order=False)
    c = sum(l_i - qa for l_i, qa in zip(lengths, q_a)) / 3.0
    for _ in range(30):
        lengths, jac, _ = leg_geometry_scalar(params, beta, gamma, second_order=False)
        r = [lengths[i] - q_a[i] - c for i in range(3)]
        # rows [jb, jg, -1] (3x3) solve by Cramer
        a = [[jac[i][0], jac[i][1], -1.0] for i in range(3)]
        det = (a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
               + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]))
        if abs(det) < 1e-30:
            break
        sol = []
        for col in range(3):
            m = [row[:] for row in a]
            for i in range(3):
                m[i][col] = r[i]
            sol.append((m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
                        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])) / det)
        beta -= sol[0]
        gamma -= sol[1]
        c -= sol[2]
        if abs(sol[0]) + abs(sol[1]) < 1e-14:
            break
        if abs(beta) > 1.5 or abs(gamma) > 1.5:
            return 0.0, 0.0
    return beta, gamma


def _forward_state(params, law: SpringLaw, q_a, f, beta: float, gamma: float):
    """Everything the forward Newton needs at pose x, in one pass: (Pi, R_beta, R_gamma, K11, K12,
    K22) with Pi the potential, R = J†ᵀτ - f and K the stiffness; None outside the chamber range."""
    lengths, jac, hess = leg_geometry_scalar(params, beta, gamma)
    kap = law.kappa
    da, db, ca, cb = law.d_a, law.d_b, law.c_a, law.c_b
    k1 = kap - 1.0
    pi = f[0] * beta + f[1] * gamma - 3.0 * (ca * law._e_a0 + cb * law._e_b0) / k1
    rb = -f[0]
    rg = -f[1]
    k11 = k12 = k22 = 0.0
    for i in (0, 1, 2):
        q = lengths[i] - q_a[i]
        a = da + q
        b = db - q
        if not (a > 0.0 and b > 0.0):
            return None
        fa = ca * a ** -kap
        fb = cb * b ** -kap
        tau = fa - fb
        k = kap * (fa / a + fb / b)
        pi += (fa * a + fb * b) / k1          # spring energy e(q), see SpringLaw.energy
        jb, jg = jac[i]
        hbb, hbg, hgg = hess[i]
        rb += tau * jb
        rg += tau * jg
        k11 += k * jb * jb - tau * hbb
        k12 += k * jb * jg - tau * hbg
        k22 += k * jg * jg - tau * hgg
    return pi, rb, rg, k11, k12, k22


def solve_forward(params: VSMParams, q_a, external_torque=(0.0, 0.0), x0=None, *, tol: float = 1e-10,
                  max_iter: int = 100, limits: Limits | None = None) -> ForwardResult:
    """Pose x and spring deflections q_f for actuator coordinates q_a (3,) [m] under the load
    f = external_torque [Nm] (Alg. 2 / Table 2 'QuasiStaticForward'): J†(x)ᵀ τ(l(x) - q_a) = f.

    Damped Newton on the potential Pi(x) (module docstring): the step solves K δx = J†ᵀτ - f, with a
    shift when K is not positive definite and a backtracking line search that keeps every q_f inside
    the chamber range; converged when |J†ᵀτ - f| < tol [Nm]. x0 (warm start) [rad] defaults to the pose
    with equal deflection of all springs. Limits are checked on the result: violations make
    success False with status 'limits_exceeded' (the equilibrium itself is still reported).
    """
    q = _vec(q_a, 3, "q_a", "m")
    f = _vec(external_torque, 2, "external_torque", "Nm")
    lim = params.limits if limits is None else limits
    law: SpringLaw = params.spring.law
    state = None
    if x0 is not None:
        beta, gamma = _pose(x0)
        state = _forward_state(params, law, q, f, beta, gamma)
    if state is None:
        beta, gamma = _uniform_start(params, q)
        state = _forward_state(params, law, q, f, beta, gamma)
    if state is None:
        beta, gamma = 0.0, 0.0
        state = _forward_state(params, law, q, f, beta, gamma)
    if state is None:
        flat = [math.nan, math.nan, f[0], f[1], *q] + [math.nan] * 25
        return ForwardResult(flat, success=False, status="infeasible_actuator_lengths",
                             reason="no start pose keeps every spring deflection inside its chamber range for "
                                    "these actuator lengths", spring_energy=math.nan, iterations=0,
                             residual=math.inf, residuals={}, violations=())
    it = 0
    converged = False
    pi, rb, rg, k11, k12, k22 = state
    res = math.hypot(rb, rg)
    for it in range(1, max_iter + 1):
        if res < tol:
            converged = True
            break
        (lo, hi), _ = eig_sym2(k11, k12, k22)
        if lo <= 1e-9 * max(abs(hi), 1e-12):  # not convex here: shift to a descent direction
            shift = -lo + 1e-3 * max(abs(hi), 1.0)
            k11 += shift
            k22 += shift
        det = k11 * k22 - k12 * k12
        db = (k22 * rb - k12 * rg) / det
        dg = (k11 * rg - k12 * rb) / det
        slope = -(rb * db + rg * dg)  # grad Pi . delta (grad Pi = -R)
        alpha = 1.0
        trial = None
        for _ in range(60):
            nb, ng = beta + alpha * db, gamma + alpha * dg
            trial = _forward_state(params, law, q, f, nb, ng)
            # Armijo on Pi; once the predicted decrease is below Pi's rounding level only the
            # Newton step itself is meaningful (quadratic convergence near the minimum)
            if trial is not None and (trial[0] <= pi + 1e-4 * alpha * slope
                                      or -slope < 1e-12 * max(1.0, abs(pi))):
                break
            trial = None
            alpha *= 0.5
        if trial is None:
            break
        step = alpha * math.hypot(db, dg)
        beta, gamma = nb, ng
        pi, rb, rg, k11, k12, k22 = trial
        res = math.hypot(rb, rg)
        if abs(beta) > 1.5 or abs(gamma) > 1.5:
            break
        if step < 1e-15:
            converged = res < max(tol, EQUILIBRIUM_TOL)
            break
    else:
        converged = res < tol
    lengths, jac, hess = leg_geometry_scalar(params, beta, gamma)
    q_f = [l_i - qa for l_i, qa in zip(lengths, q)]
    taus, ks = [], []
    for qf in q_f:
        fq, r = law.force_and_rate(qf)
        taus.append(fq)
        ks.append(-r)
    (a11, a12, a22), (p11, p12, p22) = stiffness_parts_scalar(law, jac, hess, taus, ks)
    k11, k12, k22 = a11 + p11, a12 + p12, a22 + p22
    (e_lo, e_hi), (v_lo, v_hi) = eig_sym2(k11, k12, k22)
    pressures = [p for x in q_f for p in law.pressures(x)]
    stroke = (float(lim.max_spring_stroke),) * 3
    violations = list(_limit_check(lim, q, q_f, taus, pressures, stroke))
    bad_pose = _pose_violation(lim, beta, gamma)
    if bad_pose:
        violations.append(bad_pose)
    if not converged:
        status, reason = "no_convergence", f"equilibrium residual {res:.3g} Nm after {it} iterations"
    elif violations:
        status, reason = "limits_exceeded", "; ".join(violations)
    else:
        status, reason = "ok", ""
    flat = [beta, gamma, f[0], f[1], *q, *q_f, *taus, *lengths, k11, k12, k12, k22, e_lo, e_hi,
            v_lo[0], v_hi[0], v_lo[1], v_hi[1], *pressures]
    return ForwardResult(
        flat, success=status == "ok", status=status, reason=reason,
        spring_energy=law.energy(q_f[0]) + law.energy(q_f[1]) + law.energy(q_f[2]), iterations=it, residual=res,
        residuals={"equilibrium": res, "kinematic": 0.0}, violations=tuple(violations))


def solve_forward_full(params: VSMParams, q_a, q_f, x0=None, *, tol: float = 1e-9) -> ForwardFullResult:
    """Pose x and load f from actuator coordinates and spring deflections (Alg. 3): x from the
    rigid forward kinematics of l = q_a + q_f (least squares over the 3 legs), f = J†ᵀ F(q_f).
    Fails with 'inconsistent_lengths' if no pose reproduces all three lengths within tol [m]."""
    qa = _vec(q_a, 3, "q_a", "m")
    qf = _vec(q_f, 3, "q_f", "m")
    law: SpringLaw = params.spring.law
    for i in range(3):
        if not -law.d_a < qf[i] < law.d_b:
            raise ValueError(f"q_f[{i}]: {qf[i]:.6g} m outside the chamber range")
    taus = [law.force(x) for x in qf]
    try:
        pose, rms, it = forward_kinematics(params, [a + b for a, b in zip(qa, qf)], x0=x0)
    except ValueError as exc:
        flat = [math.nan] * 4 + [*qa, *qf, *taus]
        return ForwardFullResult(flat, success=False, status="no_convergence", reason=str(exc), iterations=0,
                                 residual=math.inf, residuals={})
    _, jac, _ = leg_geometry_scalar(params, pose[0], pose[1], second_order=False)
    torque = np.array(jac).T @ np.array(taus)
    ok = rms < tol
    flat = [*pose.tolist(), *torque.tolist(), *qa, *qf, *taus]
    return ForwardFullResult(
        flat, success=ok, status="ok" if ok else "inconsistent_lengths",
        reason="" if ok else f"no pose reproduces the leg lengths q_a + q_f (rms mismatch {rms:.3g} m)",
        iterations=it, residual=rms, residuals={"kinematic": rms})


# --------------------------------------------------------------------------------------------
# the thesis's way (Alg. 2, 4, 5): scipy least_squares over all unknowns with numeric Jacobians.
# Reference implementations for comparisons and the benchmark only; not used by the solvers above.
# --------------------------------------------------------------------------------------------
def thesis_inverse_stiffness(params: VSMParams, pose, pitch_stiffness: float, roll_stiffness: float, x0=None):
    """Alg. 5: unknowns (q_a, q_f) (6), residuals l - q_a - q_f (3), K_bb - k_bb, K_gg - k_gg and
    the balancing equation q_a1 - q_a2; least_squares with 2-point numeric Jacobians and bounds
    |q_f| < d0. External load is ignored (as in the thesis). Returns the scipy OptimizeResult."""
    from scipy.optimize import least_squares

    from .stiffness import stiffness_matrix

    beta, gamma = _pose(pose)
    lengths = np.array(leg_geometry_scalar(params, beta, gamma, second_order=False)[0])
    d0 = params.spring.d0 * (1.0 - 1e-6)

    def residual(z):
        qa, qf = z[:3], z[3:]
        try:
            k = stiffness_matrix(params, (beta, gamma), qa)
        except ValueError:
            k = np.full((2, 2), 1e9)
        return np.concatenate([lengths - qa - qf, [k[0, 0] - pitch_stiffness, k[1, 1] - roll_stiffness,
                                                   qa[0] - qa[1]]])

    if x0 is None:
        qf0 = np.full(3, 0.1 * d0)  # q_f = 0 is a stationary point of K: start off it
        x0 = np.concatenate([lengths - qf0, qf0])
    lo = np.concatenate([np.zeros(3), np.full(3, -d0)])
    hi = np.concatenate([np.full(3, np.inf), np.full(3, d0)])
    return least_squares(residual, x0, bounds=(lo, hi), jac="2-point")


def thesis_inverse(params: VSMParams, pose, external_torque, x0=None):
    """Alg. 4: unknowns (q_a, q_f), residuals l - q_a - q_f (3), J†ᵀτ - f (2), q_a1 - q_a2;
    least_squares with numeric Jacobians and bounds |q_f| < d0. Returns the scipy OptimizeResult."""
    from scipy.optimize import least_squares

    beta, gamma = _pose(pose)
    f = np.array(_vec(external_torque, 2, "external_torque", "Nm"))
    lengths, jac, _ = leg_geometry_scalar(params, beta, gamma, second_order=False)
    lengths = np.array(lengths)
    jac = np.array(jac)
    sp = params.spring
    d0 = sp.d0 * (1.0 - 1e-6)
    k = sp.kappa

    def residual(z):
        qa, qf = z[:3], z[3:]
        tau = sp.c_a * (sp.d_a + qf) ** -k - sp.c_b * (sp.d_b - qf) ** -k
        return np.concatenate([lengths - qa - qf, jac.T @ tau - f, [qa[0] - qa[1]]])

    if x0 is None:
        x0 = np.concatenate([lengths, np.zeros(3)])
    lo = np.concatenate([np.zeros(3), np.full(3, -d0)])
    hi = np.concatenate([np.full(3, np.inf), np.full(3, d0)])
    return least_squares(residual, x0, bounds=(lo, hi), jac="2-point")


def thesis_forward(params: VSMParams, q_a, external_torque=(0.0, 0.0), x0=None):
    """Alg. 2: unknowns (beta, gamma, q_f) (5), residuals l - q_a - q_f (3) and J†ᵀτ - f (2);
    least_squares with numeric Jacobians and bounds |q_f| < d0. Returns the scipy OptimizeResult."""
    from scipy.optimize import least_squares

    qa = np.array(_vec(q_a, 3, "q_a", "m"))
    f = np.array(_vec(external_torque, 2, "external_torque", "Nm"))
    sp = params.spring
    d0 = sp.d0 * (1.0 - 1e-6)
    k = sp.kappa

    def residual(z):
        lengths, jac, _ = leg_geometry_scalar(params, z[0], z[1], second_order=False)
        qf = z[2:]
        tau = sp.c_a * (sp.d_a + qf) ** -k - sp.c_b * (sp.d_b - qf) ** -k
        return np.concatenate([np.array(lengths) - qa - qf, np.array(jac).T @ tau - f])

    if x0 is None:
        x0 = np.zeros(5)
    lo = np.concatenate([[-1.5, -1.5], np.full(3, -d0)])
    hi = np.concatenate([[1.5, 1.5], np.full(3, d0)])
    return least_squares(residual, x0, bounds=(lo, hi), jac="2-point")
