"""The stiffness experiment's outputs: stiffness_map.csv (one row per grid point), PNG maps of
identified vs reference K with errors over the pitch x roll grid, one row of panels per preload
(in the manner of thesis Fig. 4.9: stiffness over the work range, colour = K [Nm/rad]; section 4.7:
the measured against the model's), and summary.txt / summary.json. Plain numpy/matplotlib, no ROS.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

BASE_COLUMNS = [
    "grid_index", "target_pitch", "target_roll", "preload",
    "measured_pitch", "measured_roll", "measured_pitch_std", "measured_roll_std",
    "measured_q_a_1", "measured_q_a_2", "measured_q_a_3",
    "torque_step_pitch", "torque_step_roll",
    "k_identified_pitch", "k_identified_roll", "k_identified_offdiag",
    "k_identified_pitch_std", "k_identified_roll_std", "k_identified_offdiag_std",
    "k_model_pitch", "k_model_roll", "k_model_offdiag",
    "err_identified_vs_model_pitch", "err_identified_vs_model_roll", "err_identified_vs_model_offdiag",
    "reduced_chi2", "residual_rms", "holds", "samples_per_hold",
    "measured_torque_step_ratio_pitch", "measured_torque_step_ratio_roll",
]
TRUTH_COLUMNS = [
    "k_true_pitch", "k_true_roll", "k_true_offdiag", "k_nominal_pitch", "k_nominal_roll", "k_nominal_offdiag",
    *(f"err_{w}_vs_true_{e}" for w in ("identified", "model", "nominal") for e in ("pitch", "roll", "offdiag")),
]


HOLD_COLUMNS = ["grid_index", "hold", "torque_pitch", "torque_roll", "measured_torque_pitch", "measured_torque_roll",
                "pose_pitch", "pose_roll", "pose_pitch_sem", "pose_roll_sem", "q_a_1", "q_a_2", "q_a_3", "samples"]


def hold_columns(h) -> dict:
    return {"torque_pitch": h.torque[0], "torque_roll": h.torque[1], "measured_torque_pitch": h.measured_torque[0],
            "measured_torque_roll": h.measured_torque[1], "pose_pitch": h.pose[0], "pose_roll": h.pose[1],
            "pose_pitch_sem": h.pose_sem[0], "pose_roll_sem": h.pose_sem[1],
            **{f"q_a_{i + 1}": h.actuator_lengths[i] for i in range(3)}, "samples": h.samples}


def write_holds(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as out:
        writer = csv.DictWriter(out, fieldnames=HOLD_COLUMNS)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: row.get(k, math.nan) for k in HOLD_COLUMNS})


def write_csv(path: Path, rows: list[dict], truth: bool) -> None:
    columns = BASE_COLUMNS + (TRUTH_COLUMNS if truth else [])
    with open(path, "w", newline="") as out:
        writer = csv.DictWriter(out, fieldnames=columns)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: row.get(k, math.nan) for k in columns})


def _grid(rows, key, preload):
    pitches = sorted({r["target_pitch"] for r in rows})
    rolls = sorted({r["target_roll"] for r in rows})
    z = np.full((len(rolls), len(pitches)), math.nan)
    for r in rows:
        if r["preload"] == preload:
            z[rolls.index(r["target_roll"]), pitches.index(r["target_pitch"])] = r.get(key, math.nan)
    return pitches, rolls, z


def plot_map(path: Path, rows: list[dict], reference: str, label: str) -> Path:
    """Panels per preload: K_pitch and K_roll identified, `reference` (k_<reference>_*) and the
    errors err_identified_vs_<reference>_* [%] (evaluation.relative_errors)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    preloads = sorted({r["preload"] for r in rows})
    panels = [("k_identified_pitch", "K_pitch identified"), (f"k_{reference}_pitch", f"K_pitch {label}"),
              (f"err_identified_vs_{reference}_pitch", "K_pitch error [%]"),
              ("k_identified_roll", "K_roll identified"), (f"k_{reference}_roll", f"K_roll {label}"),
              (f"err_identified_vs_{reference}_roll", "K_roll error [%]"),
              (f"err_identified_vs_{reference}_offdiag", "K_offdiag error [%]")]
    fig, axes = plt.subplots(len(preloads), len(panels), figsize=(3.0 * len(panels), 2.8 * len(preloads)),
                             squeeze=False)
    for row_axes, s in zip(axes, preloads):
        for ax, (key, title) in zip(row_axes, panels):
            pitches, rolls, z = _grid(rows, key, s)
            err = key.startswith("err_")
            z = 100.0 * z if err else z
            if err:
                lim = np.nanmax(np.abs(z)) if np.isfinite(z).any() else 1.0
                vmin, vmax = -lim, lim
            else:       # identified and reference of one entry on one colour scale
                entry = key.rsplit("_", 1)[1]
                both = np.concatenate([_grid(rows, f"k_{w}_{entry}", s)[2].ravel() for w in ("identified", reference)])
                vmin, vmax = (np.nanmin(both), np.nanmax(both)) if np.isfinite(both).any() else (None, None)
            im = ax.imshow(z, origin="lower", aspect="auto", cmap="coolwarm" if err else "viridis",
                           vmin=vmin, vmax=vmax,
                           extent=(-0.5, len(pitches) - 0.5, -0.5, len(rolls) - 0.5))
            for i in range(len(rolls)):
                for j in range(len(pitches)):
                    if np.isfinite(z[i, j]):
                        ax.text(j, i, f"{z[i, j]:.2f}" if err else f"{z[i, j]:.1f}", ha="center", va="center",
                                fontsize=7, color="k" if err else "w")
            ax.set_xticks(range(len(pitches)), [f"{np.degrees(p):.0f}" for p in pitches], fontsize=7)
            ax.set_yticks(range(len(rolls)), [f"{np.degrees(r):.1f}" for r in rolls], fontsize=7)
            ax.set_title(f"{title}\npreload {s:.0f} N", fontsize=8)
            ax.set_xlabel("pitch [deg]", fontsize=7)
            ax.set_ylabel("roll [deg]", fontsize=7)
            fig.colorbar(im, ax=ax, fraction=0.046)
    fig.suptitle(f"identified K (torque steps at fixed actuator lengths) vs {label} K [Nm/rad]", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def summary_lines(summary: dict, tolerances: dict) -> list[str]:
    lines = ["stiffness experiment: errors per entry, (K - K_ref)_ij / sqrt(K_ref_ii K_ref_jj), over the grid",
             f"{'comparison':28s} {'pitch max':>9s} {'rms':>7s} {'roll max':>9s} {'rms':>7s} "
             f"{'offd max':>9s} {'rms':>7s}   [%]"]
    names = {"identified_vs_model": "identified vs model", "identified_vs_true": "identified vs true",
             "model_vs_true": "model (--params) vs true", "nominal_vs_true": "nominal rig.yaml vs true"}
    for comparison, entries in summary["errors"].items():
        cells = " ".join(f"{100 * entries[e]['max']:9.3f} {100 * entries[e]['rms']:7.3f}"
                         for e in ("pitch", "roll", "offdiag") if e in entries)
        lines.append(f"{names.get(comparison, comparison):28s} {cells}")
    for name, tol in tolerances.items():
        if name in summary["checks"]:
            lines.append(f"{names.get(name, name)} within {100 * tol:.0f} % at every grid point: "
                         f"{summary['checks'][name]}")
    lines.append(f"grid points: {summary['points']}, torque steps [Nm] pitch {summary['torque_steps']['pitch']}, "
                 f"roll {summary['torque_steps']['roll']}; median reduced chi2 {summary['median_reduced_chi2']:.2f}; "
                 f"{summary['duration_s']:.0f} s")
    return lines
