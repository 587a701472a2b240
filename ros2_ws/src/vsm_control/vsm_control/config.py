"""Configuration files: where they are, how they are read, and the validators every loader uses.

ROS-free (numpy and PyYAML only), the one owner of config lookup for every package of the suite.

Lookup, file by file (:func:`config_path`):
  1. ``$VSM_CONFIG_DIR`` when set (it must be a directory): an overlay. A file found there wins
     (e.g. a calibrated ``rig.yaml``); every other file falls through to the next places.
  2. the installed ament share directory ``share/<package>/config`` of the package;
  3. the package's ``config/`` in the source tree, found walking up from the package's code
     (for ``vsm_control`` that is the repository's top-level ``config/``).

Errors are :class:`ConfigError` (a ``ValueError``) whose message starts with the file or the dotted
field name, e.g. ``spring.kappa: must be > 1, got 0.9``.
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

CONFIG_ENV_VAR = "VSM_CONFIG_DIR"
DEFAULT_PACKAGE = "vsm_control"
# The C loader where PyYAML has it (config/can_bus.yaml is read at every configure).
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class ConfigError(ValueError):
    """A config file or field is missing or invalid; the message starts with its name."""


# ---- lookup ------------------------------------------------------------------------------------
def _overlay_dir() -> Path | None:
    env = os.environ.get(CONFIG_ENV_VAR)
    if not env:
        return None
    path = Path(env).expanduser()
    if not path.is_dir():
        raise FileNotFoundError(f"{CONFIG_ENV_VAR}={env!r} is not a directory")
    return path


def _package_dirs(package: str, marker: str) -> list[Path]:
    """The installed share dir, then the source tree's config/ holding `marker`."""
    out: list[Path] = []
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

        try:
            out.append(Path(get_package_share_directory(package)) / "config")
        except (PackageNotFoundError, LookupError, ValueError, KeyError, OSError):  # OSError: no AMENT_PREFIX_PATH
            pass
    except ImportError:  # no ROS on this machine: the source tree only
        pass
    try:
        import importlib.util

        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        spec = None
    if spec is not None and spec.origin:
        for parent in Path(spec.origin).resolve().parents:
            if (parent / "config" / marker).is_file():
                out.append(parent / "config")
                break
    return [p for p in out if p.is_dir()]


def config_dir(package: str = DEFAULT_PACKAGE, marker: str = "rig.yaml") -> Path:
    """The directory a package's config files are installed in (``$VSM_CONFIG_DIR`` when set).

    `marker` is a file the source tree's config/ must hold to be recognised.
    """
    overlay = _overlay_dir()
    if overlay is not None:
        return overlay
    dirs = _package_dirs(package, marker)
    if not dirs:
        raise FileNotFoundError(
            f"no config directory of {package} found: set {CONFIG_ENV_VAR}, install {package}, "
            "or run from the repository")
    return dirs[0]


def config_path(name: str, package: str = DEFAULT_PACKAGE) -> Path:
    """Path of config file `name` (e.g. 'rig.yaml', 'eds/vsm_cia402_drive.eds'): the overlay
    ``$VSM_CONFIG_DIR`` first, then the package's installed or source config/. FileNotFoundError
    names every place looked in."""
    places = []
    overlay = _overlay_dir()
    if overlay is not None:
        places.append(overlay)
    places += _package_dirs(package, name)
    for place in places:
        if (place / name).is_file():
            return place / name
    where = ", ".join(str(p) for p in places) or "nowhere (no config directory found)"
    raise FileNotFoundError(f"config file {name!r} not found in {where}")


# ---- reading -------------------------------------------------------------------------------------
def load_yaml(path: str | os.PathLike) -> dict:
    """Read a YAML mapping; errors name the file."""
    path = Path(path)
    try:
        data = yaml.load(path.read_text(), Loader=_LOADER)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from exc
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: invalid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a mapping")
    return data


# ---- validators (every error names the field) ----------------------------------------------------
def require(data: Mapping, key: str, where: str) -> Any:
    """`data[key]`; ConfigError '<where>.<key>: missing' (or '<where>: must be a mapping')."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: must be a mapping")
    if key not in data:
        raise ConfigError(f"{where}.{key}: missing" if where else f"{key}: missing")
    return data[key]


def number(value: Any, name: str, *, positive: bool = False, nonneg: bool = False,
           allow_inf: bool = False) -> float:
    """A finite float (bools refused); `positive` > 0, `nonneg` >= 0."""
    if isinstance(value, bool):
        raise ConfigError(f"{name}: must be a number, got {value!r}")
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}: must be a number, got {value!r}") from None
    if math.isnan(out) or (math.isinf(out) and not allow_inf):
        raise ConfigError(f"{name}: must be finite, got {value!r}")
    if positive and not out > 0.0:
        raise ConfigError(f"{name}: must be > 0, got {value!r}")
    if nonneg and out < 0.0:
        raise ConfigError(f"{name}: must be >= 0, got {value!r}")
    return out


def integer(value: Any, name: str, *, lo: int | None = None, hi: int | None = None) -> int:
    """An int (bools and floats with a fraction refused) within [lo, hi] where given."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or int(value) != value:
        raise ConfigError(f"{name}: must be an integer, got {value!r}")
    out = int(value)
    if (lo is not None and out < lo) or (hi is not None and out > hi):
        raise ConfigError(f"{name}: must be in [{lo}, {hi}], got {value!r}")
    return out


def array(value: Any, name: str, shape: tuple[int, ...]) -> np.ndarray:
    """A finite, read-only float array of exactly `shape`."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}: must be numeric with shape {shape}, got {value!r}") from None
    if arr.shape != shape:
        raise ConfigError(f"{name}: must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name}: must be finite, got {value!r}")
    arr.setflags(write=False)
    return arr


def interval(value: Any, name: str) -> tuple[float, float]:
    """[min, max] with min < max."""
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ConfigError(f"{name}: must be [min, max], got {value!r}")
    lo = number(value[0], f"{name}[0]")
    hi = number(value[1], f"{name}[1]")
    if not lo < hi:
        raise ConfigError(f"{name}: min must be < max, got {value!r}")
    return lo, hi


def section_number(section: Mapping, key: str, where: str, *, positive: bool = False,
                   nonneg: bool = False) -> float:
    """`section[key]` as a number named '<where>.<key>'."""
    return number(require(section, key, where), f"{where}.{key}", positive=positive, nonneg=nonneg)


def section_integer(section: Mapping, key: str, where: str, *, lo: int | None = None, hi: int | None = None) -> int:
    """`section[key]` as an integer named '<where>.<key>'."""
    return integer(require(section, key, where), f"{where}.{key}", lo=lo, hi=hi)
