"""config/calibration.yaml, typed and validated (the identification's tolerances, experiment and fit).

SI units. Errors are vsm_control.config.ConfigError naming the field, e.g.
``experiment.sweep_speed: must be > 0, got 0``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

from vsm_control.config import ConfigError, config_path, integer, interval, load_yaml, number, require

CALIBRATION_FILE = "calibration.yaml"


def _num(section: Mapping, key: str, where: str, **kw) -> float:
    return number(require(section, key, where), f"{where}.{key}", **kw)


def _band(section: Mapping, key: str, where: str) -> tuple[float, float]:
    lo, hi = interval(require(section, key, where), f"{where}.{key}")
    if lo < 0.0:
        raise ConfigError(f"{where}.{key}: must be >= 0, got {[lo, hi]}")
    return lo, hi


def _angles(section: Mapping, key: str, where: str) -> tuple[float, ...]:
    values = require(section, key, where)
    if not isinstance(values, (list, tuple)) or not values:
        raise ConfigError(f"{where}.{key}: must be a non-empty list of angles [rad], got {values!r}")
    return tuple(number(v, f"{where}.{key}[{i}]") for i, v in enumerate(values))


@dataclass(frozen=True)
class Tolerances:
    """Design tolerances = the fit's prior (see config/calibration.yaml). Bands are [lo, hi]."""

    attachment_points: float      # [m] +- per component
    u: float                      # [m] +- per component
    p0: float                     # [-] relative +-
    dead_volume: tuple[float, float]   # [-] band of V0 / (A d0) - 1
    seal_friction: tuple[float, float]  # [N] band
    force_gain: float             # [-] relative +-
    tare_pin: float               # [rad] +-

    @staticmethod
    def sigma(half_width: float) -> float:
        """Standard deviation of a uniform band of this half-width."""
        return half_width / math.sqrt(3.0)


@dataclass(frozen=True)
class ExperimentSettings:
    pitch: tuple[float, ...]      # [rad]
    roll: tuple[float, ...]       # [rad]
    sweep_speed: float            # [m/s]
    move_speed: float             # [m/s]
    stop_force: float             # [N]
    stop_lead_time: float         # [s]
    max_deflection: float         # [-] of d0
    settle_time: float            # [s]
    min_piston_speed: float       # [m/s]
    tare_samples: int
    sample_period: float          # [s]
    balance_tolerance: float      # [Nm] the load-cell guard's allowance
    balance_relative: float       # [-] of the legs' summed torque magnitudes
    balance_samples: int          # consecutive samples beyond it before the experiment aborts


@dataclass(frozen=True)
class FitSettings:
    """The least-squares fit (vsm_control.calibration.fit)."""

    max_iterations: int           # Levenberg-Marquardt iterations per pass
    passes: int                   # passes, each with the noise model re-evaluated at the last result
    identified_fraction: float    # [-] data share of a parameter's information to call it identified


@dataclass(frozen=True)
class CalibrationSettings:
    tolerances: Tolerances
    experiment: ExperimentSettings
    fit: FitSettings
    plausibility_force_tolerance: float   # [N] the driver's cross-check during the experiment
    source: Path | None = None


# field -> reader of each section (the dataclass field order is the file's)
_TOLERANCES = {"attachment_points": "nonneg", "u": "nonneg", "p0": "nonneg", "dead_volume": "band",
               "seal_friction": "band", "force_gain": "nonneg", "tare_pin": "nonneg"}
_EXPERIMENT = {"pitch": "angles", "roll": "angles", "sweep_speed": "positive", "move_speed": "positive",
               "stop_force": "positive", "stop_lead_time": "nonneg", "max_deflection": "positive",
               "settle_time": "nonneg", "min_piston_speed": "positive", "tare_samples": ("int", 2, None),
               "sample_period": "positive", "balance_tolerance": "positive", "balance_relative": "nonneg",
               "balance_samples": ("int", 1, None)}
_FIT = {"max_iterations": ("int", 1, None), "passes": ("int", 1, 5), "identified_fraction": "positive"}


def _section(data: Mapping, where: str, spec: dict) -> dict:
    out = {}
    for key, kind in spec.items():
        if kind == "band":
            out[key] = _band(data, key, where)
        elif kind == "angles":
            out[key] = _angles(data, key, where)
        elif isinstance(kind, tuple):
            out[key] = integer(require(data, key, where), f"{where}.{key}", lo=kind[1], hi=kind[2])
        else:
            out[key] = _num(data, key, where, **{kind: True})
    return out


def settings_from_dict(data: Mapping, source: Path | None = None) -> CalibrationSettings:
    tol, exp, fit, drv = (require(data, k, "calibration") for k in ("tolerances", "experiment", "fit", "driver"))
    tolerances = Tolerances(**_section(tol, "tolerances", _TOLERANCES))
    experiment = ExperimentSettings(**_section(exp, "experiment", _EXPERIMENT))
    if not experiment.max_deflection < 1.0:
        raise ConfigError(f"experiment.max_deflection: must be < 1 (of d0), got {experiment.max_deflection}")
    if not experiment.min_piston_speed < experiment.sweep_speed:
        raise ConfigError("experiment.min_piston_speed: must be below experiment.sweep_speed")
    fit_settings = FitSettings(**_section(fit, "fit", _FIT))
    if not fit_settings.identified_fraction < 1.0:
        raise ConfigError("fit.identified_fraction: must be < 1")
    return CalibrationSettings(tolerances, experiment, fit_settings,
                               _num(drv, "plausibility_force_tolerance", "driver", positive=True), source)


def load_settings(path=None) -> CalibrationSettings:
    """Settings from config/calibration.yaml (or `path`)."""
    path = Path(path) if path is not None else config_path(CALIBRATION_FILE)
    return settings_from_dict(load_yaml(path), source=path)
