"""config/stiffness_experiment.yaml, typed and validated (vsm_bringup.experiment).

Errors are vsm_control.config.ConfigError naming the field, e.g. ``grid.pitch: must be a non-empty
list of numbers``. SI units. What depends on the rig (poses in its work range, a preload its limits
admit) is checked against the rig file by vsm_bringup.experiment.plan.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

from vsm_control.config import ConfigError, config_path, integer, load_yaml, number, require

EXPERIMENT_FILE = "stiffness_experiment.yaml"


def _values(section: Mapping, key: str, where: str) -> tuple[float, ...]:
    values = require(section, key, where)
    if not isinstance(values, (list, tuple)) or not values:
        raise ConfigError(f"{where}.{key}: must be a non-empty list of numbers, got {values!r}")
    out = tuple(number(v, f"{where}.{key}[{i}]") for i, v in enumerate(values))
    if len(set(out)) != len(out):
        raise ConfigError(f"{where}.{key}: repeated values {list(out)}")
    return out


def _num(section: Mapping, key: str, where: str, **kw) -> float:
    return number(require(section, key, where), f"{where}.{key}", **kw)


def _section(data: Mapping, key: str) -> Mapping:
    section = require(data, key, "stiffness experiment")
    if not isinstance(section, Mapping):
        raise ConfigError(f"{key}: must be a mapping, got {section!r}")
    return section


@dataclass(frozen=True)
class ExperimentSettings:
    pitch: tuple[float, ...]        # [rad]
    roll: tuple[float, ...]         # [rad]
    preload: tuple[float, ...]      # [N]
    deflection: float               # [rad] target deflection of a step
    min_torque: float               # [Nm]
    max_torque: float               # [Nm]
    pattern: np.ndarray             # (m, 2) multipliers of the torque steps
    move_speed: float               # [m/s]
    settle_time: float              # [s]
    average_time: float             # [s]
    arrival_tolerance: float        # [m]
    sdo_response_timeout: float     # [s] the simulated rig's bus (runner.bus_config_overlay)
    startup_attempts: int           # sessions started before a driver that does not come up is final
    model_tolerance: float          # [-]
    truth_tolerance: float          # [-]
    source: Path | None = None

    def grid(self) -> list[tuple[float, float, float]]:
        """(pitch, roll, preload) of every grid point, pitch slowest."""
        return [(p, r, s) for p in self.pitch for r in self.roll for s in self.preload]


def _pattern(section: Mapping) -> np.ndarray:
    raw = require(section, "pattern", "steps")
    try:
        pattern = np.array(raw, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"steps.pattern: must be a list of [pitch, roll] multipliers, got {raw!r}") from None
    if pattern.ndim != 2 or pattern.shape[1] != 2 or not np.all(np.isfinite(pattern)):
        raise ConfigError(f"steps.pattern: must be a list of [pitch, roll] multipliers, got {raw!r}")
    if np.any(np.abs(pattern) > 1.0):
        raise ConfigError("steps.pattern: multipliers must lie in [-1, 1] (the step size is steps.max_torque at most)")
    if len(pattern) < 4 or np.linalg.matrix_rank(pattern - pattern.mean(axis=0)) < 2:
        raise ConfigError("steps.pattern: needs at least 4 holds whose torques span both axes (K has 3 entries "
                          "and the unloaded pose 2)")
    return pattern


def settings_from_mapping(data: Mapping, source: Path | None = None) -> ExperimentSettings:
    if not isinstance(data, Mapping):
        raise ConfigError(f"stiffness experiment: the file must hold a mapping, got {type(data).__name__}")
    grid, steps, timing, report = (_section(data, k) for k in ("grid", "steps", "timing", "report"))
    min_torque = _num(steps, "min_torque", "steps", positive=True)
    max_torque = _num(steps, "max_torque", "steps", positive=True)
    if min_torque > max_torque:
        raise ConfigError(f"steps.min_torque {min_torque} Nm > steps.max_torque {max_torque} Nm")
    deflection = _num(steps, "deflection", "steps", positive=True)
    if deflection > 0.02:
        raise ConfigError(f"steps.deflection: {deflection} rad is not a small step (at most 0.02 rad)")
    return ExperimentSettings(
        pitch=_values(grid, "pitch", "grid"), roll=_values(grid, "roll", "grid"),
        preload=_values(grid, "preload", "grid"),
        deflection=deflection, min_torque=min_torque, max_torque=max_torque, pattern=_pattern(steps),
        move_speed=_num(timing, "move_speed", "timing", positive=True),
        settle_time=_num(timing, "settle_time", "timing", positive=True),
        average_time=_num(timing, "average_time", "timing", positive=True),
        arrival_tolerance=_num(timing, "arrival_tolerance", "timing", positive=True),
        sdo_response_timeout=_num(timing, "sdo_response_timeout", "timing", positive=True),
        startup_attempts=integer(require(timing, "startup_attempts", "timing"), "timing.startup_attempts", lo=1, hi=10),
        model_tolerance=_num(report, "model_tolerance", "report", positive=True),
        truth_tolerance=_num(report, "truth_tolerance", "report", positive=True),
        source=source)


def load_settings(path=None) -> ExperimentSettings:
    """The experiment's settings from `path` (default config/stiffness_experiment.yaml)."""
    path = Path(path) if path is not None else config_path(EXPERIMENT_FILE)
    return settings_from_mapping(load_yaml(path), source=path)
