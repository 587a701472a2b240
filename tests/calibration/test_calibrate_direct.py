"""Issue #11's accuracy statement with the direct executor (vsm_sim's dynamic rig in-process, the
truth's sensors, the driver's checks): on the committed truth_moderate.yaml through the
`calibrate` executable, and on seeded random truths within the issue's ranges through the library.

The fit never sees the truth; afterwards the truth judges it (vsm_bringup.calibrate.truth_check):
  * leg forces at 200 held-out configurations (poses across the work range, each leg's true force
    within +-300 N, the experiment's range): |error| <= 2 % |force| + 1 N;
  * K there: ||K_cal - K_true|| / ||K_true|| <= 3 %;
  * the gait stance as the demo's controller runs it: the K the truth realises within 3 % rms of
    the commanded K, and better than with the nominal file;
  * every parameter within 4 reported standard deviations (with 45 parameters 3 sigma is passed by
    chance in ~12 % of rigs) and the mean squared ratio below 2 (stds not underestimated).
"""
from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from accuracy import check_truth_report
from vsm_bringup.calibrate import truth_check
from vsm_bringup.calibrate.direct import DirectExecutor
from vsm_bringup.system import executable
from vsm_control.calibration.experiment import design_experiment, run_experiment
from vsm_control.calibration.fit import fit
from vsm_control.calibration.parameters import NAMES
from vsm_control.calibration.settings import load_settings
from vsm_control.model.params import load_params, params_from_dict, params_to_dict
from vsm_sim.truth import load_truth, truth_from_dict, random_truth

REPO = Path(__file__).resolve().parents[2]
TRUTH_MODERATE = REPO / "ros2_ws/src/vsm_sim/config/truth_moderate.yaml"
RANDOM_SEEDS = (7, 19, 31)
CLI_TIMEOUT = 900.0        # [s] a generous deadline on a loaded host (about 30 s when idle)


@pytest.fixture(scope="module")
def moderate(tmp_path_factory):
    out = tmp_path_factory.mktemp("calibrate_moderate")
    calibrated, report = out / "calibrated.yaml", out / "report"
    proc = subprocess.run([executable("vsm_bringup", "calibrate"), "--executor", "direct",
                           "--truth", str(TRUTH_MODERATE), "--out", str(calibrated), "--report", str(report)],
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=CLI_TIMEOUT)
    print(proc.stdout[-4000:])
    return proc, calibrated, report


def test_cli_writes_a_calibrated_rig_file_and_the_report(moderate):
    proc, calibrated, report = moderate
    assert proc.returncode == 0, proc.stdout[-3000:]
    params = load_params(calibrated)
    assert params_to_dict(params_from_dict(params_to_dict(params))) == params_to_dict(params)
    assert not params.has_common_spring and not params.calibration.is_ideal
    meta = params.calibration.metadata
    assert set(meta["std"]) == set(NAMES) and all(v > 0.0 for v in meta["std"].values())
    assert meta["residuals"]["after"]["whitened_rms"] < 1.2
    assert {"angle_pitch", "angle_roll"} <= set(meta["not_identified"])     # the tare's, not the data's
    assert meta["weak_directions"] and meta["known_degeneracies"]
    png = (report / "report.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 50_000
    summary = (report / "summary.txt").read_text()
    assert "not separable by this experiment" in summary and "against the truth" in summary
    assert (report / "samples.npz").stat().st_size > 100_000


def test_moderate_truth_meets_the_accuracy_statement(moderate):
    proc, _, report = moderate
    assert proc.returncode == 0
    rep = json.loads((report / "summary.json").read_text())["against_truth"]
    check_truth_report(rep)
    # before calibration the demo's stiffness is off by far more than 3 % on this rig
    assert max(max(rep["gait"]["nominal"][p]) for p in truth_check.GAIT_PHASES) > 0.1
    assert rep["held_out"]["nominal"]["k_relative_error_max"] > 0.5


def test_refit_of_the_recordings_gives_the_same_file(moderate, tmp_path):
    """--samples: the fit alone, from the saved recordings and tare, reproduces the parameters."""
    proc, calibrated, report = moderate
    assert proc.returncode == 0
    again = tmp_path / "again.yaml"
    rerun = subprocess.run([executable("vsm_bringup", "calibrate"), "--samples", str(report / "samples.npz"),
                            "--out", str(again), "--report", str(tmp_path / "rep")],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=CLI_TIMEOUT)
    assert rerun.returncode == 0, rerun.stdout[-3000:]
    a, b = load_params(calibrated), load_params(again)
    np.testing.assert_allclose(b.platform_points, a.platform_points, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.calibration.force_gain, a.calibration.force_gain, rtol=1e-12)


@pytest.mark.parametrize("seed", RANDOM_SEEDS)
def test_random_truth_meets_the_accuracy_statement(seed):
    settings = load_settings()
    nominal = load_params()
    truth = truth_from_dict(random_truth(seed))            # prints its seed
    record = run_experiment(DirectExecutor(truth, nominal, settings), design_experiment(nominal, settings.experiment))
    result = fit(record.samples, record.tare, nominal, settings)
    calibrated = result.params(nominal)
    rep = truth_check.truth_report(nominal, calibrated, truth, result.theta, result.std)
    print("\n".join(truth_check.truth_lines(rep)))
    check_truth_report(rep)
    z = (result.theta - truth_check.truth_theta(truth, nominal)) / result.std
    assert float(np.mean(z ** 2)) < 2.0
    assert record.balance_worst < settings.experiment.balance_tolerance     # the load-cell guard's margin


def test_a_stuck_load_cell_stops_the_experiment():
    """The load-cell guard: a VSM load cell that keeps reading its tare value breaks the torque
    balance of the five cells as soon as its leg's force moves, and the experiment stops with the
    reason (the driver's own cross-check is relaxed during the identification)."""
    from vsm_control.calibration.experiment import ExperimentAborted

    settings = load_settings()
    nominal = load_params()
    executor = DirectExecutor(load_truth(TRUTH_MODERATE), nominal, settings, stuck_force_channel=2)
    with pytest.raises(ExperimentAborted, match="load cells disagree"):
        run_experiment(executor, design_experiment(nominal, settings.experiment))
    assert np.max(np.abs(executor.rig.leg_forces)) < settings.experiment.stop_force   # stopped well before the limit


def test_bad_input_is_refused_with_the_reason_before_anything_runs(moderate, tmp_path):
    """Exit status 2 and one line naming the problem: a missing truth file, a nominal file that is
    already calibrated (the driver would report corrected readings), a settings file with a bad field."""
    _, calibrated, _ = moderate
    bad_settings = tmp_path / "calibration.yaml"
    bad_settings.write_text((REPO / "config/calibration.yaml").read_text()
                            .replace("sweep_speed: 0.025", "sweep_speed: -1"))
    cases = [(["--truth", str(tmp_path / "none.yaml")], "none.yaml"),
             (["--nominal", str(calibrated)], "already carries a calibration"),
             (["--settings", str(bad_settings)], "experiment.sweep_speed")]
    for extra, reason in cases:
        proc = subprocess.run([executable("vsm_bringup", "calibrate"), "--executor", "direct", "--out",
                               str(tmp_path / "out.yaml"), "--report", str(tmp_path / "rep"), *extra],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=120)
        assert proc.returncode == 2, (extra, proc.stdout[-2000:])
        assert reason in proc.stdout, (extra, proc.stdout[-2000:])
        assert not (tmp_path / "out.yaml").exists()
