"""`experiment stiffness` refuses bad input with exit 2 and one line naming the reason, before any
process starts (no logs/ directory is created): missing files, a grid outside the rig's work range
or limits, a malformed configuration."""
from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from vsm_bringup.experiment import tool
from vsm_control.config import config_path

BASE = yaml.safe_load(config_path("stiffness_experiment.yaml").read_text())


def _config(tmp_path: Path, **changes) -> Path:
    data = yaml.safe_load(yaml.safe_dump(BASE))
    for dotted, value in changes.items():
        section, key = dotted.split(".")
        data[section][key] = value
    path = tmp_path / "experiment.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _run(capsys, *argv):
    code = tool.main(["stiffness", *argv])
    return code, capsys.readouterr().err


@pytest.mark.parametrize("changes, reason", [
    ({"grid.pitch": [0.0, 0.9]}, "pose_outside_workspace"),
    ({"grid.roll": []}, "grid.roll: must be a non-empty list"),
    ({"grid.preload": [0.0, 5000.0]}, "preload_outside_range"),
    ({"grid.pitch": [0.1, 0.1]}, "grid.pitch: repeated values"),
    ({"steps.pattern": [[0, 0], [1, 0], [-1, 0], [0.5, 0]]}, "span both axes"),
    ({"steps.deflection": 0.1}, "not a small step"),
    ({"timing.settle_time": 0}, "timing.settle_time: must be > 0"),
    ({"steps.min_torque": 9.0}, "steps.min_torque 9.0 Nm > steps.max_torque"),
])
def test_bad_grid_or_config_is_refused_with_exit_2(tmp_path, capsys, changes, reason):
    out = tmp_path / "out"
    code, err = _run(capsys, "--out", str(out), "--config", str(_config(tmp_path, **changes)))
    assert code == 2
    assert reason in err and err.startswith("[experiment] error:"), err
    assert not (out / "logs").exists()


def test_missing_paths_are_refused_with_exit_2(tmp_path, capsys):
    for flag in ("--truth", "--params", "--config"):
        code, err = _run(capsys, "--out", str(tmp_path / "o"), flag, str(tmp_path / "nope.yaml"))
        assert code == 2 and f"{flag} {tmp_path / 'nope.yaml'}: no such file" in err
    afile = tmp_path / "file"
    afile.write_text("x")
    code, err = _run(capsys, "--out", str(afile))
    assert code == 2 and "not a directory" in err


def test_not_a_rig_file_and_unknown_arguments_are_refused(tmp_path, capsys):
    bad = tmp_path / "rig.yaml"
    bad.write_text(yaml.safe_dump({"geometry": {"u": [0, 0]}}))
    code, err = _run(capsys, "--out", str(tmp_path / "o"), "--params", str(bad))
    assert code == 2 and "--params" in err
    code, err = _run(capsys, "--out", str(tmp_path / "o"), "--bogus")
    assert code == 2 and "unrecognized arguments: --bogus" in err
    assert tool.main(["shape"]) == 2
