"""Tare and zeroing of the sensors (service vsm/tare, vsm_interfaces/Tare): raw readings averaged in
the driver's TARE state. It moves nothing.

The tare state is the rig in its workshop fixtures (springs vented and control-unit legs detached:
every leg force truly zero; the ankle pinned at its mechanical zero pose: pitch = roll = 0) with every
drive off (driver.states TARE, entered and left explicitly by vsm/tare_state). There the raw reading
of each channel is its sensor's offset (sensor laws of vsm_control.model.calibration:
raw = gain * true + offset for the 5 load cells, raw = true + offset for the 2 angle sensors), so

    offset_k = mean of N raw readings,   std_k = their sample standard deviation,

and the offset's own uncertainty is std_k / sqrt(N). The readings are the raw ones (before the rig
file's calibration, driver.corrections), one per measuring-module sample (a cycle without a new
sample adds nothing). A channel noisier than driver.yaml tare.max_force_std / max_angle_std means
the rig is not at rest: refused. Units N, rad.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .safety import Measurement, SafetyLimits

N_FORCES = 5      # 3 VSM legs, then the 2 control-unit legs
N_ANGLES = 2      # pitch, roll


class TareRefused(ValueError):
    """A Tare request that cannot be carried out; the message is the reason."""


class TareSampler:
    """Raw readings collected by the cycle (cycle thread, lock held): forces (5) then angles (2)."""

    def __init__(self, samples: int):
        self.wanted = int(samples)
        self.rows: list[tuple[float, ...]] = []

    @property
    def full(self) -> bool:
        return len(self.rows) >= self.wanted

    def add(self, raw: Measurement) -> None:
        if not self.full:
            self.rows.append(tuple(float(v) for v in raw.leg_forces) + tuple(float(v) for v in raw.load_forces)
                             + tuple(float(v) for v in raw.pose))


@dataclass(frozen=True)
class TareResult:
    force_offsets: tuple[float, ...]     # (5,) [N] NaN where not asked
    force_std: tuple[float, ...]         # (5,) [N]
    angle_offsets: tuple[float, float]   # [rad] pitch, roll
    angle_std: tuple[float, float]       # [rad]
    samples: int

    def describe(self) -> str:
        def fmt(values, unit, digits):
            return "[" + ", ".join("nan" if math.isnan(v) else f"{v:.{digits}f}" for v in values) + f"] {unit}"
        return (f"tare of {self.samples} samples: force offsets {fmt(self.force_offsets, 'N', 3)} "
                f"(std {fmt(self.force_std, 'N', 3)}), angle offsets {fmt(self.angle_offsets, 'rad', 6)} "
                f"(std {fmt(self.angle_std, 'rad', 6)})")


def requested_samples(samples: int, limits: SafetyLimits) -> int:
    """The samples a request asks for (0: the configured default); TareRefused beyond the bounds."""
    n = limits.tare_samples if samples == 0 else int(samples)
    if not 2 <= n <= limits.tare_max_samples:
        raise TareRefused(f"samples = {samples}: must be 0 (default {limits.tare_samples}) "
                          f"or 2..{limits.tare_max_samples}")
    return n


def tare_statistics(rows, forces: bool, angles: bool, limits: SafetyLimits) -> TareResult:
    """Mean and sample std of each asked channel over `rows` (TareSampler.rows); TareRefused when a
    channel is noisier than the rig at rest can be, or a reading is not finite."""
    data = np.asarray(rows, dtype=float)
    if data.ndim != 2 or data.shape[0] < 2 or data.shape[1] != N_FORCES + N_ANGLES:
        raise TareRefused(f"too few readings ({len(rows)}) of the {N_FORCES} force and {N_ANGLES} angle channels")
    if not np.all(np.isfinite(data)):
        raise TareRefused("non-finite raw reading in the tare window")
    mean, std = data.mean(axis=0), data.std(axis=0, ddof=1)
    nan = math.nan
    f_mean = tuple(float(v) for v in mean[:N_FORCES]) if forces else (nan,) * N_FORCES
    f_std = tuple(float(v) for v in std[:N_FORCES]) if forces else (nan,) * N_FORCES
    a_mean = tuple(float(v) for v in mean[N_FORCES:]) if angles else (nan, nan)
    a_std = tuple(float(v) for v in std[N_FORCES:]) if angles else (nan, nan)
    if forces and max(f_std) > limits.tare_max_force_std:
        k = int(np.argmax(std[:N_FORCES]))
        raise TareRefused(f"force channel {k + 1} std {std[k]:.2f} N above {limits.tare_max_force_std:g} N: "
                          "the rig is not at rest in its tare state")
    if angles and max(a_std) > limits.tare_max_angle_std:
        raise TareRefused(f"angle std {max(a_std):.5f} rad above {limits.tare_max_angle_std:g} rad: "
                          "the ankle is not pinned at rest")
    return TareResult(f_mean, f_std, a_mean, a_std, int(data.shape[0]))
