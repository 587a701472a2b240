"""What the identification writes: the calibrated rig file, a text/JSON summary and a PNG report.

Calibrated file (config/rig.yaml format, vsm_control.model.params.load_params reads it): the nominal
file with the identified geometry (base and platform points), per-leg springs (spring.legs: chamber
p0 and V0) and the ``calibration:`` section (force offsets and gains, angle offsets, seal friction;
the driver applies them, the model uses the friction). The section's metadata (kept, not
interpreted by the model): ``std`` (one standard deviation per identified parameter, SI, named as
vsm_control.calibration.parameters), ``residuals`` (before/after), ``not_identified`` and
``weak_directions`` (what the experiment cannot separate and where the prior put it), the tare,
the source and date.
"""
from __future__ import annotations

import datetime
import json
from pathlib import Path

import numpy as np
import yaml

from vsm_control.model.params import VSMParams, params_to_dict

from .fit import FitResult
from .identifiability import KNOWN_DEGENERACIES
from .parameters import GROUP_OF, NAMES, UNITS, TareResult

# display scale per group: (factor, unit) for the tables
_DISPLAY = {"base": (1e3, "mm"), "platform": (1e3, "mm"), "p0": (1e-2, "hPa"), "dead_volume": (1e2, "%"),
            "force_gain": (1e2, "%"), "force_offset": (1.0, "N"), "angle_offset": (1e3, "mrad"),
            "seal_friction": (1.0, "N")}


def calibration_metadata(result: FitResult, tare: TareResult, source: str, extra: dict | None = None) -> dict:
    """The calibration section's metadata (module docstring)."""
    meta = {
        "source": source,
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "std": {n: float(s) for n, s in zip(NAMES, result.std)},
        "std_units": {n: UNITS[g] for n, g in zip(NAMES, GROUP_OF)},
        "residuals": {"before": result.before.to_dict(), "after": result.after.to_dict(),
                      "samples": result.n_samples},
        "not_identified": result.identifiability.not_identified,
        "weak_directions": [d.describe(6) for d in result.identifiability.weak],
        "known_degeneracies": list(KNOWN_DEGENERACIES),
        "tare": tare.to_dict(),
    }
    if extra:
        meta.update(extra)
    return meta


def write_rig_file(params: VSMParams, path, header: str) -> Path:
    """The calibrated rig file (YAML, a comment header first); load_params(path) reproduces params."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = "".join(f"# {line}\n" for line in header.splitlines())
    text += yaml.safe_dump(params_to_dict(params), sort_keys=False, width=110)
    path.write_text(text)
    return path


def parameter_rows(result: FitResult, truth_theta=None) -> list[dict]:
    """Per parameter: value, std, prior mean/std, data fraction, identified; with a truth its error
    and error/std (z)."""
    rows = []
    for k, row in enumerate(result.table()):
        row["group"] = GROUP_OF[k]
        row["identified"] = bool(result.identifiability.identified[k])
        if truth_theta is not None:
            row["truth"] = float(truth_theta[k])
            row["error"] = row["value"] - row["truth"]
            row["z"] = row["error"] / row["std"]
        rows.append(row)
    return rows


def summary_text(result: FitResult, rows: list[dict], extra_lines=()) -> str:
    truth = rows and "truth" in rows[0]
    head = f"{'parameter':13s} {'value':>11s} {'std':>9s} {'prior':>11s} {'data':>5s}"
    if truth:
        head += f" {'truth':>11s} {'error':>9s} {'z':>6s}"
    lines = ["identified parameters (data: share of the information from the measurements; "
             "'-' = not identified, the prior's value)", head + "  unit"]
    for row in rows:
        scale, unit = _DISPLAY[row["group"]]
        offset = 100.0 if row["group"] == "force_gain" else 0.0
        line = (f"{row['name']:13s} {row['value'] * scale - offset:11.4f} {row['std'] * scale:9.4f} "
                f"{row['prior_mean'] * scale - offset:11.4f} {row['data_fraction']:5.2f}"
                f"{'' if row['identified'] else '-'}")
        if truth:
            line += f" {row['truth'] * scale - offset:11.4f} {row['error'] * scale:9.4f} {row['z']:6.2f}"
        lines.append(line + f"  {unit}" + (" (gain - 1)" if row["group"] == "force_gain" else ""))
    b, a = result.before, result.after
    lines += ["", "residuals (rms)             before        after",
              f"  spring law [N]      {np.array2string(b.spring_law_rms, precision=2):>14s} "
              f"{np.array2string(a.spring_law_rms, precision=3)}",
              f"  control unit [N]    {np.array2string(b.torque_rms, precision=2):>14s} "
              f"{np.array2string(a.torque_rms, precision=3)}",
              f"  whitened [-]        {b.whitened_rms:14.3f} {a.whitened_rms:.3f}   (1 = the sensors' noise)",
              "", f"samples used {result.n_samples}, residuals {result.n_residuals}, "
              f"evaluations {result.evaluations}, fit {result.seconds:.1f} s", "",
              "not separable by this experiment (singular value < 1: the prior decides; std ~ the prior's):"]
    lines += [f"  {d.describe(5)}" for d in result.identifiability.weak]
    lines += ["known degeneracies:"] + [f"  {t}" for t in KNOWN_DEGENERACIES]
    lines += list(extra_lines)
    return "\n".join(lines)


def write_summary(path_txt, path_json, result: FitResult, rows: list[dict], extra: dict, extra_lines=()) -> None:
    Path(path_txt).write_text(summary_text(result, rows, extra_lines) + "\n")
    data = {"parameters": rows, "residuals": {"before": result.before.to_dict(), "after": result.after.to_dict()},
            "identifiability": result.identifiability.to_dict(), "samples_used": result.n_samples,
            "fit_seconds": result.seconds, **extra}
    Path(path_json).write_text(json.dumps(data, indent=2))


def plot_report(path, result: FitResult, nominal_theta, rows: list[dict]) -> Path:
    """PNG: residuals before/after, the identified spring laws against the nominal, identified vs
    the prior per parameter (in prior standard deviations; the truth where known), singular values."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .measurement import spring_terms
    from .parameters import unpack

    model = result.model
    fig, axes = plt.subplots(2, 2, figsize=(14, 10))
    # residuals before / after
    ax = axes[0, 0]
    res_before, _ = model.raw_residuals(nominal_theta)
    res_after, _ = model.raw_residuals(result.theta)
    lim = max(5.0, float(np.percentile(np.abs(res_before), 99)))
    bins = np.linspace(-lim, lim, 81)
    ax.hist(np.clip(res_before, -lim, lim), bins=bins, alpha=0.5, label="before (nominal rig, tare offsets)")
    ax.hist(res_after, bins=bins, alpha=0.7, label="after (identified)")
    ax.set_yscale("log")
    ax.set_xlabel("spring-law residual of the moving leg's load cell [N]")
    ax.set_ylabel("samples")
    ax.legend(fontsize=8)
    ax.set_title(f"residuals rms: {np.round(result.before.spring_law_rms, 1).tolist()} N -> "
                 f"{np.round(result.after.spring_law_rms, 2).tolist()} N")
    # spring laws
    ax = axes[0, 1]
    p, p_nom = unpack(result.theta), unpack(nominal_theta)
    ev = model.evaluate(result.theta)
    q_f = np.stack([g.length for g in ev.legs], 1) - model.samples.actuator_positions
    for k in range(3):
        sel = model.leg == k
        q = q_f[sel, k]
        measured = (model.samples.forces[sel, k] - p.offset[k]) / p.gain[k] + p.friction[k] * model.sign[sel]
        line, = ax.plot(1e3 * q[::7], measured[::7], ".", ms=2, label=f"leg {k + 1} measured (friction removed)")
        grid = np.linspace(q.min(), q.max(), 100)
        fit_f = spring_terms(grid, p.p0[k], p.dead[k], model.area[k], model.d0[k], model.kappa).force
        nom_f = spring_terms(grid, p_nom.p0[k], p_nom.dead[k], model.area[k], model.d0[k], model.kappa).force
        ax.plot(1e3 * grid, fit_f, "-", color=line.get_color(), lw=1, label=f"leg {k + 1} identified law")
        ax.plot(1e3 * grid, nom_f, ":", color=line.get_color(), lw=1)
    ax.set_xlabel("spring deflection q_f (identified geometry) [mm]")
    ax.set_ylabel("leg force [N]")
    ax.set_title("spring laws: identified (solid), nominal rig.yaml (dotted)")
    ax.legend(fontsize=7, ncol=2)
    # identified vs nominal
    ax = axes[1, 0]
    idx = np.arange(len(rows))
    dev = np.array([(r["value"] - r["prior_mean"]) / r["prior_std"] for r in rows])
    err = np.array([r["std"] / r["prior_std"] for r in rows])
    colors = ["tab:blue" if r["identified"] else "tab:gray" for r in rows]
    ax.bar(idx, dev, color=colors, alpha=0.7)
    ax.errorbar(idx, dev, yerr=err, fmt="none", ecolor="k", lw=0.8)
    if "truth" in rows[0]:
        ax.plot(idx, [(r["truth"] - r["prior_mean"]) / r["prior_std"] for r in rows], "rx", ms=5, label="truth")
        ax.legend(fontsize=8)
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xticks(idx)
    ax.set_xticklabels([r["name"] for r in rows], rotation=90, fontsize=6)
    ax.set_ylabel("(identified - prior mean) / prior std")
    ax.set_title("identified vs prior (nominal, tolerance bands' centres, tare)\ngrey: not identified; "
                 "bars: +-1 posterior std", fontsize=9)
    # singular values
    ax = axes[1, 1]
    s = result.identifiability.singular_values
    ax.semilogy(np.arange(1, s.size + 1), np.maximum(s, 1e-6), "o-")
    ax.axhline(1.0, color="r", lw=0.8)
    ax.set_xlabel("index")
    ax.set_ylabel("singular value of the scaled identification Jacobian")
    weakest = "\n".join(d.describe(4) for d in result.identifiability.weak[:5])
    ax.set_title("below 1: less information than the prior (weakest directions listed)", fontsize=9)
    ax.text(0.02, 0.02, weakest, transform=ax.transAxes, fontsize=6, va="bottom", family="monospace")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
