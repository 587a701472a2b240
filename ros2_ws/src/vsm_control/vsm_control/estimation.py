"""Live identification of the ankle stiffness from the measured motion and loads (ROS free).

K = -df/dx at fixed actuator lengths [Nm/rad] (eq. 3.18 with the user sign), frame {b}, pose
x = [pitch β, roll γ] [rad], f = J†ᵀ(x_m) τ_m [Nm] from the measured leg forces (eq. 3.12). While
the actuator lengths stay within `actuator_tolerance` of those at the segment's start, every sample
(x_m, f_m) obeys, to first order about the segment's first pose x_0,

    f = f_0 - K (x - x_0),     i.e. per row j: f_j = φᵀ θ_j,  φ = [1, -(β-β_0), -(γ-γ_0)],
                                                 θ_j = [f_0,j, K_j,β, K_j,γ],

identified by recursive least squares with exponential forgetting λ (the two rows share φ, hence
one gain and one P). The RLS takes block means of `average_samples` consecutive samples: the angle
sensors' noise (~2e-4 rad, one 15-bit quantum) is noise in the regressor, which would bias K low by
var(x) / (var(x) + σ_x²); averaging both x and f over the same block keeps f = f_0 - K x exact and
divides σ_x² by the block length. The excitation is the control unit's small load perturbations (thesis 4.7:
torque steps of ~0.1 Nm): without them x does not move and nothing is identifiable (valid False).
Uncertainty: σ_j² is the forgetting-weighted mean of the squared a-posteriori residuals of row j,
Cov(θ_j) ≈ σ_j² P (for λ < 1 this overstates the variance by up to a factor (1+λ), so the
stated standard deviation is conservative). A change of the actuator lengths beyond the tolerance
starts a new segment: the identified K belongs to one configuration.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class EstimatorConfig:
    forgetting: float = 0.999            # λ per sample [-]
    actuator_tolerance: float = 5e-5     # [m] actuator lengths held "fixed" within this
    min_samples: int = 30                # block means before the estimate can be valid
    min_excitation: float = 5e-4         # rms pose excursion [rad] before it can be valid
    initial_covariance: float = 1e6      # P_0 (scale of φ: 1 and rad) [-]
    average_samples: int = 10            # samples per block mean fed to the RLS [-]

    def check(self) -> None:
        if not 0.5 < self.forgetting <= 1.0:
            raise ValueError(f"estimator forgetting: must be in (0.5, 1], got {self.forgetting!r}")
        for name in ("actuator_tolerance", "min_excitation", "initial_covariance"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"estimator {name}: must be finite and > 0, got {value!r}")
        if int(self.average_samples) < 1:
            raise ValueError(f"estimator average_samples: must be >= 1, got {self.average_samples!r}")
        if int(self.min_samples) < 3:
            raise ValueError(f"estimator min_samples: must be >= 3, got {self.min_samples!r}")


@dataclass(frozen=True)
class StiffnessEstimateResult:
    stiffness: np.ndarray       # (2,2) identified K [Nm/rad]
    std: np.ndarray             # (2,2) one standard deviation per entry [Nm/rad]
    pose: np.ndarray            # (2,) x_0 of the segment [rad]
    actuator_lengths: np.ndarray  # (3,) q_a of the segment [m]
    samples: int                # block means in the estimate
    excitation: float           # rms |x - mean x| over the segment (forgetting-weighted) [rad]
    valid: bool


class StiffnessEstimator:
    """Recursive least squares of f against x at fixed actuator lengths (module docstring)."""

    def __init__(self, config: EstimatorConfig | None = None):
        self.config = config or EstimatorConfig()
        self.config.check()
        self.reset()

    def reset(self) -> None:
        self._x0: np.ndarray | None = None
        self._q0: np.ndarray | None = None
        self._theta = np.zeros((3, 2))
        self._P = np.eye(3) * self.config.initial_covariance
        self._res2 = np.zeros(2)        # forgetting-weighted sums of squared residuals
        self._weight = 0.0              # forgetting-weighted sample count
        self._mean = np.zeros(2)        # forgetting-weighted pose moments (excitation)
        self._mean2 = np.zeros(2)
        self.samples = 0
        self._block: list[tuple[np.ndarray, np.ndarray]] = []

    def update(self, pose, torque, actuator_lengths) -> None:
        """Add one measurement: pose x [rad], load f = J†ᵀτ [Nm], actuator lengths q_a [m]."""
        x = np.asarray(pose, dtype=float)
        f = np.asarray(torque, dtype=float)
        q = np.asarray(actuator_lengths, dtype=float)
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(f)) and np.all(np.isfinite(q))):
            return
        if self._q0 is None or np.max(np.abs(q - self._q0)) > self.config.actuator_tolerance:
            self.reset()
            self._x0, self._q0 = x.copy(), q.copy()
        self._block.append((x, f))
        if len(self._block) < int(self.config.average_samples):
            return
        x = np.mean([b[0] for b in self._block], axis=0)
        f = np.mean([b[1] for b in self._block], axis=0)
        self._block = []
        lam = self.config.forgetting
        d = x - self._x0
        phi = np.array([1.0, -d[0], -d[1]])
        P_phi = self._P @ phi
        gain = P_phi / (lam + phi @ P_phi)
        self._theta = self._theta + np.outer(gain, f - phi @ self._theta)
        self._P = (self._P - np.outer(gain, P_phi)) / lam
        self._P = 0.5 * (self._P + self._P.T)
        residual = f - phi @ self._theta
        self._res2 = lam * self._res2 + residual ** 2
        self._weight = lam * self._weight + 1.0
        self._mean = lam * self._mean + d
        self._mean2 = lam * self._mean2 + d ** 2
        self.samples += 1

    def estimate(self) -> StiffnessEstimateResult:
        nan22 = np.full((2, 2), math.nan)
        if self._x0 is None or self.samples < 3:
            return StiffnessEstimateResult(nan22, nan22, np.full(2, math.nan), np.full(3, math.nan),
                                           self.samples, 0.0, False)
        k = self._theta[1:, :].T         # rows: f_β, f_γ; columns: β, γ
        dof = max(self._weight - 3.0, 1.0)
        sigma2 = self._res2 / dof        # per row j [Nm²]
        p_diag = np.clip(np.diag(self._P)[1:], 0.0, None)
        std = np.sqrt(np.outer(sigma2, p_diag))
        mean = self._mean / self._weight
        var = np.clip(self._mean2 / self._weight - mean ** 2, 0.0, None)
        excitation = float(math.sqrt(float(var.sum())))
        valid = bool(self.samples >= self.config.min_samples and excitation >= self.config.min_excitation
                     and np.all(np.isfinite(k)) and np.all(np.isfinite(std)))
        return StiffnessEstimateResult(k.copy(), std, self._x0.copy(), self._q0.copy(), self.samples,
                                       excitation, valid)
