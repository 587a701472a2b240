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
                      s is chosen for the objective by safeguarded 1-D Newton-type steps on K_vv(s)
                      with its analytic first and second derivatives (quadratic-model steps, brackets):
        'pitch_stiffness'  K_beta_beta = pitch_stiffness   [Nm/rad]
        'roll_stiffness'   K_gamma_gamma = roll_stiffness  [Nm/rad]
        'weighted_fit'     min w_b (K_bb - t_b)² + w_g (K_gg - t_g)² (default w = 1/t²: relative errors);
                           one preload cannot in general meet both targets, so the fit succeeds when
                           each weighted target lies within its own reachable range (min..max of its
                           K_vv over the admissible preloads); a target outside it gives
                           'stiffness_target_unreachable' with the ranges and the best fit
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
Tolerances: equilibrium residual |J†ᵀτ(q_f) - f| < 1e-6 Nm for success (typically 1e-13), spring
law residual < 1e-6 N (typically 1e-12), kinematic residual |l - q_a - q_f| < 1e-12 m; stiffness
targets are solved to 1e-9 relative (typically 1e-13) and success requires 1e-6 relative.

Speed (the inverse solve runs in a control loop): everything is plain floats (numpy object
creation dominates 3-element work); the per-pose geometry is computed once per solve; each
evaluation of K_vv(s) is one Newton pass per leg from a Taylor predictor or the spring law's
table; a stiffness target typically needs 3 evaluations (the reference preload, two model steps)
and a last step taken without evaluating, verified by the final configuration; result arrays are
created on first access.
"""
from __future__ import annotations

import math
import struct
from math import asinh

import numpy as np

from .kinematics import _pose, forward_kinematics, leg_geometry_scalar
from .params import Limits, VSMParams
from .stiffness import eig_sym2, stiffness_from_deflections_scalar
from .spring import SpringLaw

OBJECTIVES = ("pitch_stiffness", "roll_stiffness", "weighted_fit", "min_energy", "min_force", "preload")

EQUILIBRIUM_TOL = 1e-6      # [Nm] success threshold on |J†ᵀτ - f|
SPRING_TOL = 1e-6           # [N] success threshold on |F(q_f) - τ|
TARGET_RTOL = 1e-9          # relative tolerance on stiffness targets
LIMIT_SLACK = 1e-9          # relative slack when re-checking limits on the final solution
_PROBE_TOWARD_MIN = 0.5   # reachability probe: this far from the model's root towards its minimum
_FORCE_RTOL = 1e-14         # final spring solve: |F(q_f) - τ| below this fraction of the chamber forces (~50 ulp)
_NAN3 = (math.nan, math.nan, math.nan)


# --------------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------------
class _LazyArray:
    """Read-only numpy array field of a result, created from the result's flat data on first
    access and then cached in the instance (numpy object creation dominates the cost of tiny
    results, and most callers read one or two fields)."""

    __slots__ = ("name", "start", "stop", "shape", "pack")

    def __init__(self, name: str, start: int, shape: tuple):
        self.name = name
        self.start = start
        self.shape = shape
        size = int(np.prod(shape))
        self.stop = start + size
        self.pack = struct.Struct(f"={size}d").pack

    def __get__(self, obj, owner=None):
        if obj is None:
            return self
        # packed doubles: the fastest way from floats to an array; read-only (a bytes buffer)
        arr = np.frombuffer(self.pack(*obj.__dict__["_flat"][self.start:self.stop]), dtype=float)
        if len(self.shape) > 1:
            arr = arr.reshape(self.shape)
        obj.__dict__[self.name] = arr
        return arr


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
        for name in self._DERIVED:
            out[name] = getattr(self, name).tolist()
        return out

    _DERIVED: tuple = ()  # array fields computed from others on first access (see _Derived)


class _Derived:
    """Array field computed from other fields on first access, then cached in the instance (a
    non-data descriptor: the instance's cached value takes precedence)."""

    __slots__ = ("fn",)

    def __init__(self, fn):
        self.fn = fn

    def __get__(self, obj, owner=None):
        return self if obj is None else self.fn(obj)


def _eigenvectors(result) -> np.ndarray:
    """stiffness_eigenvectors (2,2) (columns, ascending eigenvalues) from stiffness_matrix: computed
    on first access (most callers never read them)."""
    k = result.stiffness_matrix
    if not np.all(np.isfinite(k)):
        vec = np.full((2, 2), math.nan)
    else:
        _, (v_lo, v_hi) = eig_sym2(float(k[0, 0]), float(k[0, 1]), float(k[1, 1]))
        vec = np.array([[v_lo[0], v_hi[0]], [v_lo[1], v_hi[1]]])
    vec.setflags(write=False)
    result.__dict__["stiffness_eigenvectors"] = vec
    return vec


def _achieved(result) -> dict:
    """InverseResult.achieved, computed on first access: pitch_stiffness K_bb, roll_stiffness K_gg
    [Nm/rad], preload [N], spring_energy [J], max_leg_force max |τ_i| [N]."""
    k = result.stiffness_matrix
    out = {"pitch_stiffness": float(k[0, 0]), "roll_stiffness": float(k[1, 1]), "preload": result.preload,
           "spring_energy": result.spring_energy, "max_leg_force": float(np.max(np.abs(result.leg_forces)))}
    result.__dict__["achieved"] = out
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
    kinematic [m], target); violations (text per violated limit); configuration_valid.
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
               ("stiffness_passive", (2, 2)), ("stiffness_eigenvalues", (2,)), ("chamber_pressures", (3, 2)))
    _DERIVED = ("stiffness_eigenvectors",)
    stiffness_eigenvectors = _Derived(_eigenvectors)
    achieved = _Derived(_achieved)

    @property
    def configuration_valid(self) -> bool:
        """True when the returned configuration holds the pose and load (residuals below the
        success tolerances), respects every limit and is stable, even if a stiffness target was
        not met (status 'stiffness_target_unreachable': the nearest admissible / best-fit
        configuration). Commanding still requires ``success``; offline studies may use this."""
        if self.status not in ("ok", "stiffness_target_unreachable") or self.violations:
            return False
        res = self.residuals
        return (res.get("equilibrium", math.inf) < EQUILIBRIUM_TOL and res.get("spring", math.inf) < SPRING_TOL
                and bool(self.stiffness_eigenvalues[0] > 0.0))

    def __init__(self, flat, success, status, reason, objective, preload, preload_range, spring_energy, targets,
                 iterations, residuals, violations, reachable=None, range_source=None, achieved=None):
        # positional and straight into the instance dict: keyword packing would cost more than
        # the rest of the result (this is the solver's hot path)
        d = self.__dict__
        d["_flat"] = flat
        d["success"] = success
        d["status"] = status
        d["reason"] = reason
        d["objective"] = objective
        d["preload"] = preload
        d["preload_range"] = preload_range
        d["spring_energy"] = spring_energy
        d["targets"] = targets
        d["iterations"] = iterations
        d["residuals"] = residuals
        d["violations"] = violations
        d["_reachable"] = reachable
        d["_range_source"] = range_source
        if achieved is not None:
            d["achieved"] = achieved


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
_PREDICT_GAP = 0.02   # the Taylor predictor is used for moves below this fraction of the chamber gap
_PREDICT_GAP2 = _PREDICT_GAP ** 2
_LEG_TOL = 1e-6       # per-leg Newton acceptance |step| <= this fraction of the gap: error ~1e-12 of the gap
_LEG_TOL2 = _LEG_TOL ** 2


class _Preload:
    """Pose and load fixed: everything as a function of the internal preload s [N].

    Leg forces tau_i(s) = tp_i + s n_i, deflections q_i(s) = F^-1(tau_i) (inverse spring law),
    spring stiffness k_i = -F'(q_i) and the second/third derivatives of F needed for dK/ds, d2K/ds2.
    Each evaluation starts the per-leg Newton iteration from the second-order Taylor predictor
    q + q' ds + q'' ds²/2 (q' = -n/k, q'' = n² F''/k³) of the previous evaluation for small moves,
    else from the spring law's table estimate; one Newton pass usually converges (|step| <= tol of
    the gap to the nearer chamber end, so the remaining error is ~tol² of the gap). The per-pose
    geometry (j², H entries, n²) is computed once here and reused by every evaluation.
    """

    __slots__ = ("law", "lengths", "jac", "hess", "n", "tp", "q", "k", "f2", "f3", "tau", "s_prev", "evals",
                 "hist", "which", "_entry", "_consts", "_table", "_s_full")

    def __init__(self, law: SpringLaw, lengths, jac, hess, n, tp, which: int = 0):
        self.law = law
        self.lengths = lengths
        self.jac = jac
        self.hess = hess
        self.n = n
        self.tp = tp
        self.evals = 0
        self.q = [0.0, 0.0, 0.0]
        self.k = [0.0, 0.0, 0.0]
        self.f2 = [0.0, 0.0, 0.0]
        self.f3 = self.tau = None  # stored by eval() only (created there)
        self._consts = law.solver_constants
        self._table = law.estimate_table
        self.hist = None  # kvv records its evaluations here when set to a list
        self.s_prev = None  # first evaluation: table start
        self._s_full = None  # preload of the last eval() (tau and F3 are stored by eval() only)
        self.select(which)

    def select(self, which: int) -> None:
        """Choose the entry of K that kvv() evaluates: 0 = pitch K_beta_beta, 2 = roll K_gamma_gamma
        (builds kvv's per-leg constants (tp_i, n_i, j_i² n_i², j_i², H_i,vv))."""
        col = 0 if which == 0 else 1
        self.which = which
        (t0, t1, t2), (n0, n1, n2), (j0, j1, j2), (h0, h1, h2) = self.tp, self.n, self.jac, self.hess
        j0, j1, j2 = j0[col] * j0[col], j1[col] * j1[col], j2[col] * j2[col]
        self._entry = ((t0, n0, j0 * n0 * n0, j0, h0[which]), (t1, n1, j1 * n1 * n1, j1, h1[which]),
                       (t2, n2, j2 * n2 * n2, j2, h2[which]))

    def eval(self, s: float):
        """(q, tau, k, F2, F3) per leg at preload s; k = -dF/dq [N/m], F2, F3 = d2F/dq2, d3F/dq3
        (the leg solve of kvv, see there, storing every quantity; for the other objectives)."""
        self.evals += 1
        if s == self._s_full and s == self.s_prev:
            return self.q, self.tau, self.k, self.f2, self.f3
        kap, mkap, da, db, ca, cb, c2, mc3 = self._consts
        law = self.law
        tol2 = _LEG_TOL2
        prev = self.s_prev
        if self.tau is None:
            self.f3, self.tau = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
        qs, ks, f2s, f3s, taus, n, tp = self.q, self.k, self.f2, self.f3, self.tau, self.n, self.tp
        for i in (0, 1, 2):
            ni = n[i]
            tau = tp[i] + s * ni
            x = None
            if prev is not None:
                x = qs[i]
                kp = ks[i]
                dq = (s - prev) * ni / kp
                g = da + x if da + x < db - x else db - x
                if dq * dq < _PREDICT_GAP2 * g * g:
                    x -= dq - 0.5 * dq * dq * f2s[i] / kp
                else:
                    x = None
            if x is None:
                x = law.deflection_estimate(tau)
            for _ in range(8):
                a = da + x
                b = db - x
                ia = 1.0 / a
                ib = 1.0 / b
                fa = ca * a ** mkap * ia
                fb = cb * b ** mkap * ib
                kk = kap * (fa + fb)
                step = (fa * a - fb * b - tau) / kk
                x += step
                if step * step <= tol2 * a * b:
                    break
                if not -da < x < db:
                    x, step, ia, ib, fa, fb, kk = self._safe_leg(tau)
                    break
            else:
                x, step, ia, ib, fa, fb, kk = self._safe_leg(tau)
            fa *= ia
            fb *= ib
            f2 = c2 * (fa - fb)
            f3 = mc3 * (fa * ia + fb * ib)
            qs[i] = x + 0.5 * f2 * step * step / kk  # Halley term, as in kvv
            ks[i] = kk - f2 * step
            f2s[i] = f2 + f3 * step
            f3s[i] = f3
            taus[i] = tau
        self.s_prev = self._s_full = s
        return qs, taus, ks, f2s, f3s

    def kvv(self, s: float):
        """(K_vv, dK_vv/ds, d2K_vv/ds2) at preload s for the entry chosen by ``self.which``
        (0: pitch K_beta_beta, 2: roll K_gamma_gamma); q, k, F2 are updated as in eval(), and
        (s, K_vv, d1, d2) is appended to ``self.hist`` when that is a list.
        Fused copy of eval() + the K accumulation with SpringLaw.deflection_estimate inlined: this
        is the inverse solver's inner loop, so it is written for the interpreter (locals, one pass
        per leg, no range checks on the good path: the starts lie inside the chamber range, and a
        step that leaves it goes to the fallback)."""
        self.evals += 1
        kap, mkap, da, db, ca, cb, c2, mc3 = self._consts
        tab, tab_scale, tab_u0, tab_du, tab_last = self._table
        tol2 = _LEG_TOL2
        prev = self.s_prev
        qs, ks, f2s = self.q, self.k, self.f2
        val = d1 = d2 = 0.0
        i = 0
        for tpi, ni, jn2, j2, h in self._entry:
            tau = tpi + s * ni
            x = None
            if prev is not None:
                x = qs[i]
                kp = ks[i]
                dq = (s - prev) * ni / kp
                g = da + x if da + x < db - x else db - x  # gap to the nearer chamber end
                if dq * dq < _PREDICT_GAP2 * g * g:  # small move: the predictor stays inside
                    x -= dq - 0.5 * dq * dq * f2s[i] / kp
                else:
                    x = None
            if x is None:  # the spring law's table (SpringLaw.deflection_estimate)
                pos = (asinh(tau * tab_scale) - tab_u0) * tab_du
                if 0.0 <= pos < tab_last:
                    j = int(pos)
                    t = pos - j
                    e0, e1, e2, e3 = tab[j]
                    x = e0 + t * (e1 + t * (e2 + t * e3))
                else:
                    x = self.law.deflection_safe(tau)
            for _ in range(8):
                a = da + x
                b = db - x
                ia = 1.0 / a
                ib = 1.0 / b
                fa = ca * a ** mkap * ia
                fb = cb * b ** mkap * ib
                kk = kap * (fa + fb)
                step = (fa * a - fb * b - tau) / kk
                x += step
                if step * step <= tol2 * a * b:
                    break
                if not -da < x < db:
                    x, step, ia, ib, fa, fb, kk = self._safe_leg(tau)
                    break
            else:
                x, step, ia, ib, fa, fb, kk = self._safe_leg(tau)
            fa *= ia
            fb *= ib
            f2 = c2 * (fa - fb)
            f3 = mc3 * (fa * ia + fb * ib)
            # derivatives were taken before the last step: first-order update; the deflection
            # gets the second-order (Halley) term, so it is at rounding level for _finish_inverse
            k = kk - f2 * step
            qs[i] = x + 0.5 * f2 * step * step / kk
            f2 += f3 * step
            ks[i] = k
            f2s[i] = f2
            val += j2 * k - tau * h
            d1 += ni * (j2 * f2 / k - h)
            d2 -= jn2 * (f3 * k + f2 * f2) / (k * k * k)
            i += 1
        self.s_prev = s
        self._s_full = None
        if self.hist is not None:
            self.hist.append((s, val, d1, d2))
        return val, d1, d2

    def _safe_leg(self, tau: float):
        """(q, 0, 1/a, 1/b, F_a/a, F_b/b, k) at the monotone inverse spring law q = F^-1(tau)
        (fallback of kvv's Newton pass; a, b the chamber lengths, F_a, F_b the chamber forces)."""
        kap, mkap, da, db, ca, cb = self._consts[:6]
        x = self.law.deflection_safe(tau)
        ia = 1.0 / (da + x)
        ib = 1.0 / (db - x)
        fa = ca * ia ** kap * ia
        fb = cb * ib ** kap * ib
        return x, 0.0, ia, ib, fa, fb, kap * (fa + fb)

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


def _model_step(g: float, d1: float, d2: float):
    """Step to the root of the local quadratic model g + d1 δ + d2 δ²/2 that lies in the Newton
    direction (the root nearest 0, written without cancellation); the Newton step -g/d1 when the
    model has no real root; None when d1 = 0."""
    if d1 == 0.0:
        return None
    disc = d1 * d1 - 2.0 * d2 * g
    if disc <= 0.0:
        return -g / d1
    return -2.0 * g / (d1 + math.copysign(math.sqrt(disc), d1))


def _final_step(x: float, g: float, d1: float, d2: float, tol: float, lo: float, hi: float, other=None):
    """The point of a last step from x (residual g = value - target, derivatives d1, d2) if it
    lands in [lo, hi] (any order) and its predicted residual is small, else None. The caller
    does not evaluate there: the final configuration is computed and verified by _finish_inverse.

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


def _rtsafe(fun, target: float, lo: float, hi: float, x: float, val: float, d1: float, tol_f: float,
            max_iter: int = 60, d2: float = math.inf, other=None):
    """Root of fun(x)[0] = target between lo (value < target) and hi (value > target), in any
    order: quadratic-model (then Newton) steps safeguarded by bisection, starting at x with known
    (val, d1, d2); other = (s, d2) of an earlier evaluation (see _final_step). fun returns
    (value, d1, d2). Returns (x, value, iterations); value is nan when the last step was taken
    without evaluation (see _final_step)."""
    for it in range(1, max_iter + 1):
        g = val - target
        if abs(g) <= tol_f:
            return x, val, it
        if g < 0.0:
            lo = x
        else:
            hi = x
        xf = _final_step(x, g, d1, d2, tol_f, lo, hi, other)
        if xf is not None:
            return xf, math.nan, it
        a, b = (lo, hi) if lo < hi else (hi, lo)
        step = _model_step(g, d1, d2) if d2 != math.inf else None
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
        prob.select(which)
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
    flat = [beta, gamma, f[0], f[1], *_NAN3, *_NAN3, *_NAN3, *lengths, *n]
    flat += [nan] * (InverseResult._FLAT_SIZE - len(flat))
    return InverseResult(flat, False, status, reason, objective, nan, tuple(preload_range), nan, dict(targets or {}),
                         iterations, {}, (), reachable=dict(reachable or {}), achieved={})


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
    'no_convergence'. On 'stiffness_target_unreachable' the nearest admissible configuration
    (weighted_fit: the best fit; a target counts as unreachable when it lies outside its own
    reachable range, see the module docstring) is returned with the reachable ranges in
    ``reason`` and ``reachable_range`` (success False, configuration_valid True): callers must
    check ``success`` before commanding it.
    """
    beta, gamma = _pose(pose)
    f = _vec(external_torque, 2, "external_torque", "Nm")
    objective = _infer_objective(objective, pitch_stiffness, roll_stiffness, preload)
    t_pitch = None if pitch_stiffness is None else _finite_or_none(pitch_stiffness, "pitch_stiffness", True)
    t_roll = None if roll_stiffness is None else _finite_or_none(roll_stiffness, "roll_stiffness", True)
    s_given = None if preload is None else _finite_or_none(preload, "preload")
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
    if spring_stroke_limits is None:
        stroke = float(lim.max_spring_stroke)
        stroke = (stroke, stroke, stroke)
    else:
        stroke = _stroke_limits(params, lim, spring_stroke_limits)
    (b0, b1), (g0, g1) = lim.pitch_range, lim.roll_range
    if not (b0 <= beta <= b1 and g0 <= gamma <= g1):
        return _fail_inverse(objective, beta, gamma, f, "pose_outside_workspace", _pose_violation(lim, beta, gamma),
                             targets=targets)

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
    tp = (jb0 * y0 + jg0 * y1, jb1 * y0 + jg1 * y1, jb2 * y0 + jg2 * y1)

    # admissible preload interval from every per-leg limit (exact)
    table = _limit_table(law, lim, stroke)
    bounds = _preload_interval(table, lengths, n, tp)
    if bounds[0] is None:
        return _fail_inverse(objective, beta, gamma, f, "infeasible_limits", bounds[1], targets=targets,
                             lengths=lengths, n=n, preload_range=bounds[2])
    s_lo, s_hi = bounds

    s_ref_c = min(max(s_ref, s_lo), s_hi)
    fit_unreachable = None
    prob = _Preload(law, lengths, jac, hess, n, tp, 2 if objective == "roll_stiffness" else 0)
    reachable: dict = {}
    status, reason = "ok", ""

    if objective in ("pitch_stiffness", "roll_stiffness"):
        t = t_pitch if prob.which == 0 else t_roll
        s, ok, rng = _solve_stiffness_target(prob, t, s_lo, s_hi, s_ref_c, False)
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
        # each weighted target must lie in its own reachable range (see _fit_targets_unreachable)
        unmet = _fit_targets_unreachable(prob, ((t_pitch, w0), (t_roll, w1)), s, s_lo, s_hi)
        if unmet:
            src = (law, lengths, jac, hess, n, tp, s_lo, s_hi)
            for name, which in (("pitch_stiffness", 0), ("roll_stiffness", 2)):
                reachable[name] = _range_of(src, which)
            # reported only if the best fit is otherwise a valid configuration (checked by the finish)
            fit_unreachable = "; ".join(
                f"{name.replace('_', ' ')} target {targets[name]:.6g} Nm/rad is outside its reachable range "
                f"[{reachable[name][0]:.6g}, {reachable[name][1]:.6g}] Nm/rad" for name in unmet)
            fit_unreachable += " at this pose and load; best weighted fit returned"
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
    return _finish_inverse(table, stroke, objective, beta, gamma, f, prob, s, (s_lo, s_hi), targets,
                           reachable, status, reason, iterations, report_range, fit_unreachable)


def _fit_targets_unreachable(prob: _Preload, targets, s: float, s_lo: float, s_hi: float) -> list:
    """Names of the weighted-fit targets that lie outside their own reachable range.

    Rule: with pose and load fixed one preload s remains, so the pitch and roll targets can in
    general not both be met; the weighted fit is then a compromise and succeeds. A target counts
    as reachable when it lies within the range of its own stiffness over the admissible preloads,
    min K_vv <= t_v <= max K_vv on [s_lo, s_hi] (1e-6 relative tolerance, as the single-target
    objectives); targets with weight 0 are not checked. targets: ((t_pitch, w_pitch), (t_roll, w_roll)).
    Cheap: an axis the fit meets within the tolerance is reachable without further work; the others
    are decided from the fit preload by convexity (_target_reachable), typically 0-2 evaluations.
    """
    out = []
    at_fit = prob.both_entries(s)  # (K, dK/ds, d2K/ds2) of pitch and roll at the fit
    for (t, w), which, name, here in zip(targets, (0, 2), ("pitch_stiffness", "roll_stiffness"), at_fit):
        tol = 1e3 * TARGET_RTOL * max(1.0, t)
        if w > 0.0 and abs(here[0] - t) > tol and not _target_reachable(prob, which, t, s, s_lo, s_hi, tol, here):
            out.append(name)
    return out


def _target_reachable(prob: _Preload, which: int, t: float, s: float, s_lo: float, s_hi: float,
                      tol: float, here, max_iter: int = 60) -> bool:
    """Whether K_vv (which: 0 pitch, 2 roll) reaches t within tol somewhere on [s_lo, s_hi],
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
    prob.select(which)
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
        step = _model_step(v - t, d1, d2)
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


def _range_of(src, which: int) -> tuple[float, float]:
    """(min, max) of K_vv (which = 0: pitch, 2: roll) over the admissible preloads (lazy range)."""
    law, lengths, jac, hess, n, tp, s_lo, s_hi = src
    prob = _Preload(law, lengths, jac, hess, n, tp, which)
    fun = prob.kvv
    hist = []

    def f(s):
        r = fun(s)
        hist.append((s, r[0], r[1], r[2]))
        return r

    lo_v, hi_v = f(s_lo), f(s_hi)
    _, k_min = _convex_min(f, hist, s_lo, s_hi, lo_v, hi_v, TARGET_RTOL * max(1.0, lo_v[0], hi_v[0]))
    return (min(k_min, lo_v[0], hi_v[0]), max(lo_v[0], hi_v[0]))


class _LimitTable:
    """Everything the inverse solver needs from the limits, as plain floats, computed once per
    (spring law, limits, spring stroke limits) and cached (_limit_table):

    legs: per leg (q_lo, why, tau_hi, why, q_hi, why, tau_lo, why): the deflection bounds [m] from
        the chamber pressure and spring stroke limits and the force bounds [N] from those (F is
        decreasing: tau_hi = F(q_lo), tau_lo = F(q_hi)) and the leg force limit; bounds: the same
        without the reasons;
    amin, amax: actuator range [m] per leg (the pose-dependent bound on q_f = l - q_a);
    check, force_max, chamber_force_max: the bounds of the final re-check widened by LIMIT_SLACK:
        per leg (q_a min, q_a max, |q_f| max) [m], |τ| max [N], chamber force A p max [N].
    """

    __slots__ = ("law", "lim", "stroke", "legs", "bounds", "amin", "amax", "check", "force_max",
                 "chamber_force_max")

    def __init__(self, law: SpringLaw, lim: Limits, stroke: tuple):
        self.law = law
        self.lim = lim
        self.stroke = stroke
        p_max = float(lim.max_chamber_pressure)
        fmax = float(lim.max_leg_force)
        q_plo, q_phi = law.deflection_for_pressure(p_max)
        legs = []
        for st in stroke:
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
        self.chamber_force_max = p_max * hi_s * law.area


_LIMIT_TABLES: dict = {}


def _limit_table(law: SpringLaw, lim: Limits, stroke: tuple) -> _LimitTable:
    """The cached _LimitTable (identity of law and limits checked: ids may be reused)."""
    key = id(lim)
    table = _LIMIT_TABLES.get(key)
    if table is not None and table.law is law and table.lim is lim and table.stroke == stroke:
        return table
    key = (key, id(law), stroke)  # other stroke limits with the same limits: second level
    table = _LIMIT_TABLES.get(key)
    if table is None or table.law is not law or table.lim is not lim:
        if len(_LIMIT_TABLES) > 64:
            _LIMIT_TABLES.clear()
        table = _LimitTable(law, lim, stroke)
        _LIMIT_TABLES[key] = table
        first = _LIMIT_TABLES.get(id(lim))
        if first is None or first.lim is not lim:
            _LIMIT_TABLES[id(lim)] = table
    return table


def _preload_interval(table: _LimitTable, lengths, n, tp) -> tuple:
    """Admissible preload interval (s_lo, s_hi) [N] at this pose and load: every per-leg limit
    (actuator range, spring stroke, chamber pressure, leg force) bounds the leg force
    tau_i = tp_i + s n_i, hence s (exact). On infeasibility (None, reason, (s_lo, s_hi)).
    Fast path for the common case (no actuator bound tighter than the spring's, no leg outside
    the kernel); everything else, and the reasons, in _preload_interval_explained."""
    amin, amax = table.amin, table.amax
    s_lo, s_hi = -math.inf, math.inf
    i = 0
    for q_lo, t_hi, q_hi, t_lo in table.bounds:
        ni = n[i]
        if lengths[i] - amax[i] > q_lo or lengths[i] - amin[i] < q_hi or -1e-12 < ni < 1e-12:
            return _preload_interval_explained(table, lengths, n, tp)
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
        return _preload_interval_explained(table, lengths, n, tp)
    return s_lo, s_hi


def _preload_interval_explained(table: _LimitTable, lengths, n, tp) -> tuple:
    """_preload_interval with every case and the binding limit named (see there)."""
    law = table.law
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


def _solve_stiffness_target(prob: _Preload, t: float, s_lo: float, s_hi: float, s0: float, report_range: bool):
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
                s, _, _ = _rtsafe(fun, t, s_hi if side > 0 else s_lo, s, s_hi if side > 0 else s_lo, kb, db_, tol,
                                  d2=ddb, other=(s, dd))
                ok = True
                break
            k_new, dk_new, d2_new = fun(s_new)
            if abs(k_new - t) <= tol:
                s, ok = s_new, True
                break
            if k_new < t:  # crossed (rounding or weak non-convexity): bracketed finish
                s, _, _ = _rtsafe(fun, t, s_new, s, s_new, k_new, dk_new, tol, d2=d2_new, other=(s, dd))
                ok = True
                break
            if dk_new * dk < 0.0:  # passed the minimum while still above t
                s = s_new
                break
            xf = _final_step(s_new, k_new - t, dk_new, d2_new, tol, s_new, s_lo if dk_new > 0.0 else s_hi, (s, dd))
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
                    s, _, _ = _rtsafe(fun, t, s_in, x, x, kx, gx1, tol, d2=gx2, other=(s_in, g2))
                    ok = True
                    break
                xf = _final_step(x, kx - t, gx1, gx2, tol, x, s_end, (s_in, g2))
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


def _finish_inverse(table: _LimitTable, stroke, objective, beta, gamma, f, prob: _Preload, s, s_range, targets,
                    reachable, status, reason, iterations, report_range=True,
                    fit_unreachable: str | None = None) -> InverseResult:
    """The configuration at preload s, computed exactly and verified: deflections solved to rounding
    level (Taylor predictor from the last evaluation, Newton), forces, pressures, energy and K from
    them; residuals, every limit, stability and the stiffness target checked. fit_unreachable:
    the weighted fit's unreachable-target reason, reported when the configuration passes the checks
    (a limit violation, non-convergence or instability is the more basic failure)."""
    law = prob.law
    n, tp, lengths, jac, hess = prob.n, prob.tp, prob.lengths, prob.jac, prob.hess
    kap, mkap, da, db, ca, cb = prob._consts[:6]
    prev = prob.s_prev
    qs, ks, f2s = prob.q, prob.k, prob.f2
    check, force_max, chamber_max = table.check, table.force_max, table.chamber_force_max
    q_f = [0.0, 0.0, 0.0]
    q_a = [0.0, 0.0, 0.0]
    taus = [0.0, 0.0, 0.0]
    f_a = [0.0, 0.0, 0.0]  # chamber forces c a^-kappa = A p [N]
    f_b = [0.0, 0.0, 0.0]
    res_spring = energy = 0.0
    a11 = a12 = a22 = p11 = p12 = p22 = t_b = t_g = 0.0
    within = True
    for i in (0, 1, 2):
        ni = n[i]
        tau_req = tp[i] + s * ni
        x = qs[i]
        if prev is None:
            x = law.deflection_estimate(tau_req)
        elif s != prev:
            kp = ks[i]
            dq = (s - prev) * ni / kp
            g = da + x if da + x < db - x else db - x
            if dq * dq < _PREDICT_GAP2 * g * g:
                x -= dq - 0.5 * dq * dq * f2s[i] / kp
            else:
                x = law.deflection_estimate(tau_req)
        converged = False
        for _ in range(8):
            a = da + x
            b = db - x
            fa = ca * a ** mkap
            fb = cb * b ** mkap
            r = fa - fb - tau_req
            tol_r = _FORCE_RTOL * (fa + fb)
            if -tol_r <= r <= tol_r:
                converged = True
                break
            x += r / (kap * (fa / a + fb / b))  # Newton (F' = -k)
            if not -da < x < db:
                break
        if not converged:  # the monotone inverse
            x = law.deflection_safe(tau_req)
            a = da + x
            b = db - x
            fa = ca * a ** mkap
            fb = cb * b ** mkap
            r = fa - fb - tau_req
        # the state of the final pass as computed (no extrapolation)
        tau = fa - fb
        k = kap * (fa / a + fb / b)
        qa = lengths[i] - x
        q_f[i] = x
        q_a[i] = qa
        taus[i] = tau
        f_a[i] = fa
        f_b[i] = fb
        if r < 0.0:
            r = -r
        if r > res_spring:
            res_spring = r
        energy += fa * a + fb * b  # the c a^(1-kappa) terms of e(q)
        jb, jg = jac[i]
        hbb, hbg, hgg = hess[i]
        a11 -= tau * hbb
        a12 -= tau * hbg
        a22 -= tau * hgg
        p11 += k * jb * jb
        p12 += k * jb * jg
        p22 += k * jg * jg
        t_b += tau * jb
        t_g += tau * jg
        qa_min, qa_max, qf_max = check[i]
        if not (qa_min <= qa <= qa_max and -qf_max <= x <= qf_max and -force_max <= tau <= force_max
                and fa <= chamber_max and fb <= chamber_max):
            within = False
    energy = (energy - 3.0 * (ca * law._e_a0 + cb * law._e_b0)) / (kap - 1.0)
    res_kin = max(abs(lengths[0] - q_a[0] - q_f[0]), abs(lengths[1] - q_a[1] - q_f[1]),
                  abs(lengths[2] - q_a[2] - q_f[2]))
    ia = 1.0 / law.area
    pressures = [f_a[0] * ia, f_b[0] * ia, f_a[1] * ia, f_b[1] * ia, f_a[2] * ia, f_b[2] * ia]
    k11, k12, k22 = a11 + p11, a12 + p12, a22 + p22
    mean = 0.5 * (k11 + k22)
    rad = math.hypot(0.5 * (k11 - k22), k12)
    e_lo, e_hi = mean - rad, mean + rad  # eigenvalues as eig_sym2; eigenvectors on first access
    res_eq = math.hypot(t_b - f[0], t_g - f[1])
    residuals = {"equilibrium": res_eq, "spring": res_spring, "kinematic": res_kin}
    if objective == "pitch_stiffness":
        residuals["target"] = k11 - targets[objective]
    elif objective == "roll_stiffness":
        residuals["target"] = k22 - targets[objective]
    elif objective == "weighted_fit":
        residuals["target"] = math.hypot(k11 - targets["pitch_stiffness"], k22 - targets["roll_stiffness"])
    violations = () if within else _limit_check(table.lim, q_a, q_f, taus, pressures, stroke)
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
        elif fit_unreachable is not None:
            status, reason = "stiffness_target_unreachable", fit_unreachable
    flat = [beta, gamma, f[0], f[1], *q_a, *q_f, *taus, *lengths, *n, k11, k12, k12, k22, a11, a12, a12, a22,
            p11, p12, p12, p22, e_lo, e_hi, *pressures]
    return InverseResult(flat, status == "ok", status, reason, objective, float(s),
                         (float(s_range[0]), float(s_range[1])), energy, targets, iterations, residuals, violations,
                         reachable, (law, lengths, jac, hess, n, tp, s_range[0], s_range[1]) if report_range else None)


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
    taus, _, _, (k11, k12, k22), ((e_lo, e_hi), (v_lo, v_hi)) = \
        stiffness_from_deflections_scalar(law, jac, hess, q_f)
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
