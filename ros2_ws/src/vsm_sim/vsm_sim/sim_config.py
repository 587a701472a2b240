"""The simulator's own parameters: ros2_ws/src/vsm_sim/config/sim.yaml, typed and validated.

Geometry and the spring law are not here (config/rig.yaml, vsm_control.model; a truth file for the
simulated rig's own, vsm_sim.truth). sim.yaml holds what the simulator adds on top: inertia,
damping, servo dynamics, chamber model, seal-friction smoothing, integrator, sensors. SI units.

The file is found by vsm_control.config.config_path("sim.yaml", package="vsm_sim"): the overlay
$VSM_CONFIG_DIR first, then the installed share/vsm_sim/config, then the package's source config/.
Errors are vsm_control.config.ConfigError (a ValueError) naming the field, e.g.
``vsm_drives.velocity_limit: must be > 0, got 0``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

from vsm_control.config import ConfigError, array, config_path, load_yaml, require, section_number

SIM_PACKAGE = "vsm_sim"
SIM_CONFIG_FILE = "sim.yaml"


def sim_config_path() -> Path:
    """Path of sim.yaml (resolved by vsm_control.config, see the module docstring)."""
    return Path(config_path(SIM_CONFIG_FILE, package=SIM_PACKAGE))


def load_sim_config(path=None) -> dict:
    """The raw mapping of sim.yaml (or `path`)."""
    return load_yaml(Path(path) if path is not None else sim_config_path())


def _number(cfg: Mapping, key: str, section: str, positive: bool = False, nonneg: bool = False) -> float:
    return section_number(cfg, key, section, positive=positive, nonneg=nonneg)


def _nonneg_vector(cfg: Mapping, key: str, section: str, n: int) -> tuple[float, ...]:
    v = array(require(cfg, key, section), f"{section}.{key}", (n,))
    if (v < 0.0).any():
        raise ConfigError(f"{section}.{key}: must be >= 0, got {v.tolist()}")
    return tuple(float(a) for a in v)


@dataclass(frozen=True)
class ServoParams:
    """Closed-loop spindle drive (CSP). Units: Hz, m/s, N, kg."""

    position_bandwidth_hz: float
    velocity_loop_ratio: float
    velocity_limit: float
    force_limit: float
    moving_mass: float
    viscous_friction: float

    @classmethod
    def from_mapping(cls, section: str, cfg: Mapping) -> "ServoParams":
        return cls(
            position_bandwidth_hz=_number(cfg, "position_bandwidth_hz", section, positive=True),
            velocity_loop_ratio=_number(cfg, "velocity_loop_ratio", section, positive=True),
            velocity_limit=_number(cfg, "velocity_limit", section, positive=True),
            force_limit=_number(cfg, "force_limit", section, positive=True),
            moving_mass=_number(cfg, "moving_mass", section, positive=True),
            viscous_friction=_number(cfg, "viscous_friction", section, nonneg=True),
        )

    def loop_gains(self) -> tuple[float, float]:
        """(w_p, w_v) [1/s] of q'' = w_v (w_p e - q') whose -3 dB frequency is the bandwidth.

        |H(j a w_p)|^2 = 1/2 with r = w_v/w_p gives a^4 + (r^2 - 2r) a^2 - r^2 = 0."""
        r = self.velocity_loop_ratio
        b = r * r - 2.0 * r
        a = math.sqrt((-b + math.sqrt(b * b + 4.0 * r * r)) / 2.0)
        w_p = 2.0 * math.pi * self.position_bandwidth_hz / a
        return w_p, r * w_p


@dataclass(frozen=True)
class SimParams:
    """Typed content of sim.yaml (see the comments there)."""

    ring_inertia: tuple[float, float, float]      # [kg m^2] principal, body frame
    plate_inertia: tuple[float, float, float]     # [kg m^2]
    joint_damping: tuple[float, float]            # [Nms/rad] (pitch, roll)
    vsm_drive: ServoParams
    chamber_model: str                            # 'adiabatic' | 'thermal'
    thermal_time_constant: float                  # [s]
    piston_moving_mass: float                     # [kg]
    end_stop_stiffness: float                     # [N/m]
    seal_friction_velocity: float                 # [m/s] v_eps of the smooth Coulomb seal friction
    load_unit_drive: ServoParams
    load_unit_force_bandwidth_hz: float           # [Hz]
    load_unit_leg_stiffness: float                # [N/m]
    load_unit_leg_damping_ratio: float            # [-]
    load_unit_leg_moving_mass: float              # [kg]
    load_unit_speed_limiter_gain: float           # [N s/m]
    cycle_time: float                             # [s]
    substeps: int                                 # [-]
    raw: Mapping                                  # the whole mapping (sensors section etc.)

    @classmethod
    def from_mapping(cls, cfg: Mapping) -> "SimParams":
        ee, dr, sp, lu, it = (require(cfg, k, "") for k in ("end_effector", "vsm_drives", "springs", "load_unit",
                                                            "integrator"))
        chamber = str(sp.get("chamber_model", ""))
        if chamber not in ("adiabatic", "thermal"):
            raise ConfigError(f"springs.chamber_model: must be 'adiabatic' or 'thermal', got {chamber!r}")
        if str(it.get("method", "")) != "rk4":
            raise ConfigError(f"integrator.method: must be 'rk4', got {it.get('method')!r}")
        substeps = it.get("substeps")
        if not isinstance(substeps, int) or isinstance(substeps, bool) or substeps < 1:
            raise ConfigError(f"integrator.substeps: must be an integer >= 1, got {substeps!r}")
        return cls(
            ring_inertia=_nonneg_vector(ee, "ring_inertia", "end_effector", 3),
            plate_inertia=_nonneg_vector(ee, "plate_inertia", "end_effector", 3),
            joint_damping=_nonneg_vector(ee, "joint_damping", "end_effector", 2),
            vsm_drive=ServoParams.from_mapping("vsm_drives", dr),
            chamber_model=chamber,
            thermal_time_constant=_number(sp, "thermal_time_constant", "springs", positive=True),
            piston_moving_mass=_number(sp, "piston_moving_mass", "springs", nonneg=True),
            end_stop_stiffness=_number(sp, "end_stop_stiffness", "springs", positive=True),
            seal_friction_velocity=_number(sp, "seal_friction_velocity", "springs", positive=True),
            load_unit_drive=ServoParams.from_mapping("load_unit", lu),
            load_unit_force_bandwidth_hz=_number(lu, "force_bandwidth_hz", "load_unit", positive=True),
            load_unit_leg_stiffness=_number(lu, "leg_stiffness", "load_unit", positive=True),
            load_unit_leg_damping_ratio=_number(lu, "leg_damping_ratio", "load_unit", nonneg=True),
            load_unit_leg_moving_mass=_number(lu, "leg_moving_mass", "load_unit", nonneg=True),
            load_unit_speed_limiter_gain=_number(lu, "speed_limiter_gain", "load_unit", positive=True),
            cycle_time=_number(it, "cycle_time", "integrator", positive=True),
            substeps=substeps,
            raw=cfg,
        )


def load_sim_params(path=None, overrides: Mapping | None = None) -> SimParams:
    """SimParams from sim.yaml (or `path`), with optional nested `overrides` {section: {key: value}}."""
    cfg = load_sim_config(path)
    if overrides:
        cfg = {k: (dict(v) if isinstance(v, Mapping) else v) for k, v in cfg.items()}
        for section, values in overrides.items():
            if section not in cfg or not isinstance(values, Mapping):
                raise ValueError(f"override of unknown section {section!r}")
            cfg[section].update(values)
    return SimParams.from_mapping(cfg)
