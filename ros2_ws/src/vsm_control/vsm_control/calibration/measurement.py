"""Measurement model of the identification: what the sensors read for the parameters theta.

Per sample (pose held by the control unit, one VSM actuator i sweeping at constant speed):
  true pose     x = x_raw - angle_offset                                         [rad]
  deflection    q_f,k = |c_k + R(x) b_k| - q_a,k,   c_k = u - s_k                eq. 3.2-3.4 [m]
  leg force     tau_i = F_i(q_f,i) - friction_i sign(dq_f,i/dt)                  eq. 3.16 [N]
                (the seal friction opposes the piston's motion in its cylinder; the load cell at
                the rod end carries gas force and friction together)
  load cells    raw_k = gain_k true_k + offset_k                                 vsm_control.model.calibration
  equilibrium   J(x)^T tau + J_lu(x)^T tau_lu = 0                                eq. 3.12 [Nm]
(J = dl/dx; J_lu of the control unit, whose geometry is the nominal file's: the testbed's instrument.)

Three residuals per sample, in raw sensor units [N]:
  (A)   the moving leg's load cell:       raw_i - (gain_i tau_i + offset_i)
  (B_l) each control-unit load cell l:    raw_l - (gain_l tau_lu,l + offset_l), with
        tau_lu = -(J_lu^T)^-1 (J_i tau_i + sum_{j != i} J_j (raw_j - offset_j) / gain_j)
The standing legs enter through their measured forces only: a piston at rest holds a static seal
friction anywhere within +-friction, so their spring law is not used. (B) is invariant under the
common force scale (all gains x s, p0 and friction / s), which the data therefore leave to the
prior, as they should. Samples whose moving leg is slower than min_piston_speed (turning points)
and samples with no or several legs moving are not used.
Noise (whitening): sigma_A^2 = sigma_F,i^2 + (gain_i k_i dl_i)^2 with k_i = -dF/dq and dl_i the
leg-length noise of the pose reading (sum_a (J_i,a sigma_x,a)^2); (B_1, B_2) get their 2x2
covariance from their own noise and the standing legs' and the pose's through the lever arms.
sigma_F and sigma_x are the tare's standard deviations.

Jacobian: analytic in every parameter but the two angle offsets (forward differences); checked
against finite differences in the tests. Vectorised over samples (numpy): the fit's inner loop.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vsm_control.model.params import VSMParams

from .parameters import N_PARAMS, SLICES, TareResult, unpack
from .samples import Samples

N_LEGS = 3
_ANGLE_STEP = 1e-6        # [rad] forward-difference step of the angle-offset columns


# ---- rotation (eq. 3.2) and leg geometry, vectorised ---------------------------------------------
def rotations(poses: np.ndarray, intrinsic: bool) -> tuple[np.ndarray, np.ndarray]:
    """R (N,3,3) and dR/dx (N,2,3,3) [pitch, roll] at poses (N,2): intrinsic Rx(gamma) Ry(beta),
    extrinsic Ry(beta) Rx(gamma)."""
    n = poses.shape[0]
    cb, sb = np.cos(poses[:, 0]), np.sin(poses[:, 0])
    cg, sg = np.cos(poses[:, 1]), np.sin(poses[:, 1])
    z, o = np.zeros(n), np.ones(n)
    ry = np.stack([np.stack([cb, z, sb], -1), np.stack([z, o, z], -1), np.stack([-sb, z, cb], -1)], -2)
    ry_d = np.stack([np.stack([-sb, z, cb], -1), np.stack([z, z, z], -1), np.stack([-cb, z, -sb], -1)], -2)
    rx = np.stack([np.stack([o, z, z], -1), np.stack([z, cg, -sg], -1), np.stack([z, sg, cg], -1)], -2)
    rx_d = np.stack([np.stack([z, z, z], -1), np.stack([z, -sg, -cg], -1), np.stack([z, cg, -sg], -1)], -2)
    if intrinsic:
        return rx @ ry, np.stack([rx @ ry_d, rx_d @ ry], 1)
    return ry @ rx, np.stack([ry_d @ rx, ry @ rx_d], 1)


@dataclass(frozen=True, eq=False)
class LegGeometry:
    """One leg at N poses: length l (N,), unit vector e (N,3), J† row (N,2) and the derivatives
    dl/dc = e, dl/db (N,3), dJ/dc, dJ/db (N,2,3) (c = u - s, b the platform point)."""

    length: np.ndarray
    e: np.ndarray
    jac: np.ndarray
    dl_db: np.ndarray
    dj_dc: np.ndarray
    dj_db: np.ndarray


def leg_geometry(center, platform, rot: np.ndarray, rot_d: np.ndarray, derivatives: bool = True) -> LegGeometry:
    """d = c + R b, l = |d|, J_a = e . (R_a b), and (`derivatives`) their parameter derivatives
    (see LegGeometry; None without)."""
    p = rot @ platform                                   # (N,3)
    pa = np.einsum("naij,j->nai", rot_d, platform)       # (N,2,3)
    d = center + p
    length = np.sqrt(np.einsum("ni,ni->n", d, d))
    e = d / length[:, None]
    jac = np.einsum("ni,nai->na", e, pa)
    if not derivatives:
        return LegGeometry(length=length, e=e, jac=jac, dl_db=None, dj_dc=None, dj_db=None)
    rt_e = np.einsum("nji,nj->ni", rot, e)
    inv = 1.0 / length[:, None, None]
    dj_dc = (pa - jac[:, :, None] * e[:, None, :]) * inv
    rt_pa = np.einsum("nji,naj->nai", rot, pa)
    ra_t_d = np.einsum("naji,nj->nai", rot_d, d)
    dj_db = (rt_pa + ra_t_d - jac[:, :, None] * rt_e[:, None, :]) * inv
    return LegGeometry(length=length, e=e, jac=jac, dl_db=rt_e, dj_dc=dj_dc, dj_db=dj_db)


def leg_lengths_and_jacobians(center: np.ndarray, platform: np.ndarray, poses: np.ndarray, intrinsic: bool):
    """Leg lengths (N,n) [m] and J† (N,n,2) [m/rad] of n legs (c = u - s (n,3), b (n,3)) at poses (N,2)."""
    rot, rot_d = rotations(poses, intrinsic)
    legs = [leg_geometry(c, b, rot, rot_d, derivatives=False) for c, b in zip(center, platform)]
    return np.stack([g.length for g in legs], 1), np.stack([g.jac for g in legs], 1)


# ---- spring law eq. 3.16 with its parameter derivatives -------------------------------------------
@dataclass(frozen=True, eq=False)
class SpringTerms:
    """F(q) [N], k = -dF/dq [N/m], dF/dp0 (N,2) [N/Pa] and dF/ddead (N,2) [N] for chambers a, b."""

    force: np.ndarray
    rate: np.ndarray
    d_p0: np.ndarray
    d_dead: np.ndarray


def spring_terms(q, p0, dead, area: float, d0: float, kappa: float) -> SpringTerms:
    """Eq. 3.16 of one leg at deflections q (N,), V0 = area d0 (1 + dead): chamber lengths
    d_a = d0 (1 + dead_a), d_b = d0 (1 + dead_b); F = A p0_a (d_a/(d_a+q))^k - A p0_b (d_b/(d_b-q))^k.
    NaN where q leaves the chamber range."""
    da = d0 * (1.0 + dead[0])
    db = d0 * (1.0 + dead[1])
    with np.errstate(invalid="ignore", divide="ignore"):
        a = da + q
        b = db - q
        fa = area * p0[0] * (da / a) ** kappa
        fb = area * p0[1] * (db / b) ** kappa
        bad = (a <= 0.0) | (b <= 0.0)
        force = np.where(bad, np.nan, fa - fb)
        rate = np.where(bad, np.nan, kappa * (fa / a + fb / b))
        d_p0 = np.stack([fa / p0[0], -fb / p0[1]], -1)
        d_dead = np.stack([d0 * kappa * fa * q / (da * a), d0 * kappa * fb * q / (db * b)], -1)
    return SpringTerms(force=force, rate=rate, d_p0=d_p0, d_dead=d_dead)


def segment_rates(samples: Samples, values: np.ndarray) -> np.ndarray:
    """d values / dt (N, ...) by central differences over +-2 samples within each segment (the
    timestamps'), one-sided at a segment's ends; 0 in segments of fewer than 5 samples."""
    out = np.zeros_like(values, dtype=float)
    t, seg = samples.time, samples.segment
    for s in np.unique(seg):
        idx = np.flatnonzero(seg == s)
        if idx.size < 5:
            continue
        lo = idx[np.clip(np.arange(idx.size) - 2, 0, idx.size - 1)]
        hi = idx[np.clip(np.arange(idx.size) + 2, 0, idx.size - 1)]
        dt = t[hi] - t[lo]
        ok = dt > 0.0
        out[idx[ok]] = (values[hi[ok]] - values[lo[ok]]) / dt[ok].reshape((-1,) + (1,) * (values.ndim - 1))
    return out


def piston_velocities(samples: Samples, nominal: VSMParams) -> np.ndarray:
    """dq_f/dt (N,3) [m/s] = J(x) x' - q_a' from the raw pose and the homed encoder positions
    (segment_rates; nominal J). The encoders' positions, not the drives' velocity readings: those
    are noisier than a 40 ms difference of 1.2 um counts."""
    _, jac = leg_lengths_and_jacobians(nominal.u - nominal.base_points, nominal.platform_points, samples.pose,
                                       nominal.convention == "intrinsic")
    return (np.einsum("nia,na->ni", jac, segment_rates(samples, samples.pose))
            - segment_rates(samples, samples.actuator_positions))


# ---- the model --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Evaluation:
    """Residuals (A (M,), B (M,2)) [N] at theta and what their derivatives need."""

    res_a: np.ndarray
    res_b: np.ndarray
    tau: np.ndarray          # (M,) moving leg's model force [N]
    tau_lu: np.ndarray       # (M,2) control-unit forces of the torque balance [N]
    rate: np.ndarray         # (M,) moving leg's spring stiffness k [N/m]
    legs: list               # LegGeometry of the 3 VSM legs
    minv: np.ndarray         # (M,2,2) (J_lu^T)^-1
    true_standing: np.ndarray   # (M,2) the standing legs' measured true forces [N]
    spring: list             # SpringTerms per leg at its deflections (all samples)


class MeasurementModel:
    """The experiment's samples prepared for the fit (module docstring).

    `samples` raw recordings, `nominal` the rig file whose u, spring area/d0/kappa and control-unit
    geometry the model keeps, `tare` the tare state's means/stds (the sensor noise),
    `min_piston_speed` [m/s] the slowest moving-leg sample used."""

    def __init__(self, samples: Samples, nominal: VSMParams, tare: TareResult, min_piston_speed: float):
        if nominal.load_unit is None:
            raise ValueError("the nominal rig parameters have no load_unit section (the equilibrium needs it)")
        kappas = {sp.kappa for sp in nominal.springs}
        if len(kappas) != 1:
            raise ValueError("the nominal springs must share kappa")
        self.kappa = float(kappas.pop())
        self.intrinsic = nominal.convention == "intrinsic"
        self.u = np.asarray(nominal.u, dtype=float)
        self.area = [float(sp.area) for sp in nominal.springs]
        self.d0 = [float(sp.d0) for sp in nominal.springs]
        lu = nominal.load_unit
        self.lu_center = np.asarray(lu.u - lu.base_points, dtype=float)
        self.lu_platform = np.asarray(lu.platform_points, dtype=float)
        self.sigma_force = np.asarray(tare.force_std, dtype=float).clip(min=1e-3)
        self.sigma_pose = np.asarray(tare.angle_std, dtype=float).clip(min=1e-6)
        velocity = piston_velocities(samples, nominal)
        moving = np.abs(velocity) >= min_piston_speed
        leg = samples.sweep_leg
        use = (leg >= 0) & (moving.sum(axis=1) == 1)
        use &= moving[np.arange(len(samples)), np.clip(leg, 0, 2)]
        self.n = int(use.sum())
        if self.n == 0:
            raise ValueError("no sample with exactly one VSM leg moving faster than min_piston_speed")
        self.used = use
        self.samples = samples.select(use)
        self.leg = self.samples.sweep_leg
        self.sign = np.sign(velocity[use][np.arange(self.n), self.leg])
        self.others = np.array([[j for j in range(N_LEGS) if j != i] for i in range(N_LEGS)])[self.leg]
        self._rows = np.arange(self.n)
        self.whitening = None              # (sigma_A (M,), chol_B (M,3) = a, b, c of L) for one pass

    # ---- evaluation ---------------------------------------------------------------------------------
    def evaluate(self, theta, derivatives: bool = False) -> Evaluation:
        """Residuals and their ingredients at theta (`derivatives`: the VSM legs' geometry derivatives
        for the Jacobian too)."""
        p = unpack(theta)
        s = self.samples
        r, i = self._rows, self.leg
        x = s.pose - p.angle
        rot, rot_d = rotations(x, self.intrinsic)
        legs = [leg_geometry(self.u - p.base[k], p.platform[k], rot, rot_d, derivatives) for k in range(N_LEGS)]
        lu = [leg_geometry(self.lu_center[k], self.lu_platform[k], rot, rot_d, False) for k in range(2)]
        q_f = np.stack([legs[k].length for k in range(N_LEGS)], 1) - s.actuator_positions
        spring = [spring_terms(q_f[:, k], p.p0[k], p.dead[k], self.area[k], self.d0[k], self.kappa)
                  for k in range(N_LEGS)]
        force = np.stack([sp.force for sp in spring], 1)[r, i]
        rate = np.stack([sp.rate for sp in spring], 1)[r, i]
        tau = force - p.friction[i] * self.sign
        res_a = s.forces[r, i] - p.gain[i] * tau - p.offset[i]
        jac = np.stack([g.jac for g in legs], 1)            # (M,3,2)
        true = (s.forces - p.offset) / p.gain
        standing = np.stack([true[r, self.others[:, 0]], true[r, self.others[:, 1]]], 1)
        torque = jac[r, i] * tau[:, None]
        for slot in range(2):
            torque += jac[r, self.others[:, slot]] * standing[:, slot:slot + 1]
        m = np.stack([lu[0].jac, lu[1].jac], 2)              # M[a, l] = J_lu,l,a  (J_lu^T)
        minv = np.linalg.inv(m)
        tau_lu = -np.einsum("nla,na->nl", minv, torque)
        res_b = s.forces[:, 3:5] - (p.gain[3:5] * tau_lu + p.offset[3:5])
        bad = ~np.isfinite(res_a) | ~np.all(np.isfinite(res_b), axis=1)
        if np.any(bad):   # a leg outside its chamber range: a large residual, not NaN
            res_a = np.where(bad, 1e6, res_a)
            res_b = np.where(bad[:, None], 1e6, res_b)
        return Evaluation(res_a=res_a, res_b=res_b, tau=tau, tau_lu=tau_lu, rate=np.nan_to_num(rate), legs=legs,
                          minv=minv, true_standing=standing, spring=spring)

    def set_whitening(self, theta) -> None:
        """The noise model at theta (module docstring), kept for one fit pass."""
        ev = self.evaluate(theta)
        p = unpack(theta)
        r, i = self._rows, self.leg
        j_i = np.stack([g.jac for g in ev.legs], 1)[r, i]
        dl = np.sqrt(((j_i * self.sigma_pose) ** 2).sum(axis=1))       # leg-length noise from the pose [m]
        sigma_a = np.sqrt(self.sigma_force[i] ** 2 + (p.gain[i] * ev.rate * dl) ** 2)
        g_lu = p.gain[3:5]
        cov = np.zeros((self.n, 2, 2))
        cov[:, 0, 0] = self.sigma_force[3] ** 2
        cov[:, 1, 1] = self.sigma_force[4] ** 2
        sources = [(j_i, ev.rate * dl)]
        for slot in range(2):
            j = self.others[:, slot]
            sources.append((np.stack([g.jac for g in ev.legs], 1)[r, j], self.sigma_force[j] / p.gain[j]))
        for lever, sigma in sources:
            v = g_lu * np.einsum("nla,na->nl", ev.minv, lever) * sigma[:, None]
            cov += v[:, :, None] * v[:, None, :]
        a = np.sqrt(cov[:, 0, 0])
        b = cov[:, 1, 0] / a
        c = np.sqrt(cov[:, 1, 1] - b * b)
        self.whitening = (sigma_a, np.stack([a, b, c], 1))

    def _whiten(self, res_a, res_b):
        sigma_a, (a, b, c) = self.whitening[0], self.whitening[1].T
        w1 = res_b[..., 0] / a if res_b.ndim == 2 else res_b[:, 0] / a[:, None]
        if res_b.ndim == 2:
            w2 = (res_b[:, 1] - b * w1) / c
            return np.concatenate([res_a / sigma_a, w1, w2])
        # Jacobian rows (M,2,P)
        w2 = (res_b[:, 1] - b[:, None] * w1) / c[:, None]
        return np.concatenate([res_a / sigma_a[:, None], w1, w2])

    def raw_residuals(self, theta) -> tuple[np.ndarray, np.ndarray]:
        """(A (M,), B (M,2)) [N], unwhitened."""
        ev = self.evaluate(theta)
        return ev.res_a, ev.res_b

    def residuals(self, theta) -> np.ndarray:
        """Whitened residuals [A..., B_1..., B_2...] (dimensionless) with the pass's noise model."""
        if self.whitening is None:
            self.set_whitening(theta)
        ev = self.evaluate(theta)
        return self._whiten(ev.res_a, ev.res_b)

    # ---- Jacobian -----------------------------------------------------------------------------------
    def jacobian(self, theta) -> np.ndarray:
        """d residuals / d theta ((3M) x 45), whitened like residuals()."""
        if self.whitening is None:
            self.set_whitening(theta)
        p = unpack(theta)
        ev = self.evaluate(theta, derivatives=True)
        n = self.n
        da = np.zeros((n, N_PARAMS))
        dt = np.zeros((n, 2, N_PARAMS))          # d(VSM torque T)/d theta
        dbl = np.zeros((n, 2, N_PARAMS))         # direct d B / d theta (control-unit gains, offsets)
        base, plat = SLICES["base"].start, SLICES["platform"].start
        p0c, dvc = SLICES["p0"].start, SLICES["dead_volume"].start
        gc, oc, fc = SLICES["force_gain"].start, SLICES["force_offset"].start, SLICES["seal_friction"].start
        for k in range(N_LEGS):
            g = ev.legs[k]
            mov = np.flatnonzero(self.leg == k)
            if mov.size:
                gain, tau, rate = p.gain[k], ev.tau[mov], ev.rate[mov]
                sp = ev.spring[k]
                # d tau / d geometry = -k dl/d theta; dl/ds = -e, dl/db = R^T e
                dtau_s = rate[:, None] * g.e[mov]
                dtau_b = -rate[:, None] * g.dl_db[mov]
                da[mov, base + 3 * k: base + 3 * k + 3] = -gain * dtau_s
                da[mov, plat + 3 * k: plat + 3 * k + 3] = -gain * dtau_b
                da[mov, p0c + 2 * k: p0c + 2 * k + 2] = -gain * sp.d_p0[mov]
                da[mov, dvc + 2 * k: dvc + 2 * k + 2] = -gain * sp.d_dead[mov]
                da[mov, fc + k] = gain * self.sign[mov]
                da[mov, gc + k] = -tau
                da[mov, oc + k] = -1.0
                jrow = g.jac[mov]                                   # (m,2)
                dt[mov, :, base + 3 * k: base + 3 * k + 3] = (-g.dj_dc[mov] * tau[:, None, None]
                                                              + jrow[:, :, None] * dtau_s[:, None, :])
                dt[mov, :, plat + 3 * k: plat + 3 * k + 3] = (g.dj_db[mov] * tau[:, None, None]
                                                              + jrow[:, :, None] * dtau_b[:, None, :])
                dt[mov, :, p0c + 2 * k: p0c + 2 * k + 2] = jrow[:, :, None] * sp.d_p0[mov][:, None, :]
                dt[mov, :, dvc + 2 * k: dvc + 2 * k + 2] = jrow[:, :, None] * sp.d_dead[mov][:, None, :]
                dt[mov, :, fc + k] = -jrow * self.sign[mov][:, None]
            for slot in range(2):
                st = np.flatnonzero(self.others[:, slot] == k)
                if not st.size:
                    continue
                t_k = ev.true_standing[st, slot]
                jrow = g.jac[st]
                dt[st, :, base + 3 * k: base + 3 * k + 3] = -g.dj_dc[st] * t_k[:, None, None]
                dt[st, :, plat + 3 * k: plat + 3 * k + 3] = g.dj_db[st] * t_k[:, None, None]
                dt[st, :, gc + k] = -jrow * (t_k / p.gain[k])[:, None]
                dt[st, :, oc + k] = -jrow / p.gain[k]
        for lo in range(2):
            dbl[:, lo, gc + 3 + lo] = -ev.tau_lu[:, lo]
            dbl[:, lo, oc + 3 + lo] = -1.0
        # B = raw - gain_lu tau_lu - offset_lu, tau_lu = -Minv T  ->  dB = gain_lu Minv dT (+ direct)
        db = p.gain[3:5][None, :, None] * np.einsum("nla,nap->nlp", ev.minv, dt) + dbl
        jac = self._whiten(da, db)
        # the angle offsets: forward differences (the tare determines them; the data barely do)
        ang = SLICES["angle_offset"].start
        base_res = self._whiten(ev.res_a, ev.res_b)
        for a in range(2):
            step = np.zeros(N_PARAMS)
            step[ang + a] = _ANGLE_STEP
            jac[:, ang + a] = (self.residuals(theta + step) - base_res) / _ANGLE_STEP
        return jac
