"""Rig parameters: frozen, validated description of the VSM and its load unit, loaded from YAML.

Source of truth is ``config/rig.yaml`` (see its header for frames and conventions). Everything is SI
(m, m^2, m^3, N, Pa, rad). Frames: {s} base (top plate), {b} end-effector at the ankle joint centre,
``u`` from {s} to {b}; pose x = [beta, gamma] = [pitch, roll]; ``convention`` 'intrinsic'
(R = Rx(gamma) Ry(beta), thesis eq. 3.2 default) or 'extrinsic' (R = Ry(beta) Rx(gamma)).
Leg indices 0..2 = thesis legs 1..3 (leg 3 = front leg on the x axis).

Springs are per leg (``VSMParams.springs``): rig.yaml ``spring:`` holds the common values and an
optional ``legs:`` list of exactly 3 per-leg overrides (``chamber_a``/``chamber_b`` {p0, V0},
``area``, ``d0``). Limits derived from a spring (stroke fraction of d0, pressure check) are per leg.
``calibration:`` (optional) is parsed into a SensorCalibration (vsm_control.model.calibration);
a top-level ``imperfections:`` section (the simulator's truth) is accepted and ignored.
:func:`params_to_dict` gives the rig.yaml mapping back (load -> dump -> load is exact).

Bad parameters raise :class:`ParameterError` (a ``ValueError``) whose message names the field,
e.g. ``spring.kappa: must be > 1, got 0.9``.

Config files are located and read by :mod:`vsm_control.config` (``$VSM_CONFIG_DIR`` as an overlay,
then the installed share directory, then the repository's ``config/``).
"""
from __future__ import annotations

import copy
import os
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from vsm_control.config import ConfigError, config_path, load_yaml
from vsm_control.config import array as _array, interval as _range, number as _float, require as _get

from .calibration import SensorCalibration, calibration_from_dict
from .spring import SpringParams

DEFAULT_RIG_FILE = "rig.yaml"
CONVENTIONS = ("intrinsic", "extrinsic")

#: A rig parameter is missing or invalid; the message starts with the field's dotted name.
ParameterError = ConfigError
N_LEGS = 3
_LEG_SPRING_KEYS = ("chamber_a", "chamber_b", "area", "d0")


def _frozen_array(arr: Any) -> np.ndarray:
    out = np.array(arr, dtype=float)
    out.setflags(write=False)
    return out


# --------------------------------------------------------------------------------------------
# parameter classes
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Limits:
    """Operating limits of the VSM (thesis 4.1 and 5.1).

    actuator_min / actuator_max (3,) range of q_a [m]; max_leg_force |tau_i| [N];
    max_chamber_pressure absolute [Pa]; max_spring_stroke |q_f| [m] (< d0): the common (tightest)
    value; spring_strokes (3,) [m] the per-leg |q_f| limits (default: max_spring_stroke for every
    leg; when given, max_spring_stroke is derived = min(spring_strokes): change per-leg limits
    through spring_strokes);
    pitch_range / roll_range work range of beta / gamma [rad].
    """

    actuator_min: np.ndarray
    actuator_max: np.ndarray
    max_leg_force: float
    max_chamber_pressure: float
    max_spring_stroke: float
    pitch_range: tuple[float, float]
    roll_range: tuple[float, float]
    spring_strokes: tuple | None = None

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
        if self.spring_strokes is None:
            object.__setattr__(self, "spring_strokes", (float(self.max_spring_stroke),) * int(n[0]))
        else:
            strokes = tuple(float(v) for v in _array(self.spring_strokes, "limits.spring_strokes", n))
            if not all(v > 0.0 for v in strokes):
                raise ParameterError(f"limits.spring_strokes: must be > 0, got {list(strokes)}")
            object.__setattr__(self, "spring_strokes", strokes)
            object.__setattr__(self, "max_spring_stroke", min(strokes))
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
                "max_spring_stroke": self.max_spring_stroke, "spring_strokes": list(self.spring_strokes),
                "pitch_range": list(self.pitch_range), "roll_range": list(self.roll_range)}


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
    convention 'intrinsic' | 'extrinsic'; springs: one SpringParams per leg (3,) (a single
    SpringParams is taken for all three); limits: Limits; load_unit: LoadUnitParams | None;
    calibration: SensorCalibration (ideal by default); source: file it came from; raw: the mapping
    it was built from (used by :meth:`derive`).
    """

    base_points: np.ndarray
    platform_points: np.ndarray
    u: np.ndarray
    convention: str
    springs: tuple
    limits: Limits
    load_unit: LoadUnitParams | None = None
    source: Path | None = None
    raw: dict = field(default_factory=dict, repr=False)
    calibration: SensorCalibration = field(default_factory=SensorCalibration)

    def __post_init__(self) -> None:
        b, p, u = _check_mechanism(self.base_points, self.platform_points, self.u, self.convention,
                                   "geometry", N_LEGS)
        object.__setattr__(self, "base_points", b)
        object.__setattr__(self, "platform_points", p)
        object.__setattr__(self, "u", u)
        springs = (self.springs,) * N_LEGS if isinstance(self.springs, SpringParams) else tuple(self.springs)
        if len(springs) != N_LEGS or not all(isinstance(sp, SpringParams) for sp in springs):
            raise ParameterError(f"spring.legs: need {N_LEGS} SpringParams, got {self.springs!r}")
        # equal springs share one object (and so one SpringLaw)
        springs = tuple(next(o for o in springs if o == sp) for sp in springs)
        object.__setattr__(self, "springs", springs)
        if self.limits.actuator_min.shape != (N_LEGS,):
            raise ParameterError("limits.actuator_min: must have shape (3,)")
        pmax = self.limits.max_chamber_pressure
        for i, (sp, stroke) in enumerate(zip(springs, self.limits.spring_strokes)):
            if not stroke < min(sp.d_a, sp.d_b):
                raise ParameterError(
                    f"limits.max_spring_stroke: {stroke:.6g} m of leg {i + 1} must be below its chamber "
                    f"lengths ({sp.d_a:.6g}, {sp.d_b:.6g}) m")
            if not (sp.p0_a < pmax and sp.p0_b < pmax):
                raise ParameterError(f"limits.max_chamber_pressure: must exceed the filling pressures p0_a, p0_b "
                                     f"of leg {i + 1}")

    @property
    def spring(self) -> SpringParams:
        """The common spring of all three legs; ParameterError when the legs' springs differ (use
        ``params.springs``, one per leg, so no leg's law is silently applied to another)."""
        s0 = self.springs[0]
        if self.springs[1] is not s0 or self.springs[2] is not s0:
            raise ParameterError("spring: the three legs have different springs (spring.legs); use params.springs[i]")
        return s0

    @property
    def has_common_spring(self) -> bool:
        return self.springs[1] is self.springs[0] and self.springs[2] is self.springs[0]

    @cached_property
    def laws(self) -> tuple:
        """The scalar spring laws (SpringLaw) of the three legs."""
        return tuple(sp.law for sp in self.springs)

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
        data = copy.deepcopy(self.raw) if self.raw else params_to_dict(self)
        _deep_merge(data, overrides)
        return params_from_dict(data, source=self.source)

    def with_spring_stroke(self, d0: float) -> "VSMParams":
        """Same rig with half stroke d0 [m] in every leg and zero dead volume (V0 = A d0, eq. 3.17);
        per-leg filling pressures and areas are kept."""
        over: dict = {"spring": {"d0": float(d0), "chamber_a": {"V0": None}, "chamber_b": {"V0": None}}}
        legs = (self.raw.get("spring") or {}).get("legs") if self.raw else None
        if legs:
            over["spring"]["legs"] = [_leg_with_stroke(leg, float(d0)) for leg in legs]
        return self.derive(over)

    def to_dict(self) -> dict:
        """The parameters as plain JSON data (the CLI's ``params`` block); ``spring`` is the common
        spring (None when the legs differ), ``springs`` one per leg."""
        common = self.springs[0].to_dict() if self.has_common_spring else None
        return {"base_points": self.base_points.tolist(), "platform_points": self.platform_points.tolist(),
                "u": self.u.tolist(), "convention": self.convention, "spring": common,
                "springs": [sp.to_dict() for sp in self.springs], "limits": self.limits.to_dict(),
                "load_unit": None if self.load_unit is None else self.load_unit.to_dict(),
                "calibration": self.calibration.to_yaml(),
                "source": None if self.source is None else str(self.source)}


def _leg_with_stroke(leg, d0: float):
    """A spring.legs entry for with_spring_stroke: its d0 replaced, its volumes zero dead volume."""
    if not isinstance(leg, Mapping):
        return leg
    out = copy.deepcopy(dict(leg))
    if "d0" in out:
        out["d0"] = d0
    for side in ("chamber_a", "chamber_b"):
        if isinstance(out.get(side), Mapping) and "V0" in out[side]:
            out[side] = {**out[side], "V0": None}
    return out


def _deep_merge(base: dict, over: Mapping) -> None:
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(base.get(key), dict):
            _deep_merge(base[key], value)
        else:
            base[key] = copy.deepcopy(value)


# --------------------------------------------------------------------------------------------
# building from YAML data
# --------------------------------------------------------------------------------------------
def _spring_from(data: Mapping, where: str = "spring", common: SpringParams | None = None) -> SpringParams:
    """SpringParams from the ``spring:`` mapping, or from a ``spring.legs[i]`` override of `common`
    (absent keys keep the common values; a leg changing area or d0 without V0 keeps the common dead
    volume V0 - A d0). Errors name `where`."""
    if not isinstance(data, Mapping):
        raise ParameterError(f"{where}: must be a mapping")

    def num(node: Mapping, key: str, name: str, default):
        if key not in node and common is not None:
            return default
        return _float(_get(node, key, name), f"{name}.{key}", positive=True)

    kappa = common.kappa if common is not None else _float(_get(data, "kappa", where), f"{where}.kappa")
    area = num(data, "area", where, None if common is None else common.area)
    d0 = num(data, "d0", where, None if common is None else common.d0)
    chambers = {}
    for side in ("a", "b"):
        key = f"chamber_{side}"
        ch = data.get(key, {}) if common is not None else _get(data, key, where)
        if not isinstance(ch, Mapping):
            raise ParameterError(f"{where}.{key}: must be a mapping")
        p0 = num(ch, "p0", f"{where}.{key}", None if common is None else getattr(common, f"p0_{side}"))
        if ch.get("V0") is not None:
            v0 = _float(ch["V0"], f"{where}.{key}.V0", positive=True)
        elif common is not None and "V0" not in ch:
            v0 = getattr(common, f"V0_{side}") - common.area * common.d0 + area * d0
        else:  # null: no dead volume
            v0 = area * d0
        chambers[side] = (p0, v0)
    try:
        return SpringParams(kappa=kappa, area=area, p0_a=chambers["a"][0], p0_b=chambers["b"][0],
                            V0_a=chambers["a"][1], V0_b=chambers["b"][1], d0=d0)
    except ConfigError as exc:  # SpringParams names its fields 'spring.*'
        raise ParameterError(where + str(exc)[len("spring"):]) from None


def _springs_from(data: Mapping) -> tuple:
    """The three legs' springs: ``spring:`` common values, ``spring.legs`` (optional, exactly 3
    mappings with any of chamber_a {p0, V0}, chamber_b {p0, V0}, area, d0) overriding them."""
    common = _spring_from(data)
    legs = data.get("legs") if isinstance(data, Mapping) else None
    if legs is None:
        return (common,) * N_LEGS
    if not isinstance(legs, (list, tuple)) or len(legs) != N_LEGS:
        raise ParameterError(f"spring.legs: must be a list of exactly {N_LEGS} per-leg overrides, got {legs!r}")
    out = []
    for i, leg in enumerate(legs):
        where = f"spring.legs[{i}]"
        if leg is None:
            leg = {}
        if not isinstance(leg, Mapping):
            raise ParameterError(f"{where}: must be a mapping")
        unknown = sorted(set(leg) - set(_LEG_SPRING_KEYS))
        if unknown:
            raise ParameterError(f"{where}.{unknown[0]}: not a per-leg spring key (allowed: {_LEG_SPRING_KEYS})")
        sp = _spring_from(leg, where, common)
        out.append(common if sp == common else sp)
    return tuple(out)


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
    springs = _springs_from(_get(data, "spring", "rig"))
    lim = _get(data, "limits", "rig")
    zero_lengths = np.linalg.norm(u + platform - base, axis=1)
    amin, amax = _actuator_range(lim, "limits", zero_lengths)
    if "spring_strokes" in lim:
        strokes = tuple(float(v) for v in _array(lim["spring_strokes"], "limits.spring_strokes", (N_LEGS,)))
    elif "max_spring_stroke" in lim:
        strokes = (_float(lim["max_spring_stroke"], "limits.max_spring_stroke", positive=True),) * N_LEGS
    else:
        frac = _float(_get(lim, "max_spring_stroke_fraction", "limits"), "limits.max_spring_stroke_fraction",
                      positive=True)
        if not frac < 1.0:
            raise ParameterError(f"limits.max_spring_stroke_fraction: must be < 1 (|q_f| < d0), got {frac!r}")
        strokes = tuple(frac * sp.d0 for sp in springs)  # per leg: a fraction of each leg's d0
    limits = Limits(
        actuator_min=amin, actuator_max=amax,
        max_leg_force=_float(_get(lim, "max_leg_force", "limits"), "limits.max_leg_force", positive=True,
                             allow_inf=True),
        max_chamber_pressure=_float(_get(lim, "max_chamber_pressure", "limits"), "limits.max_chamber_pressure",
                                    positive=True, allow_inf=True),
        max_spring_stroke=min(strokes), spring_strokes=strokes,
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
    # data.get("imperfections"): the simulator's truth, accepted and ignored (never read by the model)
    return VSMParams(base_points=base, platform_points=platform, u=u, convention=convention, springs=springs,
                     limits=limits, load_unit=load_unit, source=source, raw=copy.deepcopy(dict(data)),
                     calibration=calibration_from_dict(data.get("calibration")))


def params_to_dict(params: VSMParams) -> dict:
    """The rig.yaml mapping of `params` (plain floats and lists, for yaml.safe_dump): geometry,
    spring (leg 1's spring as the common values, and ``legs`` with every leg's spring in full when
    they differ), limits (explicit
    actuator ranges and per-leg spring strokes), load_unit, calibration (when not ideal).
    params_from_dict(params_to_dict(p)) reproduces p exactly."""
    def floats(a):
        return np.asarray(a, dtype=float).tolist()

    common = params.springs[0]
    spring = common.to_yaml()
    if not params.has_common_spring:  # every leg in full (kappa is common)
        spring["legs"] = [{k: v for k, v in sp.to_yaml().items() if k != "kappa"} for sp in params.springs]
    lim = params.limits
    out = {
        "geometry": {"convention": params.convention, "u": floats(params.u), "base_points": floats(params.base_points),
                     "platform_points": floats(params.platform_points)},
        "spring": spring,
        "limits": {"actuator_min": floats(lim.actuator_min), "actuator_max": floats(lim.actuator_max),
                   "max_leg_force": float(lim.max_leg_force), "max_chamber_pressure": float(lim.max_chamber_pressure),
                   "spring_strokes": [float(v) for v in lim.spring_strokes],
                   "pitch_range": [float(v) for v in lim.pitch_range],
                   "roll_range": [float(v) for v in lim.roll_range]},
    }
    lu = params.load_unit
    if lu is not None:
        out["load_unit"] = {"convention": lu.convention, "u": floats(lu.u), "base_points": floats(lu.base_points),
                            "platform_points": floats(lu.platform_points),
                            "limits": {"actuator_min": floats(lu.limits.actuator_min),
                                       "actuator_max": floats(lu.limits.actuator_max),
                                       "max_leg_force": float(lu.limits.max_leg_force)}}
    if not params.calibration.is_ideal or params.calibration.metadata:
        out["calibration"] = params.calibration.to_yaml()
    return out


def load_params(path: str | os.PathLike | None = None) -> VSMParams:
    """Load and validate the rig parameters; default ``config_path('rig.yaml')``."""
    path = Path(path) if path is not None else config_path(DEFAULT_RIG_FILE)
    return params_from_dict(load_yaml(path), source=path.resolve())
