"""Rig parameters: frozen, validated description of the VSM and its load unit, loaded from YAML.

Source of truth is ``config/rig.yaml`` (see its header for frames and conventions). Everything is SI
(m, m^2, m^3, N, Pa, rad). Frames: {s} base (top plate), {b} end-effector at the ankle joint centre,
``u`` from {s} to {b}; pose x = [beta, gamma] = [pitch, roll]; ``convention`` 'intrinsic'
(R = Rx(gamma) Ry(beta), thesis eq. 3.2 default) or 'extrinsic' (R = Ry(beta) Rx(gamma)).
Leg indices 0..2 = thesis legs 1..3 (leg 3 = front leg on the x axis).

Bad parameters raise :class:`ParameterError` (a ``ValueError``) whose message names the field,
e.g. ``spring.kappa: must be > 1, got 0.9``.

Config files are located and read by :mod:`vsm_control.config` (``$VSM_CONFIG_DIR`` as an overlay,
then the installed share directory, then the repository's ``config/``).
"""
from __future__ import annotations

import copy
import math
import os
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from vsm_control.config import ConfigError, config_path, load_yaml
from vsm_control.config import array as _array, interval as _range, number as _float, require as _get

DEFAULT_RIG_FILE = "rig.yaml"
CONVENTIONS = ("intrinsic", "extrinsic")

#: A rig parameter is missing or invalid; the message starts with the field's dotted name.
ParameterError = ConfigError


def _frozen_array(arr: Any) -> np.ndarray:
    out = np.array(arr, dtype=float)
    out.setflags(write=False)
    return out


# --------------------------------------------------------------------------------------------
# parameter classes
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class SpringParams:
    """Double-acting closed pneumatic spring (eq. 3.16; eq. 3.17 when symmetric).

    kappa [-], area A [m^2], p0_a / p0_b filling pressures at q_f = 0 [Pa], V0_a / V0_b chamber
    volumes at q_f = 0 [m^3], d0 rated half stroke [m] (end stops at q_f = +-d0). Chamber a pushes
    the leg apart, chamber b pulls it together; q_f > 0 = spring extended.
    """

    kappa: float
    area: float
    p0_a: float
    p0_b: float
    V0_a: float
    V0_b: float
    d0: float

    def __post_init__(self) -> None:
        k = _float(self.kappa, "spring.kappa")
        if not k > 1.0:
            raise ParameterError(f"spring.kappa: must be > 1 (isentropic exponent), got {self.kappa!r}")
        _float(self.area, "spring.area", positive=True)
        _float(self.p0_a, "spring.chamber_a.p0", positive=True)
        _float(self.p0_b, "spring.chamber_b.p0", positive=True)
        _float(self.V0_a, "spring.chamber_a.V0", positive=True)
        _float(self.V0_b, "spring.chamber_b.V0", positive=True)
        _float(self.d0, "spring.d0", positive=True)
        tol = 1e-12 * self.d0
        if self.d_a < self.d0 - tol:
            raise ParameterError(
                f"spring.chamber_a.V0: chamber length V0/area = {self.d_a:.6g} m is shorter than d0 = {self.d0:.6g} m")
        if self.d_b < self.d0 - tol:
            raise ParameterError(
                f"spring.chamber_b.V0: chamber length V0/area = {self.d_b:.6g} m is shorter than d0 = {self.d0:.6g} m")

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
    def law(self):
        """Scalar fast evaluator of this spring law (vsm_control.model.spring.SpringLaw)."""
        from .spring import SpringLaw

        return SpringLaw(self)

    def to_dict(self) -> dict:
        out = {"kappa": self.kappa, "area": self.area, "p0": self.p0, "d0": self.d0,
               "p0_a": self.p0_a, "p0_b": self.p0_b, "V0_a": self.V0_a, "V0_b": self.V0_b,
               "symmetric": self.is_symmetric}
        if self.is_symmetric:
            out["c0"] = self.c0
        return out


@dataclass(frozen=True, eq=False)
class Limits:
    """Operating limits of the VSM (thesis 4.1 and 5.1).

    actuator_min / actuator_max (3,) range of q_a [m]; max_leg_force |tau_i| [N];
    max_chamber_pressure absolute [Pa]; max_spring_stroke |q_f| [m] (< d0);
    pitch_range / roll_range work range of beta / gamma [rad].
    """

    actuator_min: np.ndarray
    actuator_max: np.ndarray
    max_leg_force: float
    max_chamber_pressure: float
    max_spring_stroke: float
    pitch_range: tuple[float, float]
    roll_range: tuple[float, float]

    def __post_init__(self) -> None:
        n = np.shape(self.actuator_min)
        object.__setattr__(self, "actuator_min", _array(self.actuator_min, "limits.actuator_min", n))
        object.__setattr__(self, "actuator_max", _array(self.actuator_max, "limits.actuator_max", n))
        if np.any(self.actuator_min <= 0.0):
            raise ParameterError(f"limits.actuator_min: must be > 0, got {self.actuator_min.tolist()}")
        if np.any(self.actuator_max <= self.actuator_min):
            raise ParameterError("limits.actuator_max: must exceed actuator_min for every leg")
        _float(self.max_leg_force, "limits.max_leg_force", positive=True, allow_inf=True)
        _float(self.max_chamber_pressure, "limits.max_chamber_pressure", positive=True, allow_inf=True)
        _float(self.max_spring_stroke, "limits.max_spring_stroke", positive=True)
        object.__setattr__(self, "pitch_range", _range(self.pitch_range, "limits.pitch_range"))
        object.__setattr__(self, "roll_range", _range(self.roll_range, "limits.roll_range"))

    @cached_property
    def actuator_bounds(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(actuator_min, actuator_max) as tuples of plain floats (hot paths avoid numpy scalars)."""
        return tuple(float(v) for v in self.actuator_min), tuple(float(v) for v in self.actuator_max)

    def pose_in_range(self, pose) -> bool:
        b, g = float(pose[0]), float(pose[1])
        return (self.pitch_range[0] <= b <= self.pitch_range[1]
                and self.roll_range[0] <= g <= self.roll_range[1])

    def to_dict(self) -> dict:
        return {"actuator_min": self.actuator_min.tolist(), "actuator_max": self.actuator_max.tolist(),
                "max_leg_force": self.max_leg_force, "max_chamber_pressure": self.max_chamber_pressure,
                "max_spring_stroke": self.max_spring_stroke, "pitch_range": list(self.pitch_range),
                "roll_range": list(self.roll_range)}


@dataclass(frozen=True, eq=False)
class LoadUnitLimits:
    """Limits of the rigid load-unit legs: actuator_min / actuator_max (2,) [m], max_leg_force [N]."""

    actuator_min: np.ndarray
    actuator_max: np.ndarray
    max_leg_force: float

    def __post_init__(self) -> None:
        n = np.shape(self.actuator_min)
        object.__setattr__(self, "actuator_min", _array(self.actuator_min, "load_unit.limits.actuator_min", n))
        object.__setattr__(self, "actuator_max", _array(self.actuator_max, "load_unit.limits.actuator_max", n))
        if np.any(self.actuator_max <= self.actuator_min):
            raise ParameterError("load_unit.limits.actuator_max: must exceed actuator_min for every leg")
        _float(self.max_leg_force, "load_unit.limits.max_leg_force", positive=True, allow_inf=True)

    def to_dict(self) -> dict:
        return {"actuator_min": self.actuator_min.tolist(), "actuator_max": self.actuator_max.tolist(),
                "max_leg_force": self.max_leg_force}


class _Mechanism:
    """Shared kinematic data of a parallel mechanism attached to the end-effector {b}."""

    base_points: np.ndarray
    platform_points: np.ndarray
    u: np.ndarray
    convention: str

    @property
    def n_legs(self) -> int:
        return int(self.base_points.shape[0])

    @cached_property
    def kinematic_constants(self) -> tuple:
        """(intrinsic?, ((c_x, c_y, c_z, b_x, b_y, b_z) per leg)) with c = u - s_i: plain floats for
        the scalar hot paths of vsm_control.model.kinematics."""
        legs = tuple(
            tuple(float(v) for v in (self.u - s)) + tuple(float(v) for v in b)
            for s, b in zip(self.base_points, self.platform_points)
        )
        return (self.convention == "intrinsic", legs)


@dataclass(frozen=True, eq=False)
class RigidMechanism(_Mechanism):
    """Any rigid parallel mechanism on {b} (n legs): e.g. the non-redundant 2-leg subset of the VSM.

    base_points (n,3) [m], platform_points (n,3) [m], u (3,) [m], convention as VSMParams."""

    base_points: np.ndarray
    platform_points: np.ndarray
    u: np.ndarray
    convention: str

    def __post_init__(self) -> None:
        n = int(np.shape(self.base_points)[0]) if np.ndim(self.base_points) == 2 else -1
        if n < 1:
            raise ParameterError("mechanism.base_points: must have shape (n, 3)")
        b, p, u = _check_mechanism(self.base_points, self.platform_points, self.u, self.convention,
                                   "mechanism", n)
        object.__setattr__(self, "base_points", b)
        object.__setattr__(self, "platform_points", p)
        object.__setattr__(self, "u", u)


def _check_mechanism(base, platform, u, convention, where: str, n_legs: int) -> tuple:
    base = _array(base, f"{where}.base_points", (n_legs, 3))
    platform = _array(platform, f"{where}.platform_points", (n_legs, 3))
    u = _array(u, f"{where}.u", (3,))
    if convention not in CONVENTIONS:
        raise ParameterError(f"{where}.convention: must be one of {CONVENTIONS}, got {convention!r}")
    lengths = np.linalg.norm(u + platform - base, axis=1)
    if np.any(lengths < 1e-6):
        raise ParameterError(f"{where}.base_points: a leg has zero length at the zero pose")
    return base, platform, u


@dataclass(frozen=True, eq=False)
class LoadUnitParams(_Mechanism):
    """The testbed's control unit (thesis 5): rigid non-redundant 2-leg mechanism under {b}.

    base_points (2,3) s_j in its base frame (parallel to {s}) [m], platform_points (2,3) b_j in {b}
    [m], u (3,) from its base origin to {b} [m], convention as the VSM's, limits.
    """

    base_points: np.ndarray
    platform_points: np.ndarray
    u: np.ndarray
    convention: str
    limits: LoadUnitLimits

    def __post_init__(self) -> None:
        b, p, u = _check_mechanism(self.base_points, self.platform_points, self.u, self.convention,
                                   "load_unit", 2)
        object.__setattr__(self, "base_points", b)
        object.__setattr__(self, "platform_points", p)
        object.__setattr__(self, "u", u)
        if self.limits.actuator_min.shape != (2,):
            raise ParameterError("load_unit.limits.actuator_min: must have shape (2,)")

    @property
    def zero_pose_lengths(self) -> np.ndarray:
        return np.linalg.norm(self.u + self.platform_points - self.base_points, axis=1)

    def to_dict(self) -> dict:
        return {"base_points": self.base_points.tolist(), "platform_points": self.platform_points.tolist(),
                "u": self.u.tolist(), "convention": self.convention, "limits": self.limits.to_dict()}


@dataclass(frozen=True, eq=False)
class VSMParams(_Mechanism):
    """Full parameter set of the flexible-redundant VSM (3 legs, q_a + q_f = |d_i|, eq. 3.4).

    base_points (3,3) s_i in {s} [m]; platform_points (3,3) b_i in {b} [m]; u (3,) [m];
    convention 'intrinsic' | 'extrinsic'; spring: SpringParams (same spring in every leg);
    limits: Limits; load_unit: LoadUnitParams | None; source: file it came from; raw: the mapping
    it was built from (used by :meth:`derive`).
    """

    base_points: np.ndarray
    platform_points: np.ndarray
    u: np.ndarray
    convention: str
    spring: SpringParams
    limits: Limits
    load_unit: LoadUnitParams | None = None
    source: Path | None = None
    raw: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        b, p, u = _check_mechanism(self.base_points, self.platform_points, self.u, self.convention,
                                   "geometry", 3)
        object.__setattr__(self, "base_points", b)
        object.__setattr__(self, "platform_points", p)
        object.__setattr__(self, "u", u)
        if self.limits.actuator_min.shape != (3,):
            raise ParameterError("limits.actuator_min: must have shape (3,)")
        if not self.limits.max_spring_stroke < min(self.spring.d_a, self.spring.d_b):
            raise ParameterError(
                f"limits.max_spring_stroke: {self.limits.max_spring_stroke:.6g} m must be below the chamber "
                f"lengths ({self.spring.d_a:.6g}, {self.spring.d_b:.6g}) m")
        pmax = self.limits.max_chamber_pressure
        if not (self.spring.p0_a < pmax and self.spring.p0_b < pmax):
            raise ParameterError("limits.max_chamber_pressure: must exceed the filling pressures p0_a, p0_b")

    @property
    def zero_pose_lengths(self) -> np.ndarray:
        """Leg lengths |u + b_i - s_i| at x = 0 [m] (the reference of the 85-125 % stroke)."""
        return np.linalg.norm(self.u + self.platform_points - self.base_points, axis=1)

    def sub_mechanism(self, legs) -> RigidMechanism:
        """Rigid mechanism made of the legs with the given indices (e.g. (0, 1): the thesis's
        non-redundant design, Fig. 3.2 left)."""
        idx = [int(i) for i in legs]
        return RigidMechanism(self.base_points[idx], self.platform_points[idx], self.u, self.convention)

    def derive(self, overrides: Mapping) -> "VSMParams":
        """New validated parameter set: ``overrides`` deep-merged into the YAML mapping, e.g.
        ``params.derive({"spring": {"d0": 0.15, "chamber_a": {"V0": None}, "chamber_b": {"V0": None}}})``."""
        data = copy.deepcopy(self.raw)
        _deep_merge(data, overrides)
        return params_from_dict(data, source=self.source)

    def with_spring_stroke(self, d0: float) -> "VSMParams":
        """Same rig with half stroke d0 [m] and zero dead volume (V0 = A d0, eq. 3.17)."""
        return self.derive({"spring": {"d0": float(d0), "chamber_a": {"V0": None}, "chamber_b": {"V0": None}}})

    def to_dict(self) -> dict:
        """The parameters as plain JSON data (the CLI's ``params`` block)."""
        return {"base_points": self.base_points.tolist(), "platform_points": self.platform_points.tolist(),
                "u": self.u.tolist(), "convention": self.convention, "spring": self.spring.to_dict(),
                "limits": self.limits.to_dict(),
                "load_unit": None if self.load_unit is None else self.load_unit.to_dict(),
                "source": None if self.source is None else str(self.source)}


def _deep_merge(base: dict, over: Mapping) -> None:
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(base.get(key), dict):
            _deep_merge(base[key], value)
        else:
            base[key] = copy.deepcopy(value)


# --------------------------------------------------------------------------------------------
# building from YAML data
# --------------------------------------------------------------------------------------------
def _spring_from(data: Mapping) -> SpringParams:
    where = "spring"
    kappa = _float(_get(data, "kappa", where), "spring.kappa")
    area = _float(_get(data, "area", where), "spring.area", positive=True)
    d0 = _float(_get(data, "d0", where), "spring.d0", positive=True)
    chambers = {}
    for side in ("a", "b"):
        ch = _get(data, f"chamber_{side}", where)
        p0 = _float(_get(ch, "p0", f"spring.chamber_{side}"), f"spring.chamber_{side}.p0", positive=True)
        v0_raw = ch.get("V0") if isinstance(ch, Mapping) else None
        v0 = area * d0 if v0_raw is None else _float(v0_raw, f"spring.chamber_{side}.V0", positive=True)
        chambers[side] = (p0, v0)
    return SpringParams(kappa=kappa, area=area, p0_a=chambers["a"][0], p0_b=chambers["b"][0],
                        V0_a=chambers["a"][1], V0_b=chambers["b"][1], d0=d0)


def _actuator_range(data: Mapping, where: str, zero_lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if "actuator_min" in data or "actuator_max" in data:
        n = zero_lengths.shape
        return (_array(_get(data, "actuator_min", where), f"{where}.actuator_min", n),
                _array(_get(data, "actuator_max", where), f"{where}.actuator_max", n))
    lo, hi = _range(_get(data, "actuator_length_fraction", where), f"{where}.actuator_length_fraction")
    if lo <= 0.0:
        raise ParameterError(f"{where}.actuator_length_fraction: must be > 0, got {[lo, hi]}")
    return _frozen_array(lo * zero_lengths), _frozen_array(hi * zero_lengths)


def params_from_dict(data: Mapping, source: Path | None = None) -> VSMParams:
    """Build and validate :class:`VSMParams` from the mapping of rig.yaml."""
    geo = _get(data, "geometry", "rig")
    convention = _get(geo, "convention", "geometry")
    if convention not in CONVENTIONS:
        raise ParameterError(f"geometry.convention: must be one of {CONVENTIONS}, got {convention!r}")
    base = _array(_get(geo, "base_points", "geometry"), "geometry.base_points", (3, 3))
    platform = _array(_get(geo, "platform_points", "geometry"), "geometry.platform_points", (3, 3))
    u = _array(_get(geo, "u", "geometry"), "geometry.u", (3,))
    spring = _spring_from(_get(data, "spring", "rig"))
    lim = _get(data, "limits", "rig")
    zero_lengths = np.linalg.norm(u + platform - base, axis=1)
    amin, amax = _actuator_range(lim, "limits", zero_lengths)
    if "max_spring_stroke" in lim:
        stroke = _float(lim["max_spring_stroke"], "limits.max_spring_stroke", positive=True)
    else:
        frac = _float(_get(lim, "max_spring_stroke_fraction", "limits"), "limits.max_spring_stroke_fraction",
                      positive=True)
        if not frac < 1.0:
            raise ParameterError(f"limits.max_spring_stroke_fraction: must be < 1 (|q_f| < d0), got {frac!r}")
        stroke = frac * spring.d0
    limits = Limits(
        actuator_min=amin, actuator_max=amax,
        max_leg_force=_float(_get(lim, "max_leg_force", "limits"), "limits.max_leg_force", positive=True,
                             allow_inf=True),
        max_chamber_pressure=_float(_get(lim, "max_chamber_pressure", "limits"), "limits.max_chamber_pressure",
                                    positive=True, allow_inf=True),
        max_spring_stroke=stroke,
        pitch_range=_range(_get(lim, "pitch_range", "limits"), "limits.pitch_range"),
        roll_range=_range(_get(lim, "roll_range", "limits"), "limits.roll_range"),
    )
    load_unit = None
    if data.get("load_unit") is not None:
        lu = data["load_unit"]
        lu_base = _array(_get(lu, "base_points", "load_unit"), "load_unit.base_points", (2, 3))
        lu_platform = _array(_get(lu, "platform_points", "load_unit"), "load_unit.platform_points", (2, 3))
        lu_u = _array(_get(lu, "u", "load_unit"), "load_unit.u", (3,))
        lu_lim = _get(lu, "limits", "load_unit")
        lu_zero = np.linalg.norm(lu_u + lu_platform - lu_base, axis=1)
        lu_min, lu_max = _actuator_range(lu_lim, "load_unit.limits", lu_zero)
        load_unit = LoadUnitParams(
            base_points=lu_base, platform_points=lu_platform, u=lu_u,
            convention=lu.get("convention", convention),
            limits=LoadUnitLimits(actuator_min=lu_min, actuator_max=lu_max,
                                  max_leg_force=_float(_get(lu_lim, "max_leg_force", "load_unit.limits"),
                                                       "load_unit.limits.max_leg_force", positive=True,
                                                       allow_inf=True)),
        )
    return VSMParams(base_points=base, platform_points=platform, u=u, convention=convention, spring=spring,
                     limits=limits, load_unit=load_unit, source=source, raw=copy.deepcopy(dict(data)))


def load_params(path: str | os.PathLike | None = None) -> VSMParams:
    """Load and validate the rig parameters; default ``config_path('rig.yaml')``."""
    path = Path(path) if path is not None else config_path(DEFAULT_RIG_FILE)
    return params_from_dict(load_yaml(path), source=path.resolve())
