"""Results of the quasi-static solvers: plain frozen dataclasses (SI units, numpy arrays read-only).

Derived fields computed on first access (then cached): InverseResult.reachable_range (two convex
1-D minimisations: ~3x the solve itself, bench `model.inverse_with_ranges_us_*`), and the cheap
stiffness_eigenvectors / achieved.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field, fields
from functools import cached_property

import numpy as np

from ..kinematics import PITCH, ROLL
from ..stiffness import eig_sym2

EQUILIBRIUM_TOL = 1e-6      # [Nm] success threshold on |J†ᵀτ - f|
SPRING_TOL = 1e-6           # [N] success threshold on |F(q_f) - τ|


def array(values, shape=None) -> np.ndarray:
    """Read-only float array of `values` (reshaped to `shape`)."""
    out = np.array(values, dtype=float)
    if shape is not None:
        out = out.reshape(shape)
    out.setflags(write=False)
    return out


def make(cls, values: dict):
    """An instance of the frozen dataclass `cls` from a dict of every field, without its __init__:
    the per-field object.__setattr__ of a frozen dataclass costs ~5 us for InverseResult's 26
    fields (measured), a tenth of a solve; the dataclass __init__ stays the public constructor."""
    obj = object.__new__(cls)
    obj.__dict__.update(values)
    return obj


class Layout:
    """Named array fields packed in one flat list of floats: split() gives read-only views of one
    buffer (one numpy object instead of a dozen: the result's cost in a control loop)."""

    def __init__(self, *fields_shapes):
        self.names = tuple(name for name, _ in fields_shapes)
        self.slices = []
        pos = 0
        for _, shape in fields_shapes:
            size = int(np.prod(shape))
            self.slices.append((pos, pos + size, shape if len(shape) > 1 else None))
            pos += size
        self.size = pos
        self._pack = struct.Struct(f"={pos}d").pack

    def split(self, flat) -> dict:
        """{name: read-only array view} of the flat values (len(flat) must be self.size)."""
        buf = np.frombuffer(self._pack(*flat), dtype=float)  # read-only (a bytes buffer); packing checks the size
        return {name: (buf[a:b] if shape is None else buf[a:b].reshape(shape))
                for name, (a, b, shape) in zip(self.names, self.slices)}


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


class _Result:
    """to_dict and a short repr for the result dataclasses."""

    _DERIVED: tuple = ()

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(success={self.success}, status={self.status!r}, "
                f"pose={self.pose.tolist()}, iterations={self.iterations})")

    def to_dict(self) -> dict:
        """Plain JSON-able dict of every public field and derived field (SI units)."""
        out = {f.name: _plain(getattr(self, f.name)) for f in fields(self) if not f.name.startswith("_")}
        for name in self._DERIVED:
            out[name] = _plain(getattr(self, name))
        return out


@dataclass(frozen=True, eq=False, repr=False)
class _Solution(_Result):
    """The fields every solver reports: success, status, reason; the configuration (SI units)."""

    success: bool
    status: str
    reason: str
    pose: np.ndarray
    external_torque: np.ndarray
    actuator_lengths: np.ndarray
    spring_deflections: np.ndarray
    leg_forces: np.ndarray


@dataclass(frozen=True, eq=False, repr=False)
class InverseResult(_Solution):
    """Solution of the inverse quasi-static problem (see vsm_control.model.quasistatic).

    success, status ('ok' or a failure code), reason (text, '' when ok), objective;
    pose [beta, gamma] [rad]; external_torque f [Nm] (f = J†ᵀ τ); actuator_lengths q_a (3,) [m];
    spring_deflections q_f (3,) [m]; leg_forces τ (3,) [N] (sign of eq. 3.17); leg_lengths (3,) [m];
    preload s [N] along kernel_direction n (3,); preload_range admissible (s_min, s_max) [N];
    stiffness_matrix K, stiffness_active, stiffness_passive (2,2) [Nm/rad]; stiffness_eigenvalues
    ascending (2,), stiffness_eigenvectors (columns); chamber_pressures (3,2) (p_a, p_b) [Pa];
    spring_energy [J]; targets, achieved, reachable_range ({'pitch_stiffness': (lo, hi)} [Nm/rad]);
    iterations (evaluations of the 1-D problem); residuals (equilibrium [Nm], spring [N],
    kinematic [m], target); violations (text per violated limit); configuration_valid;
    preload_minima: the local minima of the objective over the admissible preloads, as
    ((s [N], objective value), ...) in increasing s, for the objectives the global search solves
    ('weighted_fit', 'min_energy'; the returned preload is the global one, on a tie of values the
    larger s); () for the others. A controller that wants hysteresis between preload branches
    compares its branch's entry with the global one and passes the preload it keeps as 'preload'.
    """

    objective: str
    leg_lengths: np.ndarray
    kernel_direction: np.ndarray
    preload: float
    preload_range: tuple
    stiffness_matrix: np.ndarray
    stiffness_active: np.ndarray
    stiffness_passive: np.ndarray
    stiffness_eigenvalues: np.ndarray
    chamber_pressures: np.ndarray
    spring_energy: float
    targets: dict
    iterations: int
    residuals: dict
    violations: tuple
    preload_minima: tuple = ()
    _reachable: dict = field(default_factory=dict)   # ranges the solve already computed
    _range_source: object = None                     # callable(axis) -> (lo, hi), for the rest

    _DERIVED = ("reachable_range", "stiffness_eigenvectors", "achieved")

    @cached_property
    def reachable_range(self) -> dict:
        """{'pitch_stiffness': (lo, hi), 'roll_stiffness': (lo, hi)} [Nm/rad]: K_bb and K_gg over the
        admissible preloads at this pose and load. Computed on first access (then cached) unless the
        solve already needed it; empty when the solve was asked not to report it or failed early."""
        out = dict(self._reachable)
        if self._range_source is not None:
            for name, axis in (("pitch_stiffness", PITCH), ("roll_stiffness", ROLL)):
                if name not in out:
                    out[name] = self._range_source(axis)
        return out

    @cached_property
    def stiffness_eigenvectors(self) -> np.ndarray:
        """(2,2) columns of K's eigenvectors, ascending eigenvalues (nan on failure)."""
        k = self.stiffness_matrix
        if not np.all(np.isfinite(k)):
            return array(np.full((2, 2), math.nan))
        _, (v_lo, v_hi) = eig_sym2(float(k[0, 0]), float(k[0, 1]), float(k[1, 1]))
        return array([[v_lo[0], v_hi[0]], [v_lo[1], v_hi[1]]])

    @cached_property
    def achieved(self) -> dict:
        """pitch_stiffness K_bb, roll_stiffness K_gg [Nm/rad], preload [N], spring_energy [J],
        max_leg_force max |τ_i| [N] ({} when the solve failed before a configuration existed)."""
        if math.isnan(self.preload):
            return {}
        k = self.stiffness_matrix
        return {"pitch_stiffness": float(k[0, 0]), "roll_stiffness": float(k[1, 1]), "preload": self.preload,
                "spring_energy": self.spring_energy, "max_leg_force": float(np.max(np.abs(self.leg_forces)))}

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


@dataclass(frozen=True, eq=False, repr=False)
class ForwardResult(_Solution):
    """Solution of the forward quasi-static problem (Alg. 2).

    success, status, reason; pose [rad]; external_torque f [Nm] (input); actuator_lengths q_a
    (input) [m]; spring_deflections q_f, leg_forces τ, leg_lengths; stiffness_matrix K [Nm/rad] with
    eigenvalues/eigenvectors; chamber_pressures (3,2) [Pa]; spring_energy [J]; iterations (Newton
    steps); residual |J†ᵀτ - f| [Nm]; residuals; violations.
    """

    leg_lengths: np.ndarray
    stiffness_matrix: np.ndarray
    stiffness_eigenvalues: np.ndarray
    stiffness_eigenvectors: np.ndarray
    chamber_pressures: np.ndarray
    spring_energy: float
    iterations: int
    residual: float
    residuals: dict
    violations: tuple


@dataclass(frozen=True, eq=False, repr=False)
class ForwardFullResult(_Solution):
    """Solution of the full forward problem (Alg. 3): pose from l = q_a + q_f, load f = J†ᵀ τ(q_f).

    success, status, reason; pose [rad]; external_torque f [Nm]; actuator_lengths, spring_deflections
    (inputs) [m]; leg_forces [N]; iterations; residual rms leg-length mismatch [m]; residuals.
    """

    iterations: int
    residual: float
    residuals: dict
