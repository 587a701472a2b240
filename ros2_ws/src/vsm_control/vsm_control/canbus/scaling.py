"""SI <-> device count conversion of the rig's PDO values (scales from config/can_bus.yaml).

  position   [m]  = counts * position_scale              (0x607A / 0x6064, INTEGER32)
  leg force  [N]  = per mille * rated_force / 1000        (0x6071 / 0x6077, INTEGER16, CiA 402 torque)
  sensor     [SI] = counts * 10^-decimal_digits           (CiA 404 0x7130 with 0x6132)

Conversions to counts round to the nearest count and raise when the value does not fit the
object's integer range: a value is never wrapped or silently saturated on its way to a device.
"""
from __future__ import annotations

import math

from .errors import CanBusError

INT16_RANGE = (-(1 << 15), (1 << 15) - 1)
INT32_RANGE = (-(1 << 31), (1 << 31) - 1)


class ScalingError(CanBusError, ValueError):
    """An SI value that cannot be represented in the device's integer object."""


def to_counts(value: float, si_per_count: float, int_range: tuple[int, int] = INT32_RANGE) -> int:
    if not math.isfinite(value):
        raise ScalingError(f"non-finite value {value!r}")
    counts = round(value / si_per_count)
    if not int_range[0] <= counts <= int_range[1]:
        raise ScalingError(f"{value!r} is {counts} counts at {si_per_count:g}/count, outside {int_range}")
    return counts


def from_counts(counts: int, si_per_count: float) -> float:
    return counts * si_per_count


def sensor_counts_saturated(value: float, si_per_count: float,
                            int_range: tuple[int, int] = INT16_RANGE) -> tuple[int, bool]:
    """Device side (measuring module ADC): counts clamped to the range, plus an overrange flag."""
    if not math.isfinite(value):
        return 0, True
    counts = round(value / si_per_count)
    if counts < int_range[0]:
        return int_range[0], True
    if counts > int_range[1]:
        return int_range[1], True
    return counts, False
