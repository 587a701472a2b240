"""Shortened thesis 4.7 validation (vsm_sim.validation): the dynamic model against the quasi-static
model over the three load cases, 4 s sweeps instead of 10 s (the full run is
`python -m vsm_sim.validation --out build/validation`; its numbers are in the issue's closing note).

Why the two models differ at all: the quasi-static model drops the joint damping torque delta x'
and the inertia M x''. To first order the dynamic pose lags by dx = -K^-1 (delta x' + M x'') (the
"lag prediction" of validation.run_case). A 4 s sweep is 2.5x faster than the thesis's 10 s, so
these errors are ~2.5x those of the full run.
"""
from __future__ import annotations

import numpy as np
import pytest

from vsm_sim import validation
from vsm_sim.sim_config import load_sim_params

DURATION = 4.0     # [s]
SETTLE = 0.5       # steady state = second half of the sweep


@pytest.fixture(scope="module")
def results():
    params = validation.validation_params()
    sim = load_sim_params()
    return {c: validation.run_case(c, params, sim, duration=DURATION, sample_dt=0.1, settle_fraction=SETTLE)
            for c in validation.LOAD_CASES}


def test_symmetric_cases_differ_only_by_the_predicted_dynamic_lag(results):
    """front: the steady pose difference is the first-order lag -K^-1 (delta x' + M x'') to 15 % of
    its size (what remains is the decaying start oscillation and the lag's nonlinearity; the 10 s
    run leaves 3 %); so the models agree on the statics. all: the pose stays at zero by symmetry
    in both models (1e-12 rad) and the leg forces, then functions of q_a alone, agree to 1e-9 N."""
    r = results["front"]
    s = r.steady
    err = r.pose_dyn - r.pose_qs
    assert np.max(np.abs(err[s])) > 1e-3                         # there is a lag to explain [rad]
    assert np.max(np.abs(err - r.pose_lag_pred)[s]) < 0.15 * np.max(np.abs(err[s]))
    a = results["all"]
    assert np.max(np.abs(a.pose_dyn)) < 1e-12 and np.max(np.abs(a.pose_qs)) < 1e-12
    assert np.max(np.abs(a.force_dyn - a.force_qs)) < 1e-9


def test_steady_state_errors_of_the_symmetric_cases(results):
    """Tolerances for the 4 s sweeps (2.5x the 10 s speed), front case (pitch only):
    pose relative error <= 8 % (lag delta |x'| / K_min = 0.05 * 0.36 / 4 ~ 5 mrad on a +-0.7 rad
    sweep, i.e. a few % where the pose is small; 10 s run: 2.5 %), leg forces <= 15 % (the forces
    cross zero mid-sweep, where the relative error with its 5 %-of-range floor peaks; 10 s run: 5 %),
    stiffness eigenvalues <= 5 % (probe secant error ~4 % at the soft end + dynamics ~1 %).
    all case: stiffness eigenvalues <= 2 % (no pose motion: probe secant error only)."""
    f = results["front"].summary
    assert max(f["pose_rel_err_max"]) <= 0.08
    assert max(f["force_rel_err_max"]) <= 0.15
    assert max(f["stiffness_rel_err_max"]) <= 0.05
    a = results["all"].summary
    assert max(a["stiffness_rel_err_max"]) <= 0.02


def test_mixed_roll_pitch_case_shows_the_larger_errors_of_the_thesis(results):
    """Like thesis Fig. 4.17-4.20 the mixed case (front + rear-left: pitch and roll together) has
    the larger errors. Why, in this model: (1) both axes move, and the end of the sweep approaches
    a stability limit, where K's smaller eigenvalue falls to ~1.3 Nm/rad (front case: >= 4) - the
    lag delta x'/K grows as 1/K_min; (2) K is not diagonal there (off-diagonal up to ~40 % of |K|),
    so pitch and roll errors couple; (3) a 0.1 Nm probe on 1.3 Nm/rad deflects ~0.08 rad, over which
    K changes strongly: the probe method itself (applied to the quasi-static model) is off by ~30 %.
    Asserted: pose error > 3x and lambda_min error > 5x those of the front case, K_min below
    0.4x the front case's, and K off-diagonal > 20 % (zero in the symmetric cases)."""
    f, m = results["front"], results["front_rear"]
    assert np.max(np.abs(m.pose_dyn - m.pose_qs)[m.steady]) > 3 * np.max(np.abs(f.pose_dyn - f.pose_qs)[f.steady])
    assert m.summary["stiffness_rel_err_max"][0] > 5 * f.summary["stiffness_rel_err_max"][0]
    assert m.eig_model[:, 0].min() < 0.4 * f.eig_model[:, 0].min()
    assert m.summary["model_K_offdiag_ratio_max"] > 0.2
    assert f.summary["model_K_offdiag_ratio_max"] < 1e-9 and results["all"].summary["model_K_offdiag_ratio_max"] < 1e-9


def test_validation_command_writes_numbers_csv_and_plots(tmp_path):
    """One command writes JSON + CSV + PNG (a 1 s, one-case run to keep the suite fast)."""
    assert validation.main(["--out", str(tmp_path), "--duration", "1.0", "--sample-dt", "0.1",
                            "--cases", "front"]) == 0
    data = __import__("json").loads((tmp_path / "validation.json").read_text())
    assert set(data["cases"]) == {"front"}
    for name in ("validation_front.csv", "pose_errors.png", "force_errors.png", "stiffness_errors.png"):
        assert (tmp_path / name).stat().st_size > 100
    rows = (tmp_path / "validation_front.csv").read_text().splitlines()
    assert len(rows) == 1 + 11                      # header + samples at 0, 0.1, ..., 1.0 s
