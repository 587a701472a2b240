"""What the cycle reports to the ROS side: a snapshot of its latest values (DriverCycle.snapshot()),
built on request under the cycle's lock. Units SI; drive order: 3 VSM drives, then the 2 load-unit drives.
The measurement is the calibrated one (driver.corrections); raw readings only reach the Tare service."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .safety import Measurement, SpringEstimate
from .states import DriverState


@dataclass(frozen=True)
class DriveStatus:
    name: str
    node_id: int
    state: str
    statusword: int
    last_emcy_code: int
    position: float              # [m]
    velocity: float              # [m/s]
    target: float                # [m] or [N] in force mode
    heartbeat_age: float         # [s]
    mode: int


@dataclass(frozen=True)
class CycleSnapshot:
    """What the ROS side publishes; built on request from the cycle's latest values."""

    stamp: float                          # monotonic time of the cycle
    cycle_counter: int
    state: DriverState
    fault_reason: str
    enabled: bool
    holding: bool
    measurement: Measurement | None
    spring: SpringEstimate | None
    actuator_velocities: np.ndarray
    drives: tuple[DriveStatus, ...]
    load_mode: str
    complete_fraction: float
    incomplete_cycles: int
    cycles: int
    overruns: int
    sensor_age: float                     # [s] age of the oldest measuring-module TPDO
    heartbeat_ages: dict[str, float]
    emcy: dict[str, str]
    error_frames_recent: int
    error_frames_total: int
    send_errors: int
    bus_load: float
    warnings: tuple[str, ...] = ()
    homed: tuple[bool, ...] = ()          # per drive: its position is referenced (absolute, or homed)
    #: the cycle thread's CPU time per cycle: (median [us], p99 [us], p99 / period) (driver.cycle_stats)
    cycle_cpu: tuple[float, float, float] = (float("nan"),) * 3
    sched_policy: str = ""                # the cycle thread's policy in force, e.g. "SCHED_FIFO 50"
    soft_clamps: tuple[str, ...] = ()     # what the soft limits hold now: 'vsm_leg_2 force', 'pose roll', ...
    soft_reason: str = ""                 # the same with the predicted values and limits
    soft_clamp_cycles: int = 0            # cycles with a soft-limit clamp since the driver started
