"""Which parameters the experiment determines: the identification Jacobian's singular values.

In the fit's scaled coordinates z = (theta - mean) / std_prior the data's whitened Jacobian J_d has
one column per parameter: the residual change, in units of the sensor noise, of a one-prior-sigma
change of that parameter. Its singular values s_k and right singular vectors v_k say what the data
see: a combination v_k with s_k >> 1 is determined by the measurements (posterior std
std_prior / s_k), one with s_k < 1 carries less information than the prior and stays where the
prior puts it (regularised toward nominal, the stated reference). The per-parameter data fraction
1 - C_kk (C the posterior covariance in z) says the same for each parameter alone.

What the physics makes unidentifiable (the analysis finds it; stated here so the report can name it):
  * u and the base points: legs see u - s_i only (eq. 3.2), so u stays nominal (parameters module);
  * each leg's base point along the leg (s_i,z for the near-vertical legs) and its spring's chamber
    volumes: moving the attachment by delta along the leg is the same as moving delta*area of
    volume from one chamber to the other (the law F(l - q_a) of eq. 3.16 is unchanged) and the
    homed actuator zero is absorbed in the same direction: one weak direction per leg;
  * the common force scale: a load cell reads gain * force, the spring force scales with p0, so all
    five gains together with the six p0 (and the seal friction) have one common scale the torque
    balance cannot see; it comes from the load cells' datasheet calibration (gain prior 1 +- the
    tolerance) and the filling pressures' tolerance.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .parameters import NAMES

# known, physics-given weak directions, named by the parameters that dominate them
KNOWN_DEGENERACIES = (
    "u vs. the base points s_i: only u - s_i enters the leg vectors (eq. 3.2); u is kept nominal",
    "each leg's base point along the leg (s_i,z) vs. its chamber volumes (dead_a, dead_b) and the homed "
    "actuator zero: the spring law in the measured leg length is the same; split by the prior",
    "the common force scale (all gains with all p0): fixed by the load cells' datasheet gain and the "
    "filling-pressure tolerance (prior)",
)


@dataclass(frozen=True)
class Direction:
    singular_value: float
    components: tuple[tuple[str, float], ...]     # (parameter name, weight in the unit vector), largest first

    def describe(self, n: int = 4) -> str:
        parts = " ".join(f"{w:+.2f} {name}" for name, w in self.components[:n])
        return f"s = {self.singular_value:.3g}: {parts}"


@dataclass(frozen=True, eq=False)
class Identifiability:
    singular_values: np.ndarray          # descending
    data_fraction: np.ndarray            # per parameter, 1 - C_kk in [0, 1]
    identified: np.ndarray               # bool per parameter: data_fraction >= threshold
    weak: tuple[Direction, ...]          # directions with singular value < 1, weakest first
    threshold: float

    @property
    def not_identified(self) -> list[str]:
        return [n for n, ok in zip(NAMES, self.identified) if not ok]

    def to_dict(self) -> dict:
        return {"singular_values": self.singular_values.tolist(),
                "data_fraction": {n: float(f) for n, f in zip(NAMES, self.data_fraction)},
                "not_identified": self.not_identified,
                "weak_directions": [d.describe(6) for d in self.weak],
                "known_degeneracies": list(KNOWN_DEGENERACIES),
                "identified_fraction_threshold": self.threshold}


def direction(vector: np.ndarray, singular_value: float, cutoff: float = 0.1) -> Direction:
    order = np.argsort(-np.abs(vector))
    comps = tuple((NAMES[k], float(vector[k])) for k in order if abs(vector[k]) >= cutoff)
    return Direction(float(singular_value), comps)


def analyse(jac_data: np.ndarray, cov_z: np.ndarray, threshold: float) -> Identifiability:
    """Singular values and weak directions of the scaled data Jacobian, data fraction per parameter."""
    _, s, vt = np.linalg.svd(jac_data, full_matrices=False)
    frac = np.clip(1.0 - np.diag(cov_z), 0.0, 1.0)
    weak = tuple(direction(vt[k], s[k]) for k in np.argsort(s) if s[k] < 1.0)
    return Identifiability(singular_values=s, data_fraction=frac, identified=frac >= threshold, weak=weak,
                           threshold=threshold)
