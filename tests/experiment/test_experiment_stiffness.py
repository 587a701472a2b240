"""`experiment stiffness` end to end: the simulated rig process and the driver process over the
python-can-remote bridge and DDS, the torque steps of the control unit, the identification.

  * ideal rig (config/rig.yaml is the rig): identified K agrees with the model's K within 2 % at
    every grid point (entries relative to the axis stiffnesses, evaluation.relative_errors);
  * truth rig (vsm_sim truth_moderate.yaml: attachment points 1 mm, p0 +3/-2 %, 10 % dead volume,
    10 N seal friction, sensor offsets and gains) with an exact calibration of it as --params
    (support.truth_calibration): identified K agrees with the truth's K within 3 %, while the
    nominal rig.yaml's model misses it by more (the "before calibration" column).
One grid point each keeps a test at a few minutes on a loaded host (startup retried, holds that wait
for the measured torque); the CLI runs the full grid. Each test has its own
ROS domain (support.cli.domain_for)."""
from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from support.cli import domain_for
from support.truth_calibration import write_calibrated_rig_file
from vsm_bringup.system import executable
from vsm_control.config import config_path
from vsm_sim.sim_config import SIM_PACKAGE
from vsm_sim.truth import load_truth

pytestmark = pytest.mark.integration

TRUTH = config_path("truth_moderate.yaml", SIM_PACKAGE)
RUN_TIMEOUT = 900.0            # [s] 2 grid points x 5 holds x 5 s, startup and homing, on a loaded host
ENTRIES = ("pitch", "roll", "offdiag")
REQUIRED = ["measured_pitch", "measured_roll", "measured_q_a_1", "measured_q_a_2", "measured_q_a_3",
            *(f"k_{w}_{e}" for w in ("identified", "model") for e in ENTRIES),
            *(f"k_identified_{e}_std" for e in ENTRIES)]


def _small_config(tmp_path: Path, pitch, roll, preload) -> Path:
    data = yaml.safe_load(config_path("stiffness_experiment.yaml").read_text())
    data["grid"] = {"pitch": pitch, "roll": roll, "preload": preload}
    path = tmp_path / "experiment.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _run(tmp_path, domain_index, config, *extra):
    out = tmp_path / "out"
    proc = subprocess.run([executable("vsm_bringup", "experiment"), "stiffness", "--out", str(out),
                           "--config", str(config), *extra],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, timeout=RUN_TIMEOUT,
                          env={**os.environ, "ROS_DOMAIN_ID": str(domain_for(domain_index))})
    print(proc.stdout[-3000:], file=sys.stderr)
    print(proc.stderr[-3000:], file=sys.stderr)
    assert proc.returncode == 0, proc.stderr[-2000:]
    with open(out / "stiffness_map.csv") as f:
        rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]
    return out, rows


def test_ideal_rig_identified_k_agrees_with_the_model_within_2_percent(tmp_path):
    out, rows = _run(tmp_path, 6, _small_config(tmp_path, [0.2], [0.08], [300.0]))
    assert len(rows) == 1
    for row in rows:
        for key in REQUIRED:
            assert np.isfinite(row[key]), key
        for e in ENTRIES:
            err = row[f"err_identified_vs_model_{e}"]
            assert abs(err) <= 0.02, (e, row)
            assert row[f"k_identified_{e}_std"] > 0.0
        # the measured pose is the commanded one (ideal rig: the model's lengths hold it) to 3 mrad
        assert abs(row["measured_pitch"] - row["target_pitch"]) < 3e-3
        assert abs(row["measured_roll"] - row["target_roll"]) < 3e-3
        assert row["k_identified_pitch"] > 100.0 and row["k_identified_roll"] > 100.0   # 300 N preload: ~240 Nm/rad
    summary = json.loads((out / "summary.json").read_text())
    assert summary["checks"]["identified_vs_model"] is True
    assert (out / "k_map_model.png").stat().st_size > 10_000


def test_truth_rig_identified_k_agrees_with_the_true_k_within_3_percent(tmp_path):
    truth = load_truth(TRUTH)
    params = write_calibrated_rig_file(truth, tmp_path / "calibrated.yaml")
    out, rows = _run(tmp_path, 7, _small_config(tmp_path, [-0.2], [0.0], [300.0]),
                     "--truth", str(TRUTH), "--params", str(params))
    assert len(rows) == 1
    nominal_worst = 0.0
    for row in rows:
        for e in ENTRIES:
            assert abs(row[f"err_identified_vs_true_{e}"]) <= 0.03, (e, row)
        nominal_worst = max(nominal_worst, abs(row["err_nominal_vs_true_pitch"]), abs(row["err_nominal_vs_true_roll"]))
    # the uncalibrated model is off by more than the tolerance (dead volume: the truth is softer)
    assert nominal_worst > 0.03
    summary = json.loads((out / "summary.json").read_text())
    assert summary["checks"]["identified_vs_true"] is True
    assert {"identified_vs_true", "model_vs_true", "nominal_vs_true"} <= set(summary["errors"])
    assert (out / "k_map_truth.png").is_file()
