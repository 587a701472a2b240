"""Rig parameters: loading, validation (errors name the field), config lookup."""
import copy
import dataclasses
import math
import os

import numpy as np
import pytest
import yaml

from vsm_control import config as C
from vsm_control.model import params as P


@pytest.fixture(scope="module")
def raw():
    return yaml.safe_load(C.config_path("rig.yaml").read_text())


def test_default_rig_values():
    p = P.load_params()
    assert p.convention == "intrinsic"
    assert p.base_points.shape == (3, 3) and p.platform_points.shape == (3, 3)
    # thesis symmetric layout: leg 3 (index 2) on the x axis, equal radii, concentric triangles
    assert p.platform_points[2, 1] == 0.0 and p.platform_points[2, 0] > 0.0
    r_s = np.linalg.norm(p.base_points[:, :2], axis=1)
    r_b = np.linalg.norm(p.platform_points[:, :2], axis=1)
    assert np.allclose(r_s, 0.06, atol=1e-12) and np.allclose(r_b, 0.06, atol=1e-12)
    assert np.allclose(p.base_points[:, :2].sum(axis=0), 0.0, atol=1e-12)
    # spring: eq. 3.16 with equal chambers reduces to eq. 3.17
    sp = p.spring
    assert sp.is_symmetric
    assert sp.area == pytest.approx(math.pi / 4 * 0.03 ** 2, rel=1e-12)
    assert sp.c0 == pytest.approx(sp.p0 * sp.area * sp.d0 ** sp.kappa, rel=1e-12)
    # limits (thesis 4.1 / 5.1)
    lim = p.limits
    assert np.allclose(lim.actuator_min, 0.85 * p.zero_pose_lengths)
    assert np.allclose(lim.actuator_max, 1.25 * p.zero_pose_lengths)
    assert lim.max_leg_force == 500.0
    assert lim.max_chamber_pressure == 1.0e6
    assert 0.0 < lim.max_spring_stroke < sp.d0
    # load unit: rigid 2-leg mechanism
    lu = p.load_unit
    assert lu.base_points.shape == (2, 3) and lu.platform_points.shape == (2, 3) and lu.n_legs == 2
    assert lu.limits.max_leg_force == 500.0


def test_params_are_frozen():
    p = P.load_params()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.convention = "extrinsic"
    with pytest.raises(ValueError):
        p.base_points[0, 0] = 1.0  # read-only array
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.spring.kappa = 1.2


def _set(data, path, value):
    keys = path.split(".")
    node = data
    for k in keys[:-1]:
        node = node[k]
    if value is KeyError:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value


@pytest.mark.parametrize("path, value, field", [
    ("spring.kappa", 0.9, "spring.kappa"),
    ("spring.kappa", "x", "spring.kappa"),
    ("spring.area", -1.0, "spring.area"),
    ("spring.d0", KeyError, "spring.d0"),
    ("spring.chamber_a.p0", float("nan"), "spring.chamber_a.p0"),
    ("spring.chamber_b.V0", 1e-7, "spring.chamber_b.V0"),
    ("geometry.convention", "sideways", "geometry.convention"),
    ("geometry.base_points", [[0, 0, 0], [1, 1, 1]], "geometry.base_points"),
    ("geometry.u", [0, 0], "geometry.u"),
    ("limits.max_leg_force", -5, "limits.max_leg_force"),
    ("limits.max_chamber_pressure", 5e4, "limits.max_chamber_pressure"),
    ("limits.max_spring_stroke_fraction", 1.0, "limits.max_spring_stroke_fraction"),
    ("limits.actuator_length_fraction", [1.2, 0.9], "limits.actuator_length_fraction"),
    ("limits.pitch_range", [0.3], "limits.pitch_range"),
    ("load_unit.base_points", [[0, 0, 0]], "load_unit.base_points"),
    ("load_unit.limits.max_leg_force", 0.0, "load_unit.limits.max_leg_force"),
])
def test_bad_parameters_name_the_field(raw, path, value, field):
    data = copy.deepcopy(raw)
    _set(data, path, value)
    with pytest.raises(P.ParameterError) as exc:
        P.params_from_dict(data)
    assert str(exc.value).startswith(field), str(exc.value)


def test_derive_and_spring_stroke():
    p = P.load_params()
    p15 = p.with_spring_stroke(0.15)
    assert p15.spring.d0 == 0.15 and p15.spring.is_symmetric
    assert p15.spring.V0_a == pytest.approx(p.spring.area * 0.15)
    assert p15.limits.max_spring_stroke == pytest.approx(0.95 * 0.15)
    ext = p.derive({"geometry": {"convention": "extrinsic"}})
    assert ext.convention == "extrinsic" and p.convention == "intrinsic"


def test_config_dir_env_override(tmp_path, monkeypatch, raw):
    data = copy.deepcopy(raw)
    data["geometry"]["u"] = [0.0, 0.0, -0.25]
    (tmp_path / "rig.yaml").write_text(yaml.safe_dump(data))
    monkeypatch.setenv(C.CONFIG_ENV_VAR, str(tmp_path))
    assert C.config_dir() == tmp_path
    p = P.load_params()
    assert p.u[2] == -0.25 and np.allclose(p.zero_pose_lengths, 0.25)
    with pytest.raises(FileNotFoundError):
        C.config_path("no_such_file.yaml")
    # An overlay: files absent from VSM_CONFIG_DIR come from the installed/source config.
    assert C.config_path("can_bus.yaml").parent != tmp_path and C.config_path("rig.yaml") == tmp_path / "rig.yaml"
    monkeypatch.setenv(C.CONFIG_ENV_VAR, str(tmp_path / "missing"))
    with pytest.raises(FileNotFoundError):
        C.config_dir()


def test_config_dir_default_is_repo_config(monkeypatch):
    monkeypatch.delenv(C.CONFIG_ENV_VAR, raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    d = C.config_dir()
    assert (d / "rig.yaml").is_file() and (d / "gait_stance.yaml").is_file()
    assert os.path.basename(os.path.normpath(d)) == "config"
