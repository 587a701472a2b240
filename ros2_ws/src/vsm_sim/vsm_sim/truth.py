"""The simulated rig's truth: its own true parameters and imperfections, which the controller and the
driver never read (issue #11).

A truth file is in the config/rig.yaml format (geometry, spring chambers a/b with their own p0 and
V0, limits, load unit), read with the model's own loader (vsm_control.model.params.params_from_dict),
plus an optional section of exactly these keys, each optional with the ideal value as default:

    imperfections:
      seal_friction: [F1, F2, F3]            # [N] Coulomb friction of each leg's piston (>= 0)
      force_offset: [o1, o2, o3, o4, o5]     # [N] leg force sensors: 3 VSM legs, then the 2 load-unit legs
      force_gain: [g1, g2, g3, g4, g5]       # [-] measured = gain * true + offset (> 0)
      angle_offset: [pitch, roll]            # [rad] inductive angle sensors: measured = true + offset
      encoder_offset: [e1, e2, e3, e4, e5]   # [m] drive position counter at power-up minus the true
                                             #     actuator coordinate (3 VSM drives, then the 2 load-unit drives)

Who applies what: the rig models take the true VSMParams (per-leg springs: leg_springs) and the seal
friction (vsm_sim.physics.DynamicRig; the quasi-static rig has no velocities and refuses friction);
vsm_sim.sensors.transduced the load-cell gain/offset and the angle offset (before sim.yaml's noise
model, whose offsets add to the truth's); the simulated drives the encoder offsets (their position
frame, vsm_sim.devices.drive, until homed).

Dead volume is V0 > area * d0 in a chamber; V0 < area * d0 is refused by the model (d0 is the stroke).
`random_truth(seed, ranges)` writes a truth within ranges (default config/truth_ranges.yaml, the
ranges of issue #11) around a base rig file; `vsm_sim truth --seed N --out PATH` is its command.
"""
from __future__ import annotations

import argparse
import copy
import secrets
import sys
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Mapping

import numpy as np
import yaml

from vsm_control.config import ConfigError, array, config_path, load_yaml, number
from vsm_control.model.params import VSMParams, load_params, params_from_dict

from .sim_config import SIM_PACKAGE

IMPERFECTIONS_KEY = "imperfections"
RANGES_FILE = "truth_ranges.yaml"
N_LEGS = 3
N_FORCE_CHANNELS = 5      # 3 VSM leg load cells, then the 2 load-unit leg load cells
N_DRIVES = 5              # 3 VSM spindle drives, then the 2 load-unit drives


def _vector(data: Mapping, key: str, n: int, default: float) -> tuple[float, ...]:
    if key not in data or data[key] is None:
        return (default,) * n
    return tuple(float(v) for v in array(data[key], f"{IMPERFECTIONS_KEY}.{key}", (n,)))


@dataclass(frozen=True)
class Imperfections:
    """The simulated rig's imperfections (SI units; defaults = the ideal rig). See the module docstring."""

    seal_friction: tuple[float, float, float] = (0.0,) * N_LEGS                 # [N]
    force_offset: tuple[float, ...] = (0.0,) * N_FORCE_CHANNELS                 # [N]
    force_gain: tuple[float, ...] = (1.0,) * N_FORCE_CHANNELS                   # [-]
    angle_offset: tuple[float, float] = (0.0, 0.0)                              # [rad] pitch, roll
    encoder_offset: tuple[float, ...] = (0.0,) * N_DRIVES                       # [m]

    @classmethod
    def from_mapping(cls, data: Mapping | None) -> "Imperfections":
        """Validated imperfections; ConfigError names the field (unknown keys are refused)."""
        if data is None:
            return cls()
        if not isinstance(data, Mapping):
            raise ConfigError(f"{IMPERFECTIONS_KEY}: must be a mapping")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"{IMPERFECTIONS_KEY}: unknown keys {unknown} (known: {sorted(known)})")
        out = cls(seal_friction=_vector(data, "seal_friction", N_LEGS, 0.0),
                  force_offset=_vector(data, "force_offset", N_FORCE_CHANNELS, 0.0),
                  force_gain=_vector(data, "force_gain", N_FORCE_CHANNELS, 1.0),
                  angle_offset=_vector(data, "angle_offset", 2, 0.0),
                  encoder_offset=_vector(data, "encoder_offset", N_DRIVES, 0.0))
        if min(out.seal_friction) < 0.0:
            raise ConfigError(f"{IMPERFECTIONS_KEY}.seal_friction: must be >= 0, got {list(out.seal_friction)}")
        if min(out.force_gain) <= 0.0:
            raise ConfigError(f"{IMPERFECTIONS_KEY}.force_gain: must be > 0, got {list(out.force_gain)}")
        return out

    @property
    def transducers_ideal(self) -> bool:
        """True when the load cells and angle sensors have no gain or offset error."""
        return (all(v == 0.0 for v in self.force_offset) and all(v == 1.0 for v in self.force_gain)
                and all(v == 0.0 for v in self.angle_offset))

    @property
    def ideal(self) -> bool:
        """True for the ideal rig (every field at its default)."""
        return self == Imperfections()

    def to_dict(self) -> dict:
        return {f.name: [float(v) for v in getattr(self, f.name)] for f in fields(self)}


@dataclass(frozen=True, eq=False)
class Truth:
    """The simulated rig's true parameters (VSMParams, rig.yaml format) and its imperfections."""

    params: VSMParams
    imperfections: Imperfections = field(default_factory=Imperfections)
    source: Path | None = None


def leg_springs(params) -> tuple:
    """The spring of each VSM leg (the model's per-leg springs, `spring.legs` of the rig.yaml format)."""
    return tuple(params.springs)


def truth_from_dict(data: Mapping, source: Path | None = None) -> Truth:
    """Truth from the mapping of a truth file (rig.yaml format + optional `imperfections`)."""
    if not isinstance(data, Mapping):
        raise ConfigError("truth: top level must be a mapping")
    data = dict(data)
    imperfections = Imperfections.from_mapping(data.pop(IMPERFECTIONS_KEY, None))
    params = params_from_dict(data, source=source)
    return Truth(params=params, imperfections=imperfections, source=source)


def load_truth(path) -> Truth:
    """Truth of the simulated rig from a truth file; ConfigError names the file or field."""
    path = Path(path)
    try:
        return truth_from_dict(load_yaml(path), source=path.resolve())
    except ConfigError as exc:
        if str(exc).startswith(str(path)):
            raise
        raise ConfigError(f"{path}: {exc}") from exc


def ideal_truth(params: VSMParams | None = None) -> Truth:
    """Today's ideal rig: the controller's rig.yaml (or `params`), no imperfections."""
    return Truth(params=load_params() if params is None else params)


# ---- random truths ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class TruthRanges:
    """Largest errors of a random truth (config/truth_ranges.yaml); each drawn uniformly within +-range
    (attachment points, u: a displacement of uniform direction and length in [0, range]; V0 and seal
    friction: in [0, range], as dead volume and friction are never negative)."""

    attachment_points: float     # [m] each VSM base and platform point
    u: float                     # [m] the {s} -> {b} vector
    p0: float                    # [-] relative, each chamber
    V0: float                    # [-] relative dead volume added to area * d0, each chamber
    seal_friction: float         # [N]
    force_offset: float          # [N]
    force_gain: float            # [-] relative
    angle_offset: float          # [rad]
    encoder_offset: float        # [m]

    @classmethod
    def from_mapping(cls, data: Mapping) -> "TruthRanges":
        known = {f.name for f in fields(cls)}
        if not isinstance(data, Mapping) or set(data) != known:
            raise ConfigError(f"truth ranges: need exactly the keys {sorted(known)}, got {sorted(data or {})}")
        return cls(**{k: number(data[k], f"truth_ranges.{k}", nonneg=True) for k in known})


def load_truth_ranges(path=None) -> TruthRanges:
    """TruthRanges from config/truth_ranges.yaml of vsm_sim (or `path`)."""
    return TruthRanges.from_mapping(load_yaml(path if path is not None else config_path(RANGES_FILE, SIM_PACKAGE)))


def _ball(rng: np.random.Generator, radius: float) -> list[float]:
    """A displacement of uniform random direction and length uniform in [0, radius]."""
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    return (direction * rng.uniform(0.0, radius)).tolist()


def random_truth(seed: int | None = None, ranges: TruthRanges | Mapping | None = None, path=None,
                 base=None) -> dict:
    """A random truth mapping within `ranges` around the rig file `base` (default the controller's
    rig.yaml), written to `path` when given. Prints its seed (drawn when None) so a run is reproducible.
    The load unit (the testbed's instrument) and the limits are the base file's."""
    if seed is None:
        seed = secrets.randbits(32)
    seed = int(seed)
    print(f"vsm_sim random truth: seed {seed}", flush=True)
    if ranges is None:
        ranges = load_truth_ranges()
    elif not isinstance(ranges, TruthRanges):
        ranges = TruthRanges.from_mapping(ranges)
    rng = np.random.default_rng(seed)
    data = copy.deepcopy(load_yaml(base if base is not None else config_path("rig.yaml")))
    params = params_from_dict(data)
    geo = data["geometry"]
    for key in ("base_points", "platform_points"):
        geo[key] = [(np.asarray(point, dtype=float) + _ball(rng, ranges.attachment_points)).tolist()
                    for point in geo[key]]
    geo["u"] = (np.asarray(geo["u"], dtype=float) + _ball(rng, ranges.u)).tolist()
    spring = data["spring"]
    for side in ("a", "b"):
        chamber = spring[f"chamber_{side}"]
        chamber["p0"] = float(chamber["p0"]) * (1.0 + rng.uniform(-ranges.p0, ranges.p0))
        chamber["V0"] = float(params.spring.area * params.spring.d0) * (1.0 + rng.uniform(0.0, ranges.V0))
    data[IMPERFECTIONS_KEY] = {
        "seal_friction": rng.uniform(0.0, ranges.seal_friction, N_LEGS).tolist(),
        "force_offset": rng.uniform(-ranges.force_offset, ranges.force_offset, N_FORCE_CHANNELS).tolist(),
        "force_gain": (1.0 + rng.uniform(-ranges.force_gain, ranges.force_gain, N_FORCE_CHANNELS)).tolist(),
        "angle_offset": rng.uniform(-ranges.angle_offset, ranges.angle_offset, 2).tolist(),
        "encoder_offset": rng.uniform(-ranges.encoder_offset, ranges.encoder_offset, N_DRIVES).tolist(),
    }
    truth_from_dict(data)          # the result must load (validated like a file)
    if path is not None:
        write_truth(data, path, header=f"Random truth of the simulated rig, seed {seed} (vsm_sim.truth.random_truth).")
    return data


def write_truth(data: Mapping, path, header: str = "") -> Path:
    """Write a truth mapping as YAML (a comment header first)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = "".join(f"# {line}\n" for line in header.splitlines()) + yaml.safe_dump(dict(data), sort_keys=False)
    path.write_text(text)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="vsm_sim truth", description="Write a random truth file of the simulated rig.")
    ap.add_argument("--seed", type=int, default=None, help="RNG seed (default: drawn and printed)")
    ap.add_argument("--out", required=True, type=Path, help="truth file to write (rig.yaml format + imperfections)")
    ap.add_argument("--ranges", type=Path, default=None, help="ranges YAML (default: vsm_sim config/truth_ranges.yaml)")
    ap.add_argument("--base", type=Path, default=None, help="rig file to perturb (default: the controller's rig.yaml)")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        ranges = load_truth_ranges(args.ranges)
        random_truth(args.seed, ranges, path=args.out, base=args.base)
    except (ConfigError, FileNotFoundError) as exc:
        print(f"vsm_sim truth: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
