"""The identified parameters: their layout in one vector, the prior, and the rig.yaml they make.

Vector theta (SI units), 45 entries in this order (names as the report prints them):
  s{i}.{x,y,z}   9  VSM base points s_i [m] in {s}, relative to the nominal u (see below)
  b{i}.{x,y,z}   9  VSM platform points b_i [m] in {b}
  p0_{a,b}{i}    6  filling pressure of chamber a / b of leg i [Pa]
  dead_{a,b}{i}  6  dead volume of chamber a / b of leg i, V0 / (area d0) - 1 [-]
  gain{k}        5  load-cell gains, channels 1-3 the VSM legs, 4-5 the control-unit legs [-]
  offset{k}      5  load-cell offsets [N] (raw = gain * true + offset, vsm_control.model.calibration)
  angle_{pitch,roll} 2  angle-sensor offsets [rad] (raw = true + offset)
  friction{i}    3  seal friction of leg i's piston [N]

Leg vectors depend on u and s_i only through u - s_i (eq. 3.2), so u is not identifiable apart from
the base points: it stays nominal and the base points carry the difference (s_i - u is what the
fit determines; a truth is compared in that frame, see :func:`theta_of`). Area, d0 and kappa of the
springs, the control unit's geometry and the limits are the nominal file's (not identified).

Prior (config/calibration.yaml tolerances, each a uniform band -> mean, std = half-width / sqrt 3):
geometry nominal +- the attachment tolerance (base points: with u's tolerance added in quadrature),
p0 nominal +- p0 tolerance, dead volume and seal friction their band, gains 1 +- the datasheet
tolerance, offsets the tare's means +- their standard errors (the angles also +- the tare pin).
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from vsm_control.model.calibration import SensorCalibration
from vsm_control.model.params import VSMParams, params_from_dict, params_to_dict

from .settings import Tolerances

N_LEGS = 3
N_FORCE = 5
AXES = "xyz"
GROUPS = ("base", "platform", "p0", "dead_volume", "force_gain", "force_offset", "angle_offset", "seal_friction")
GROUP_SIZES = {"base": 9, "platform": 9, "p0": 6, "dead_volume": 6, "force_gain": 5, "force_offset": 5,
               "angle_offset": 2, "seal_friction": 3}
UNITS = {"base": "m", "platform": "m", "p0": "Pa", "dead_volume": "-", "force_gain": "-", "force_offset": "N",
         "angle_offset": "rad", "seal_friction": "N"}


def _names() -> tuple[list[str], list[str]]:
    names, groups = [], []
    for group, fmt in (("base", "s"), ("platform", "b")):
        for i in range(N_LEGS):
            for ax in AXES:
                names.append(f"{fmt}{i + 1}.{ax}")
                groups.append(group)
    for group, fmt in (("p0", "p0"), ("dead_volume", "dead")):
        for i in range(N_LEGS):
            for side in "ab":
                names.append(f"{fmt}_{side}{i + 1}")
                groups.append(group)
    for k in range(N_FORCE):
        names.append(f"gain{k + 1}")
        groups.append("force_gain")
    for k in range(N_FORCE):
        names.append(f"offset{k + 1}")
        groups.append("force_offset")
    names += ["angle_pitch", "angle_roll"]
    groups += ["angle_offset"] * 2
    for i in range(N_LEGS):
        names.append(f"friction{i + 1}")
        groups.append("seal_friction")
    return names, groups


NAMES, GROUP_OF = _names()
N_PARAMS = len(NAMES)
SLICES = {}
_start = 0
for _g in GROUPS:
    SLICES[_g] = slice(_start, _start + GROUP_SIZES[_g])
    _start += GROUP_SIZES[_g]
assert _start == N_PARAMS


@dataclass(frozen=True)
class Parts:
    """theta unpacked: base (3,3), platform (3,3), p0 (3,2) [a, b], dead (3,2), gain (5,), offset (5,),
    angle (2,), friction (3,)."""

    base: np.ndarray
    platform: np.ndarray
    p0: np.ndarray
    dead: np.ndarray
    gain: np.ndarray
    offset: np.ndarray
    angle: np.ndarray
    friction: np.ndarray


def unpack(theta) -> Parts:
    t = np.asarray(theta, dtype=float)
    if t.shape != (N_PARAMS,):
        raise ValueError(f"theta: must have {N_PARAMS} entries, got shape {t.shape}")
    return Parts(base=t[SLICES["base"]].reshape(3, 3), platform=t[SLICES["platform"]].reshape(3, 3),
                 p0=t[SLICES["p0"]].reshape(3, 2), dead=t[SLICES["dead_volume"]].reshape(3, 2),
                 gain=t[SLICES["force_gain"]], offset=t[SLICES["force_offset"]], angle=t[SLICES["angle_offset"]],
                 friction=t[SLICES["seal_friction"]])


def pack(base, platform, p0, dead, gain, offset, angle, friction) -> np.ndarray:
    parts = (base, platform, p0, dead, gain, offset, angle, friction)
    out = np.concatenate([np.asarray(p, dtype=float).reshape(-1) for p in parts])
    if out.shape != (N_PARAMS,):
        raise ValueError(f"pack: {out.size} values, need {N_PARAMS}")
    return out


@dataclass(frozen=True)
class TareResult:
    """Tare state readings (vsm_interfaces/Tare): mean and std of the 5 raw forces [N] and the 2 raw
    angles [rad], over `samples` readings each."""

    force_offsets: np.ndarray
    force_std: np.ndarray
    angle_offsets: np.ndarray
    angle_std: np.ndarray
    samples: int

    def __post_init__(self) -> None:
        for name, n in (("force_offsets", 5), ("force_std", 5), ("angle_offsets", 2), ("angle_std", 2)):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape != (n,) or not np.all(np.isfinite(arr)):
                raise ValueError(f"tare {name}: must be {n} finite values, got {getattr(self, name)!r}")
            object.__setattr__(self, name, arr)
        if int(self.samples) < 2:
            raise ValueError(f"tare samples: need at least 2 readings per channel, got {self.samples}")

    def to_dict(self) -> dict:
        return {"force_offsets": self.force_offsets.tolist(), "force_std": self.force_std.tolist(),
                "angle_offsets": self.angle_offsets.tolist(), "angle_std": self.angle_std.tolist(),
                "samples": int(self.samples)}


@dataclass(frozen=True)
class Prior:
    """Gaussian prior (mean, std) per parameter and hard bounds (lo, hi) of the fit."""

    mean: np.ndarray
    std: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


# smallest standard deviation a tare channel is given (a quantised, noise-free reading has std 0)
_MIN_STD = {"force_offset": 1e-3, "angle_offset": 1e-6}


def make_prior(nominal: VSMParams, tol: Tolerances, tare: TareResult) -> Prior:
    """The fit's prior from the nominal rig, the design tolerances and the tare (module docstring)."""
    sig = Tolerances.sigma
    p0_nom = np.array([[sp.p0_a, sp.p0_b] for sp in nominal.springs])
    dv_lo, dv_hi = tol.dead_volume
    fr_lo, fr_hi = tol.seal_friction
    n = math.sqrt(tare.samples)
    mean = pack(nominal.base_points, nominal.platform_points, p0_nom, np.full((3, 2), 0.5 * (dv_lo + dv_hi)),
                np.ones(5), tare.force_offsets, tare.angle_offsets, np.full(3, 0.5 * (fr_lo + fr_hi)))
    std = pack(np.full(9, math.hypot(sig(tol.attachment_points), sig(tol.u))), np.full(9, sig(tol.attachment_points)),
               p0_nom * sig(tol.p0), np.full(6, sig(0.5 * (dv_hi - dv_lo))), np.full(5, sig(tol.force_gain)),
               np.maximum(tare.force_std / n, _MIN_STD["force_offset"]),
               np.maximum(np.hypot(tare.angle_std / n, sig(tol.tare_pin)), _MIN_STD["angle_offset"]),
               np.full(3, sig(0.5 * (fr_hi - fr_lo))))
    if not np.all(std > 0.0):
        zero = [NAMES[k] for k in np.flatnonzero(~(std > 0.0))]
        raise ValueError(f"prior: tolerance zero for {zero} (calibration.yaml tolerances)")
    lower = np.full(N_PARAMS, -np.inf)
    upper = np.full(N_PARAMS, np.inf)
    lower[SLICES["p0"]] = 0.2 * p0_nom.reshape(-1)
    lower[SLICES["dead_volume"]] = 0.0          # V0 >= area d0 (d0 is the stroke)
    lower[SLICES["force_gain"]] = 0.5
    upper[SLICES["force_gain"]] = 2.0
    lower[SLICES["seal_friction"]] = 0.0
    return Prior(mean=mean, std=std, lower=lower, upper=upper)


def theta_of(params: VSMParams, calibration: SensorCalibration, u_reference=None) -> np.ndarray:
    """theta of a rig (e.g. a simulator's truth): base points expressed relative to `u_reference`
    (default the rig's own u), s_i -> s_i - u + u_reference, the frame in which the fit determines them."""
    u_ref = params.u if u_reference is None else np.asarray(u_reference, dtype=float)
    base = params.base_points - params.u + u_ref
    p0 = np.array([[sp.p0_a, sp.p0_b] for sp in params.springs])
    dead = np.array([[sp.V0_a / (sp.area * sp.d0) - 1.0, sp.V0_b / (sp.area * sp.d0) - 1.0] for sp in params.springs])
    return pack(base, params.platform_points, p0, dead, calibration.force_gain, calibration.force_offset,
                calibration.angle_offset, calibration.seal_friction)


def nominal_theta(nominal: VSMParams, tare: TareResult) -> np.ndarray:
    """theta of the nominal rig file as it stands (its geometry and springs, gains 1, no friction)
    with the tare's offsets: the model before identification."""
    cal = SensorCalibration(force_offset=tare.force_offsets, angle_offset=tare.angle_offsets)
    return theta_of(nominal, cal)


def calibration_of(theta, metadata=None) -> SensorCalibration:
    """The sensor calibration (rig.yaml ``calibration:``) of theta."""
    p = unpack(theta)
    return SensorCalibration(force_offset=p.offset, force_gain=p.gain, angle_offset=p.angle,
                             seal_friction=np.maximum(p.friction, 0.0), metadata=metadata or {})


def params_of(theta, nominal: VSMParams, metadata=None) -> VSMParams:
    """The validated rig parameters of theta: the nominal file with the identified geometry, per-leg
    springs (chamber p0 and V0) and calibration section; everything else (u, area, d0, kappa, limits,
    control unit) the nominal's."""
    p = unpack(theta)
    data = params_to_dict(nominal)
    data["geometry"]["base_points"] = p.base.tolist()
    data["geometry"]["platform_points"] = p.platform.tolist()
    legs = []
    for i, sp in enumerate(nominal.springs):
        area_d0 = sp.area * sp.d0
        legs.append({"area": float(sp.area), "d0": float(sp.d0),
                     "chamber_a": {"p0": float(p.p0[i, 0]), "V0": float(area_d0 * (1.0 + p.dead[i, 0]))},
                     "chamber_b": {"p0": float(p.p0[i, 1]), "V0": float(area_d0 * (1.0 + p.dead[i, 1]))}})
    spring = copy.deepcopy(data["spring"])
    spring.update({k: v for k, v in legs[0].items()})
    spring["legs"] = legs
    data["spring"] = spring
    data["calibration"] = calibration_of(theta, metadata).to_yaml()
    # the nominal's per-leg stroke limits stay (limits.spring_strokes: a fraction of each leg's d0)
    return params_from_dict(data)
