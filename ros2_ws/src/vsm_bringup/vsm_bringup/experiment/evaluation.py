"""One CSV row per grid point: identified K beside the model's K and, with a truth file, the true K
and the nominal (uncalibrated) model's K at the same configuration (K = -df/dx at fixed q_a,
eq. 3.18 with the user sign, [Nm/rad]).

Configuration of a grid point: the identified unloaded pose x0 (RigState's pose, corrected by the
rig file's calibration) and the holds' mean actuator lengths q_a.
  k_model    the rig file's model (--params) at (x0, q_a);
  k_true     the truth's parameters at the true configuration (vsm_bringup.demo.truth_eval: raw
             angle minus the truth's angle offset; q_a as homed);
  k_nominal  config/rig.yaml's model at the raw angle reading (what an uncalibrated suite computes).
Errors of entry ij are relative to the reference's axis stiffnesses, (K - K_ref)_ij /
sqrt(K_ref_ii K_ref_jj): the diagonal's relative error, and the off-diagonal's on the scale of the
diagonal (the off-diagonal itself is ~1 % of it at these poses, a relative error of it says nothing).
"""
from __future__ import annotations

import math

import numpy as np

from vsm_control.model.params import VSMParams
from vsm_control.model.stiffness import stiffness_matrix

from .identification import Identified
from .holds import Hold
from .plan import GridPoint

ENTRIES = {"pitch": (0, 0), "roll": (1, 1), "offdiag": (0, 1)}


def k_columns(prefix: str, k: np.ndarray) -> dict:
    return {f"{prefix}_{name}": float(k[i, j]) for name, (i, j) in ENTRIES.items()}


def relative_errors(k: np.ndarray, ref: np.ndarray) -> dict:
    """{entry: (K - K_ref)_ij / sqrt(K_ref_ii K_ref_jj)} (module docstring)."""
    return {name: float((k[i, j] - ref[i, j]) / math.sqrt(abs(ref[i, i] * ref[j, j])))
            for name, (i, j) in ENTRIES.items()}


def point_row(point: GridPoint, holds: list[Hold], ident: Identified, params: VSMParams,
              truth=None, nominal: VSMParams | None = None) -> dict:
    q_a = np.mean([h.actuator_lengths for h in holds], axis=0)
    x0 = ident.x0
    row = {"grid_index": point.index, "target_pitch": point.pitch, "target_roll": point.roll,
           "preload": point.preload, "measured_pitch": float(x0[0]), "measured_roll": float(x0[1]),
           "measured_pitch_std": float(ident.x0_std[0]), "measured_roll_std": float(ident.x0_std[1]),
           **{f"measured_q_a_{i + 1}": float(q_a[i]) for i in range(3)},
           "torque_step_pitch": float(point.torque_step[0]), "torque_step_roll": float(point.torque_step[1]),
           **ident.entries, "reduced_chi2": ident.reduced_chi2, "residual_rms": ident.residual_rms,
           "holds": ident.holds, "samples_per_hold": int(np.mean([h.samples for h in holds]))}
    # the control unit's own load cells: measured step torque over commanded, per axis
    t_cmd = np.array([h.torque for h in holds])
    t_meas = np.array([h.measured_torque for h in holds])
    for a, name in enumerate(("pitch", "roll")):
        span = np.ptp(t_cmd[:, a])
        row[f"measured_torque_step_ratio_{name}"] = float(np.ptp(t_meas[:, a]) / span) if span > 0 else math.nan
    k_model = stiffness_matrix(params, x0, q_a)
    row.update(k_columns("k_model", k_model))
    for name, e in relative_errors(ident.k, k_model).items():
        row[f"err_identified_vs_model_{name}"] = e
    if truth is not None:
        pose_true, qa_true = truth.configuration(x0, q_a, holds[-1].homed)
        k_true = stiffness_matrix(truth.truth.params, pose_true, qa_true)
        row.update(k_columns("k_true", k_true))
        raw_pose = params.calibration.sensor_pose(x0)
        k_nom = stiffness_matrix(nominal, raw_pose, q_a)
        row.update(k_columns("k_nominal", k_nom))
        for label, k in (("identified", ident.k), ("model", k_model), ("nominal", k_nom)):
            for name, e in relative_errors(k, k_true).items():
                row[f"err_{label}_vs_true_{name}"] = e
    return row


def error_summary(rows: list[dict]) -> dict:
    """{comparison: {entry: {'max': max |err|, 'rms': rms}}} over the rows, for every err_* column."""
    out: dict = {}
    keys = sorted({k for r in rows for k in r if k.startswith("err_")})
    for key in keys:
        comparison, entry = key[4:].rsplit("_", 1)
        v = np.array([r[key] for r in rows if key in r and np.isfinite(r[key])], dtype=float)
        if v.size:
            out.setdefault(comparison, {})[entry] = {"max": float(np.max(np.abs(v))),
                                                     "rms": float(np.sqrt(np.mean(v ** 2)))}
    return out
