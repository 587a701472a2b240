"""The inverse problem as a function of the internal preload s [N] (pose and load fixed).

Leg forces τ_i(s) = tp_i + s n_i (tp = J† (J†ᵀJ†)⁻¹ f the minimum-norm forces, n the unit kernel
of J†ᵀ, Fig. 3.6), deflections q_i(s) = F_i⁻¹(τ_i) (each leg's inverse spring law), spring
stiffness k_i = -F_i'(q_i). With dq/ds = -n/k and dk/ds = n F''/k:

    K_vv(s)    = sum_i j_iv² k_i - τ_i H_i,vv                   (eq. 3.18, v = pitch or roll)
    dK_vv/ds   = sum_i n_i (j_iv² F2_i / k_i - H_i,vv)
    d2K_vv/ds2 = -sum_i j_iv² n_i² (F3_i k_i + F2_i²) / k_i³     (>= 0: K_vv is convex in s)
    E(s) = sum_i e_i(q_i),  dE/ds = sum_i τ_i n_i / k_i,  d2E/ds2 = sum_i n_i² (1/k_i - τ_i F2_i / k_i³)

(the convexity of K_vv: k(τ) is convex for eq. 3.16 by Cauchy-Schwarz; E(s) is not convex, e(τ)
turns concave beyond |τ| ~ 120 N for the default spring). Each evaluation is one
SpringLaw.leg_state pass per leg started from the previous evaluation's state.
"""
from __future__ import annotations

from ..kinematics import PITCH


class PreloadFamily:
    """Everything as a function of the preload s at one pose and load (see the module docstring).

    laws (3,) SpringLaw; lengths, jac (J† rows), hess ((hbb, hbg, hgg) per leg) from
    leg_geometry_scalar; n, tp (3,). ``axis`` (PITCH or ROLL) selects the entry kvv() evaluates.
    State per leg after an evaluation: q, k, f2, f3 (deflection, stiffness, F'', F''');
    ``evals`` counts evaluations; ``hist`` (a list, when set) records kvv's (s, K, d1, d2)."""

    __slots__ = ("laws", "lengths", "jac", "hess", "n", "tp", "q", "k", "f2", "f3", "s_prev", "evals",
                 "hist", "axis", "_entry", "_both")

    def __init__(self, laws, lengths, jac, hess, n, tp, axis: int = PITCH):
        self.laws = laws
        self.lengths = lengths
        self.jac = jac
        self.hess = hess
        self.n = n
        self.tp = tp
        self.evals = 0
        self.q = [0.0, 0.0, 0.0]
        self.k = [0.0, 0.0, 0.0]
        self.f2 = [0.0, 0.0, 0.0]
        self.f3 = [0.0, 0.0, 0.0]
        self.hist = None
        self.s_prev = None  # first evaluation: table start
        self.axis = axis
        self._entry = self._both = None  # per-leg constants, built on first use (kvv, both_entries)

    def select(self, axis: int) -> None:
        """Choose the entry of K that kvv() evaluates: PITCH K_beta_beta or ROLL K_gamma_gamma
        (per-leg constants (j_iv², H_i,vv))."""
        self.axis = axis
        self._entry = tuple((j[axis] * j[axis], h[2 * axis]) for j, h in zip(self.jac, self.hess))

    def legs(self, s: float) -> None:
        """Solve every leg at preload s (SpringLaw.leg_state from the previous state; nothing to do
        when s is the last evaluation's preload)."""
        prev = self.s_prev
        if s == prev:
            return
        self.evals += 1
        q, k, f2, f3, n, tp = self.q, self.k, self.f2, self.f3, self.n, self.tp
        for i, law in enumerate(self.laws):
            ni = n[i]
            if prev is None:
                q[i], k[i], f2[i], f3[i] = law.leg_state(tp[i] + s * ni)
            else:
                q[i], k[i], f2[i], f3[i] = law.leg_state(tp[i] + s * ni, (s - prev) * ni, q[i], k[i], f2[i])
        self.s_prev = s

    def kvv(self, s: float):
        """(K_vv, dK_vv/ds, d2K_vv/ds2) at preload s for the selected axis [Nm/rad, Nm/(rad N),
        Nm/(rad N²)]; appended to ``hist`` when that is a list."""
        if self._entry is None:
            self.select(self.axis)
        self.evals += s == self.s_prev  # an evaluation even when the legs are already solved there
        self.legs(s)
        val = d1 = d2 = 0.0
        for (j2, h), ni, ti, k, f2, f3 in zip(self._entry, self.n, self.tp, self.k, self.f2, self.f3):
            val += j2 * k - (ti + s * ni) * h
            d1 += ni * (j2 * f2 / k - h)
            d2 -= j2 * ni * ni * (f3 * k + f2 * f2) / (k * k * k)
        if self.hist is not None:
            self.hist.append((s, val, d1, d2))
        return val, d1, d2

    def both_entries(self, s: float):
        """((K_bb, d1, d2), (K_gg, d1, d2)) at preload s in one evaluation (the legs are solved in
        the same loop: this is the weighted fit's inner loop)."""
        if self._both is None:  # per leg (law, n_i, tp_i, j_ib², j_ig², H_i,bb, H_i,gg)
            self._both = tuple((law, ni, ti, j[0] * j[0], j[1] * j[1], h[0], h[2])
                               for law, ni, ti, j, h in zip(self.laws, self.n, self.tp, self.jac, self.hess))
        self.evals += 1
        prev = self.s_prev
        q, k, f2, f3 = self.q, self.k, self.f2, self.f3
        vb = b1 = b2 = vg = g1 = g2 = 0.0
        i = 0
        for law, ni, ti, jb2, jg2, hbb, hgg in self._both:
            tau = ti + s * ni
            if prev is None:
                qi, ki, c2, c3 = law.leg_state(tau)
            else:
                qi, ki, c2, c3 = law.leg_state(tau, (s - prev) * ni, q[i], k[i], f2[i])
            q[i] = qi
            k[i] = ki
            f2[i] = c2
            f3[i] = c3
            dk = c2 * ni / ki
            ddk = -ni * ni * (c3 * ki + c2 * c2) / (ki * ki * ki)
            vb += jb2 * ki - tau * hbb
            b1 += jb2 * dk - ni * hbb
            b2 += jb2 * ddk
            vg += jg2 * ki - tau * hgg
            g1 += jg2 * dk - ni * hgg
            g2 += jg2 * ddk
            i += 1
        self.s_prev = s
        return (vb, b1, b2), (vg, g1, g2)

    def energy(self, s: float):
        """(E, dE/ds, d2E/ds2) of the stored spring energy [J, J/N, J/N²]."""
        self.evals += s == self.s_prev
        self.legs(s)
        e = d1 = d2 = 0.0
        for law, ni, ti, q, k, f2 in zip(self.laws, self.n, self.tp, self.q, self.k, self.f2):
            tau = ti + s * ni
            e += law.energy(q)
            d1 += tau * ni / k
            d2 += ni * ni * (1.0 / k - tau * f2 / (k * k * k))
        return e, d1, d2
