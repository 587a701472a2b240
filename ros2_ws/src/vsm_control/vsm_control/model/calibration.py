"""Sensor calibration of the rig (rig.yaml ``calibration:``, written by a calibration tool).

Sensor laws (what the calibration identifies), per channel:
  forces: raw = gain * true + offset [N], channels 0..2 the VSM leg load cells (legs 1..3),
          3..4 the two load-unit legs; true = leg force, positive = the leg pushes (eq. 3.17);
  angles: raw = true + offset [rad], channels [pitch beta, roll gamma] of the pose.
seal_friction (3,) [N]: identified Coulomb friction of each VSM leg's piston (model data, not a
sensor correction). Everything else under ``calibration:`` (std, residuals, source, date, ...) is
kept as ``metadata``, not interpreted. Absent section = ideal sensors (gain 1, offsets 0, no friction).

The simulator's truth files may carry a top-level ``imperfections:`` section; the model accepts
and ignores it (the controller and driver never read the truth).
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from vsm_control.config import ConfigError, array as _array

N_FORCE_CHANNELS = 5   # 3 VSM legs, then 2 load-unit legs
N_ANGLE_CHANNELS = 2   # pitch, roll
_FIELDS = ("force_offset", "force_gain", "angle_offset", "seal_friction")


def _frozen(values) -> tuple:
    return tuple(float(v) for v in values)


@dataclass(frozen=True)
class SensorCalibration:
    """Calibration of the force and angle sensors (see the module docstring for the laws).

    force_offset (5,) [N], force_gain (5,) [-] (> 0), angle_offset (2,) [rad], seal_friction (3,)
    [N] (>= 0), metadata: the section's other keys (not interpreted). Ideal by default."""

    force_offset: tuple = (0.0,) * N_FORCE_CHANNELS
    force_gain: tuple = (1.0,) * N_FORCE_CHANNELS
    angle_offset: tuple = (0.0,) * N_ANGLE_CHANNELS
    seal_friction: tuple = (0.0, 0.0, 0.0)
    metadata: Mapping = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        for name, n in (("force_offset", N_FORCE_CHANNELS), ("force_gain", N_FORCE_CHANNELS),
                        ("angle_offset", N_ANGLE_CHANNELS), ("seal_friction", 3)):
            object.__setattr__(self, name, _frozen(_array(getattr(self, name), f"calibration.{name}", (n,))))
        if not all(g > 0.0 for g in self.force_gain):
            raise ConfigError(f"calibration.force_gain: must be > 0, got {list(self.force_gain)}")
        if not all(f >= 0.0 for f in self.seal_friction):
            raise ConfigError(f"calibration.seal_friction: must be >= 0, got {list(self.seal_friction)}")
        object.__setattr__(self, "metadata", copy.deepcopy(dict(self.metadata)))

    @property
    def is_ideal(self) -> bool:
        return self == SensorCalibration()

    # ---- the sensor laws and their inverses (vectorised over leading axes) --------------------
    def correct_forces(self, raw) -> np.ndarray:
        """True forces (..., 5) [N] from raw readings (..., 5): (raw - offset) / gain."""
        raw = _channels(raw, N_FORCE_CHANNELS, "forces")
        return (raw - np.array(self.force_offset)) / np.array(self.force_gain)

    def sensor_forces(self, true) -> np.ndarray:
        """Raw readings (..., 5) [N] the sensors give for true forces (..., 5): gain * true + offset."""
        true = _channels(true, N_FORCE_CHANNELS, "forces")
        return np.array(self.force_gain) * true + np.array(self.force_offset)

    def correct_pose(self, raw) -> np.ndarray:
        """True pose (..., 2) [rad] from raw angle readings (..., 2): raw - offset."""
        return _channels(raw, N_ANGLE_CHANNELS, "pose") - np.array(self.angle_offset)

    def sensor_pose(self, true) -> np.ndarray:
        """Raw angle readings (..., 2) [rad] for the true pose (..., 2): true + offset."""
        return _channels(true, N_ANGLE_CHANNELS, "pose") + np.array(self.angle_offset)

    def to_yaml(self) -> dict:
        """The rig.yaml ``calibration:`` mapping (metadata keys kept)."""
        out = copy.deepcopy(dict(self.metadata))
        for name in _FIELDS:
            out[name] = list(getattr(self, name))
        return out


def _channels(values, n: int, name: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.ndim == 0 or arr.shape[-1] != n:
        raise ValueError(f"{name}: last axis must have {n} channels, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: must be finite, got {values!r}")
    return arr


def calibration_from_dict(data: Any) -> SensorCalibration:
    """SensorCalibration from the ``calibration:`` mapping (None: ideal)."""
    if data is None:
        return SensorCalibration()
    if not isinstance(data, Mapping):
        raise ConfigError("calibration: must be a mapping")
    known = {name: data[name] for name in _FIELDS if name in data}
    metadata = {k: v for k, v in data.items() if k not in _FIELDS}
    return SensorCalibration(**known, metadata=metadata)
