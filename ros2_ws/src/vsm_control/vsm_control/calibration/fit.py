"""Least-squares identification: the parameters theta that best explain the experiment's samples.

Maximum a posteriori fit (Levenberg-Marquardt on the normal equations, steps projected onto the
prior's hard bounds): minimise
    sum (A / sigma_A)^2 + sum (B / sigma_B)^2 + sum ((theta - mean) / std)^2
over theta (vsm_control.calibration.measurement for A, B; .parameters for the prior), in the scaled
coordinates z = (theta - mean) / std (so the prior term is |z|^2). Pass 1 starts at the prior's
mean with the noise model evaluated there; pass 2 (fit.passes) re-evaluates the noise model (its
spring rates) at pass 1's result and fits again from it.

Uncertainty: the posterior covariance of the linearised problem, C = (J^T J)^-1 in z (J of all
whitened residuals including the prior rows), std_k = std_prior_k sqrt(C_kk); the data's share of a
parameter, 1 - C_kk (1: the data alone determine it, 0: the prior does), decides whether it is
reported as identified (vsm_control.calibration.identifiability). When the fitted data scatter more
than the sensors' noise says (whitened rms s > 1: what the noise model lacks, e.g. feedback of two
SYNCs paired in one sample), the reported covariance takes the data at that scatter,
(J_d^T J_d / s^2 + I)^-1 (the Birge ratio, as curve_fit's absolute_sigma=False): the std says what
the data support, not what ideal sensors would. Identifiability stays at the sensors' noise (what
the experiment can separate).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from vsm_control.model.params import VSMParams

from .identifiability import Identifiability, analyse
from .measurement import MeasurementModel
from .parameters import NAMES, Prior, TareResult, make_prior, nominal_theta, params_of
from .samples import Samples
from .settings import CalibrationSettings


@dataclass(frozen=True)
class ResidualStats:
    """rms of the residuals: spring law per leg [N] (A), torque balance [pitch, roll] [Nm] (B), and the
    whitened rms of all data residuals [-] (1 = as noisy as the sensors)."""

    spring_law_rms: np.ndarray
    torque_rms: np.ndarray
    whitened_rms: float

    def to_dict(self) -> dict:
        return {"spring_law_rms_N": self.spring_law_rms.tolist(), "torque_balance_rms_Nm": self.torque_rms.tolist(),
                "whitened_rms": self.whitened_rms}


@dataclass(frozen=True, eq=False)
class FitResult:
    theta: np.ndarray               # identified parameters (parameters.NAMES order, SI)
    std: np.ndarray                 # posterior standard deviations
    covariance: np.ndarray          # (45,45) posterior covariance of theta
    prior: Prior
    identifiability: Identifiability
    before: ResidualStats           # the nominal rig file as it stands, with the tare's offsets
    after: ResidualStats
    n_samples: int                  # samples used (exactly one leg moving fast enough)
    n_residuals: int
    evaluations: int                # residual evaluations over all passes
    seconds: float
    model: MeasurementModel

    def params(self, nominal: VSMParams, metadata=None) -> VSMParams:
        return params_of(self.theta, nominal, metadata)

    def table(self) -> list[dict]:
        return [{"name": n, "value": float(v), "std": float(s), "prior_mean": float(m), "prior_std": float(ps),
                 "data_fraction": float(f)}
                for n, v, s, m, ps, f in zip(NAMES, self.theta, self.std, self.prior.mean, self.prior.std,
                                             self.identifiability.data_fraction)]


def residual_stats(model: MeasurementModel, theta) -> ResidualStats:
    res_a, res_b = model.raw_residuals(theta)
    rms_a = np.array([float(np.sqrt(np.mean(res_a[model.leg == i] ** 2))) if np.any(model.leg == i) else np.nan
                      for i in range(3)])
    rms_b = np.sqrt(np.mean(res_b ** 2, axis=0))
    white = model.residuals(theta)
    return ResidualStats(spring_law_rms=rms_a, torque_rms=rms_b, whitened_rms=float(np.sqrt(np.mean(white ** 2))))


def levenberg_marquardt(fun, jac, z0, lower, upper, max_iter: int, tol: float = 1e-3):
    """Minimise |r(z)|^2 + |z|^2 (data residuals r, unit Gaussian prior on z) within [lower, upper].

    Damped Gauss-Newton steps (H + lambda diag(H)) dz = -g, H = J^T J + I, g = J^T r + z, each
    projected onto the bounds; a step is taken when it lowers the cost, else lambda grows. Stops when
    a step lowers the cost by less than tol (the cost is a chi-square: 1e-3 is far below what moves
    a parameter by a noticeable fraction of its standard deviation) or moves z by less than 1e-9.
    Returns (z, J at z, evaluations)."""
    z = np.clip(np.asarray(z0, dtype=float), lower, upper)
    r = fun(z)
    cost = float(r @ r + z @ z)
    lam = 1e-6
    evaluations = 1
    eye = np.eye(z.size)
    j = jac(z)
    for _ in range(max_iter):
        h = j.T @ j + eye
        g = j.T @ r + z
        improved = False
        for _ in range(12):
            step = np.linalg.solve(h + lam * np.diag(np.diag(h)), -g)
            z_new = np.clip(z + step, lower, upper)
            r_new = fun(z_new)
            evaluations += 1
            cost_new = float(r_new @ r_new + z_new @ z_new)
            if cost_new <= cost:
                improved = True
                break
            lam *= 8.0
        if not improved:
            break
        moved = float(np.max(np.abs(z_new - z)))
        change = cost - cost_new
        z, r, cost = z_new, r_new, cost_new
        lam = max(lam / 4.0, 1e-9)
        j = jac(z)
        if change <= tol or moved <= 1e-9:
            break
    return z, j, evaluations


def fit(samples: Samples, tare: TareResult, nominal: VSMParams, settings: CalibrationSettings) -> FitResult:
    """Identify theta from the experiment's samples and tare (see the module docstring)."""
    t0 = time.perf_counter()
    prior = make_prior(nominal, settings.tolerances, tare)
    model = MeasurementModel(samples, nominal, tare, settings.experiment.min_piston_speed)
    mean, std = prior.mean, prior.std
    lo = (prior.lower - mean) / std
    hi = (prior.upper - mean) / std

    def theta_of(z):
        return mean + std * z

    def fun(z):
        return model.residuals(theta_of(z))

    def jac_fun(z):
        return model.jacobian(theta_of(z)) * std

    model.set_whitening(mean)
    before = residual_stats(model, nominal_theta(nominal, tare))
    z = np.zeros_like(mean)
    nfev = 0
    for _ in range(settings.fit.passes):
        model.set_whitening(theta_of(z))
        z, jac, n = levenberg_marquardt(fun, jac_fun, z, lo, hi, settings.fit.max_iterations)
        nfev += n
    theta = theta_of(z)
    cov_z = np.linalg.inv(jac.T @ jac + np.eye(z.size))
    ident = analyse(jac, cov_z, settings.fit.identified_fraction)
    after = residual_stats(model, theta)
    scatter = max(1.0, after.whitened_rms)
    if scatter > 1.0:
        cov_z = np.linalg.inv(jac.T @ jac / scatter ** 2 + np.eye(z.size))
    cov = cov_z * np.outer(std, std)
    return FitResult(theta=theta, std=np.sqrt(np.diag(cov)), covariance=cov, prior=prior, identifiability=ident,
                     before=before, after=after, n_samples=model.n, n_residuals=int(jac.shape[0]), evaluations=nfev,
                     seconds=time.perf_counter() - t0, model=model)
