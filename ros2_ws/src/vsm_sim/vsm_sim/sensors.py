"""Sensor models of the VSM test rig (thesis section 5): what the rig's sensors report
for a true physical value.

Each channel group models   reading = saturate(quantize(true + offset + noise))
with white Gaussian noise of standard deviation `noise_std`, a constant `offset`, round-to-nearest
quantization to multiples of `quantum` (0 = continuous) and saturation to the measuring `range`.
Parameters come from the `sensors:` section of sim.yaml. One seeded numpy Generator feeds
all channels, so a run is reproducible from the seed.

A truth file's transducer errors (vsm_sim.truth.Imperfections: load-cell gain and offset, angle
offset) come before this model: `transduced(rig, imperfections)` is what perfect electronics would
read of the rig's true state, and the noise model reads that,
    reading = saturate(quantize(gain * true + truth offset + sim.yaml offset + noise)),
so the truth's offsets add to sim.yaml's (which stay the generic sensor model, zero by default).
Without sim.yaml's sensor model (no --sensor-noise) the devices report `transduced(...)` itself.

Sensor groups (units SI, frames as in vsm_sim.rig_interface):
  leg_force                 3 VSM leg load cells [N], sign of eq. 3.17 (positive = leg pushes)
  load_unit_force           2 load-unit leg load cells [N]
  angle                     2 inductive absolute angle sensors on the ring and plate axes,
                            [beta, gamma] [rad]
  vsm_drive_position        3 spindle drive encoders, actuator coordinate q_a [m]
  load_unit_drive_position  2 load-unit drive encoders, leg lengths [m]
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

#: sensor group name -> number of channels
SENSOR_CHANNELS: dict[str, int] = {
    "leg_force": 3,
    "load_unit_force": 2,
    "angle": 2,
    "vsm_drive_position": 3,
    "load_unit_drive_position": 2,
}


@dataclass(frozen=True)
class SensorSpec:
    """Error model of one group of identical channels (units of the measured quantity)."""

    noise_std: float
    offset: tuple[float, ...]
    quantum: float
    range: tuple[float, float] | None

    @classmethod
    def from_mapping(cls, name: str, n_channels: int, cfg: Mapping) -> "SensorSpec":
        """Build and check a spec from its config mapping; ValueError names the bad field."""
        try:
            noise_std = float(cfg["noise_std"])
            quantum = float(cfg["quantum"])
            offset_cfg = cfg["offset"]
            range_cfg = cfg.get("range")
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"sensor '{name}': missing or malformed field ({exc})") from exc
        if not (math.isfinite(noise_std) and noise_std >= 0.0):
            raise ValueError(f"sensor '{name}': noise_std must be finite and >= 0, got {noise_std}")
        if not (math.isfinite(quantum) and quantum >= 0.0):
            raise ValueError(f"sensor '{name}': quantum must be finite and >= 0, got {quantum}")
        offset = np.broadcast_to(np.asarray(offset_cfg, dtype=float), (n_channels,))
        if not np.all(np.isfinite(offset)):
            raise ValueError(f"sensor '{name}': offset must be finite, got {offset_cfg}")
        rng: tuple[float, float] | None = None
        if range_cfg is not None:
            lo, hi = (float(v) for v in range_cfg)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"sensor '{name}': range must be [min, max] with min < max, got {range_cfg}")
            rng = (lo, hi)
        return cls(noise_std=noise_std, offset=tuple(float(v) for v in offset), quantum=quantum, range=rng)


class SensorChannels:
    """A group of `n` channels sharing one SensorSpec and the suite's random generator."""

    def __init__(self, name: str, spec: SensorSpec, rng: np.random.Generator):
        self.name = name
        self.spec = spec
        self._rng = rng
        self._offset = np.asarray(spec.offset, dtype=float)

    @property
    def n_channels(self) -> int:
        return self._offset.size

    def measure(self, true_value) -> np.ndarray:
        """Reading of the true value(s) (shape (n,)); ValueError on wrong shape or non-finite input."""
        true = np.asarray(true_value, dtype=float)
        if true.shape != self._offset.shape:
            raise ValueError(f"sensor '{self.name}': expected shape {self._offset.shape}, got {true.shape}")
        if not np.all(np.isfinite(true)):
            raise ValueError(f"sensor '{self.name}': true value is not finite: {true}")
        reading = true + self._offset
        if self.spec.noise_std > 0.0:
            reading = reading + self._rng.normal(0.0, self.spec.noise_std, size=reading.shape)
        if self.spec.quantum > 0.0:
            reading = np.round(reading / self.spec.quantum) * self.spec.quantum
        if self.spec.range is not None:
            reading = np.clip(reading, self.spec.range[0], self.spec.range[1])
        return reading

    def measure_one(self, index: int, true_value: float) -> float:
        """Reading of channel `index` alone (plain floats; for per-channel callers like SimRig)."""
        if not 0 <= index < self._offset.size:
            raise ValueError(f"sensor '{self.name}': channel index {index} out of range 0..{self._offset.size - 1}")
        v = float(true_value)
        if not math.isfinite(v):
            raise ValueError(f"sensor '{self.name}': true value is not finite: {v}")
        reading = v + float(self._offset[index])
        if self.spec.noise_std > 0.0:
            reading += float(self._rng.normal(0.0, self.spec.noise_std))
        if self.spec.quantum > 0.0:
            reading = round(reading / self.spec.quantum) * self.spec.quantum
        if self.spec.range is not None:
            reading = min(max(reading, self.spec.range[0]), self.spec.range[1])
        return reading


@dataclass(frozen=True)
class SensorReadings:
    """One sample of every rig sensor (SI units, see module docstring)."""

    leg_forces: np.ndarray            # (3,) [N]
    load_unit_forces: np.ndarray      # (2,) [N]
    pose: np.ndarray                  # (2,) [beta, gamma] [rad]
    actuator_positions: np.ndarray    # (3,) q_a [m]
    load_unit_positions: np.ndarray   # (2,) [m]


class RigSensors:
    """All sensors of the rig, configured from the `sensors:` section of sim.yaml (vsm_sim.sim_config)."""

    def __init__(self, sensors_cfg: Mapping, seed: int | None = None):
        if "seed" not in sensors_cfg and seed is None:
            raise ValueError("sensors config needs a 'seed' (or pass seed=...)")
        self.seed = int(sensors_cfg["seed"] if seed is None else seed)
        self._rng = np.random.default_rng(self.seed)
        self.channels: dict[str, SensorChannels] = {}
        for name, n in SENSOR_CHANNELS.items():
            if name not in sensors_cfg:
                raise ValueError(f"sensors config lacks group '{name}'")
            spec = SensorSpec.from_mapping(name, n, sensors_cfg[name])
            self.channels[name] = SensorChannels(name, spec, self._rng)

    @classmethod
    def from_file(cls, path=None, seed: int | None = None) -> "RigSensors":
        """Sensors from sim.yaml (or `path`)."""
        from vsm_sim.sim_config import load_sim_config

        return cls(load_sim_config(path)["sensors"], seed=seed)

    def leg_forces(self, true_forces) -> np.ndarray:
        return self.channels["leg_force"].measure(true_forces)

    def load_unit_forces(self, true_forces) -> np.ndarray:
        return self.channels["load_unit_force"].measure(true_forces)

    def pose(self, true_pose) -> np.ndarray:
        return self.channels["angle"].measure(true_pose)

    def actuator_positions(self, true_positions) -> np.ndarray:
        return self.channels["vsm_drive_position"].measure(true_positions)

    def load_unit_positions(self, true_positions) -> np.ndarray:
        return self.channels["load_unit_drive_position"].measure(true_positions)

    def measure(self, group: str, index: int, true_value: float) -> float:
        """One channel of one group, e.g. measure('leg_force', 2, 31.4) -> N (see SENSOR_CHANNELS)."""
        if group not in self.channels:
            raise ValueError(f"unknown sensor group {group!r}; known: {sorted(self.channels)}")
        return self.channels[group].measure_one(index, true_value)

    def read(self, rig) -> SensorReadings:
        """Sample every sensor from a RigModel's true state."""
        return SensorReadings(
            leg_forces=self.leg_forces(rig.leg_forces),
            load_unit_forces=self.load_unit_forces(rig.load_unit_forces),
            pose=self.pose(rig.pose),
            actuator_positions=self.actuator_positions(rig.actuator_positions),
            load_unit_positions=self.load_unit_positions(rig.load_unit_positions),
        )


def transduced(rig, imperfections) -> SensorReadings:
    """The rig's true state through the truth's transducers (vsm_sim.truth.Imperfections), no noise:
    leg forces g_i F_i + o_i (VSM legs: channels 0..2, load-unit legs: 3..4), pose + angle offset;
    positions unchanged (encoder offsets are the drives' own, vsm_sim.devices.drive)."""
    gain = imperfections.force_gain
    offset = imperfections.force_offset
    legs = [gain[i] * float(f) + offset[i] for i, f in enumerate(rig.leg_forces)]
    lu = [gain[3 + j] * float(f) + offset[3 + j] for j, f in enumerate(rig.load_unit_forces)]
    pose = [float(x) + o for x, o in zip(rig.pose, imperfections.angle_offset)]
    return SensorReadings(leg_forces=np.array(legs), load_unit_forces=np.array(lu), pose=np.array(pose),
                          actuator_positions=np.asarray(rig.actuator_positions, dtype=float),
                          load_unit_positions=np.asarray(rig.load_unit_positions, dtype=float))
