"""The identification experiment's recordings: one row per RigState-like sample, raw sensor values.

Columns (SI units; raw = what the sensors report, no calibration applied):
  time (N,) [s]; actuator_positions (N,3) homed encoder q_a [m]; actuator_velocities (N,3) [m/s];
  pose (N,2) raw [pitch, roll] angle readings [rad]; forces (N,5) raw load-cell readings [N]
  (VSM legs 1-3, control-unit legs 1-2; positive = the leg pushes, eq. 3.17);
  segment (N,) which recorded motion the row belongs to; sweep_leg (N,) the VSM leg (0..2) whose
  actuator sweeps in that motion, -1 for none.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

_SHAPES = {"time": (), "actuator_positions": (3,), "actuator_velocities": (3,), "pose": (2,), "forces": (5,),
           "segment": (), "sweep_leg": ()}


@dataclass(frozen=True, eq=False)
class Samples:
    time: np.ndarray
    actuator_positions: np.ndarray
    actuator_velocities: np.ndarray
    pose: np.ndarray
    forces: np.ndarray
    segment: np.ndarray
    sweep_leg: np.ndarray

    def __post_init__(self) -> None:
        n = None
        for f in fields(self):
            dtype = int if f.name in ("segment", "sweep_leg") else float
            arr = np.asarray(getattr(self, f.name), dtype=dtype)
            if arr.ndim == 1 and _SHAPES[f.name] != () and arr.size == 0:
                arr = arr.reshape(0, *_SHAPES[f.name])
            if arr.shape[1:] != _SHAPES[f.name]:
                raise ValueError(f"samples.{f.name}: rows of shape {_SHAPES[f.name]}, got {arr.shape}")
            if n is None:
                n = arr.shape[0]
            elif arr.shape[0] != n:
                raise ValueError(f"samples.{f.name}: {arr.shape[0]} rows, the others have {n}")
            if dtype is float and not np.all(np.isfinite(arr)):
                raise ValueError(f"samples.{f.name}: non-finite values")
            object.__setattr__(self, f.name, arr)

    def __len__(self) -> int:
        return int(self.time.shape[0])

    def select(self, mask) -> "Samples":
        return Samples(**{f.name: getattr(self, f.name)[mask] for f in fields(self)})

    def save(self, path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, **{f.name: getattr(self, f.name) for f in fields(self)})
        return path

    @classmethod
    def load(cls, path) -> "Samples":
        with np.load(path) as data:
            return cls(**{f.name: data[f.name] for f in fields(cls)})

    @classmethod
    def concatenate(cls, parts) -> "Samples":
        parts = list(parts)
        if not parts:
            return SampleBuffer().freeze()
        return cls(**{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(cls)})


class SampleBuffer:
    """Rows appended one at a time by an executor, frozen into Samples."""

    def __init__(self):
        self._rows: list[tuple] = []

    def append(self, time: float, actuator_positions, actuator_velocities, pose, forces, segment: int,
               sweep_leg: int) -> None:
        self._rows.append((float(time), tuple(float(v) for v in actuator_positions),
                           tuple(float(v) for v in actuator_velocities), tuple(float(v) for v in pose),
                           tuple(float(v) for v in forces), int(segment), int(sweep_leg)))

    def __len__(self) -> int:
        return len(self._rows)

    def freeze(self) -> Samples:
        cols = list(zip(*self._rows)) if self._rows else [[] for _ in _SHAPES]
        return Samples(*[np.array(c) for c in cols])
