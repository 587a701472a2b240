"""Design analysis of the VSM (thesis 4.2-4.4): manipulability/dexterity maps (Fig. 4.3), stiffness
eigenvalue maps (Fig. 4.9) and actuator force/speed/power under the biomechanical data (Table 3/4).

Definitions (section 4.2): with J† (n x 2) of the legs considered, M = J†ᵀ J† (2 x 2);
manipulability w = det M [m⁴] (zero where the mechanism loses rank; the literal det(J Jᵀ) of the
3 x 2 J† is identically zero) and dexterity 1/cond(M) = lambda_min/lambda_max in [0, 1].
Adding a leg adds a rank-one term to M: M_r = M_nr + j jᵀ, so det M_r >= det M_nr everywhere.

Transmission (Table 4): rigid redundant design with the minimum-norm force distribution
τ = J† (J†ᵀJ†)⁻¹ f (no internal preload), leg speeds l' = J† x', power |τ_i l'_i|; the non-redundant
design has the unique τ = J†_nr⁻ᵀ f. Config: config/design_analysis.yaml. Outputs are plain arrays;
write_analysis() renders PNG (matplotlib, Agg) and CSV files.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from .kinematics import leg_geometry_scalar
from vsm_control.config import config_path, load_yaml

from .params import VSMParams
from .quasistatic import solve_inverse

DEFAULT_DESIGN_FILE = "design_analysis.yaml"


def load_design(path=None) -> dict:
    """config/design_analysis.yaml as a dict (validated keys used below)."""
    path = Path(path) if path is not None else config_path(DEFAULT_DESIGN_FILE)
    data = load_yaml(path)
    for key in ("table3", "body_mass", "non_redundant_legs", "maps"):
        if key not in data:
            raise ValueError(f"{path}: {key}: missing")
    legs = data["non_redundant_legs"]
    if len(legs) != 2 or len(set(legs)) != 2 or not all(0 <= int(i) <= 2 for i in legs):
        raise ValueError(f"{path}: non_redundant_legs: need two distinct leg indices 0..2, got {legs!r}")
    return data


def design_range(design: dict) -> tuple[tuple[float, float], tuple[float, float]]:
    """Pitch and roll range [rad] of Table 3: pitch [-dorsiflexion, +plantarflexion], roll +-(eversion
    / inversion) x roll_range_factor."""
    t3 = design["table3"]
    f = float(t3.get("roll_range_factor", 1.0))
    return ((-math.radians(t3["dorsiflexion"]["range_deg"]), math.radians(t3["plantarflexion"]["range_deg"])),
            (-math.radians(t3["eversion"]["range_deg"]) * f, math.radians(t3["inversion"]["range_deg"]) * f))


def _m_stats(jac, legs) -> tuple[float, float]:
    m11 = m12 = m22 = 0.0
    for i in legs:
        jb, jg = jac[i]
        m11 += jb * jb
        m12 += jb * jg
        m22 += jg * jg
    det = m11 * m22 - m12 * m12
    mean = 0.5 * (m11 + m22)
    rad = math.hypot(0.5 * (m11 - m22), m12)
    dext = (mean - rad) / (mean + rad) if mean + rad > 0.0 else 0.0
    return det, max(dext, 0.0)


def manipulability_maps(params: VSMParams, pitch, roll, non_redundant_legs=(0, 1), progress=None) -> dict:
    """Manipulability det(J†ᵀJ†) [m⁴] and dexterity on the grid pitch x roll [rad] for the
    non-redundant (2 legs) and the redundant (3 legs) design. Also the signed det of the 2x2
    non-redundant J† (sign change = singularity curve) and whether the rigid leg lengths stay within
    the actuator range. Arrays are indexed [i_roll, i_pitch]."""
    pitch = np.asarray(pitch, dtype=float)
    roll = np.asarray(roll, dtype=float)
    shape = (roll.size, pitch.size)
    out = {k: np.zeros(shape) for k in ("manip_nr", "manip_r", "dext_nr", "dext_r", "det_jnr")}
    out["in_stroke"] = np.zeros(shape, dtype=bool)
    a, b = int(non_redundant_legs[0]), int(non_redundant_legs[1])
    amin, amax = params.limits.actuator_bounds
    for r, g in enumerate(roll):
        for c, bta in enumerate(pitch):
            lengths, jac, _ = leg_geometry_scalar(params, float(bta), float(g), second_order=False)
            out["manip_nr"][r, c], out["dext_nr"][r, c] = _m_stats(jac, (a, b))
            out["manip_r"][r, c], out["dext_r"][r, c] = _m_stats(jac, (0, 1, 2))
            out["det_jnr"][r, c] = jac[a][0] * jac[b][1] - jac[a][1] * jac[b][0]
            out["in_stroke"][r, c] = all(amin[i] <= lengths[i] <= amax[i] for i in range(3))
        if progress is not None:
            progress()
    out["pitch"] = pitch
    out["roll"] = roll
    return out


def singular_poses(maps: dict, pitch_range, roll_range) -> dict:
    """Where the non-redundant J† changes sign (singularity curve crossing) on the grid, and whether
    any such crossing lies inside the given pitch/roll range [rad]."""
    det = maps["det_jnr"]
    pitch, roll = maps["pitch"], maps["roll"]
    cross = np.zeros(det.shape, dtype=bool)
    cross[:, :-1] |= np.sign(det[:, :-1]) != np.sign(det[:, 1:])
    cross[:-1, :] |= np.sign(det[:-1, :]) != np.sign(det[1:, :])
    cross |= det == 0.0
    rr, cc = np.nonzero(cross)
    poses = [(float(pitch[c]), float(roll[r])) for r, c in zip(rr, cc)]
    inside = [p for p in poses if pitch_range[0] <= p[0] <= pitch_range[1] and roll_range[0] <= p[1] <= roll_range[1]]
    return {"n_grid_cells_singular": len(poses), "in_range": bool(inside), "examples": inside[:5] or poses[:5],
            "min_abs_det_nr": float(np.min(np.abs(det)))}


def stiffness_maps(params: VSMParams, pitch, roll, preload: float = 0.0, progress=None) -> dict:
    """Eigenvalues of K [Nm/rad] at zero load and internal preload s [N] over the grid (Fig. 4.9);
    NaN where the preload violates a limit. Indexed [i_roll, i_pitch]."""
    pitch = np.asarray(pitch, dtype=float)
    roll = np.asarray(roll, dtype=float)
    shape = (roll.size, pitch.size)
    out = {k: np.full(shape, np.nan) for k in ("eig_min", "eig_max", "k_bb", "k_gg", "k_bg")}
    for r, g in enumerate(roll):
        for c, bta in enumerate(pitch):
            res = solve_inverse(params, (bta, g), (0.0, 0.0), "preload", preload=preload)
            if res.success:
                out["eig_min"][r, c], out["eig_max"][r, c] = res.stiffness_eigenvalues
                out["k_bb"][r, c] = res.stiffness_matrix[0, 0]
                out["k_gg"][r, c] = res.stiffness_matrix[1, 1]
                out["k_bg"][r, c] = res.stiffness_matrix[0, 1]
        if progress is not None:
            progress()
    out["pitch"] = pitch
    out["roll"] = roll
    out["preload"] = preload
    return out


def transmission(params: VSMParams, design: dict, n: int = 161) -> dict:
    """Actuator force [N], speed [m/s] and power [W] under Table 3 (thesis 4.3, Fig. 4.4-4.7):
    pure pitch over the pitch design range with f = (1.8 Nm/kg * m, 0) and x' = (15 rad/s, 0),
    pure roll over the roll range with f = (0, 0.25 Nm/kg * m) and x' = (0, 2.5 rad/s)."""
    t3 = design["table3"]
    mass = float(design["body_mass"])
    legs_nr = [int(i) for i in design["non_redundant_legs"]]
    (p0, p1), (r0, r1) = design_range(design)
    cases = {
        "pitch": (np.linspace(p0, p1, n), 0, mass * float(t3["plantarflexion"]["torque_per_kg"]),
                  float(t3["plantarflexion"]["speed"])),
        "roll": (np.linspace(r0, r1, n), 1, mass * float(t3["inversion"]["torque_per_kg"]),
                 float(t3["inversion"]["speed"])),
    }
    out = {}
    for name, (angles, axis, torque, speed) in cases.items():
        f = np.zeros(2)
        f[axis] = torque
        xd = np.zeros(2)
        xd[axis] = speed
        force = np.zeros((n, 3))
        vel = np.zeros((n, 3))
        force_nr = np.full((n, 3), np.nan)
        for k, ang in enumerate(angles):
            pose = (ang, 0.0) if axis == 0 else (0.0, ang)
            _, jac, _ = leg_geometry_scalar(params, pose[0], pose[1], second_order=False)
            j = np.array(jac)
            force[k] = j @ np.linalg.solve(j.T @ j, f)
            vel[k] = j @ xd
            jn = j[legs_nr]
            if abs(np.linalg.det(jn)) > 1e-12:
                force_nr[k, legs_nr] = np.linalg.solve(jn.T, f)
        power = np.abs(force * vel)
        power_nr = np.abs(force_nr * vel)
        out[name] = {"angle": angles, "force": force, "velocity": vel, "power": power, "force_nr": force_nr,
                     "power_nr": power_nr, "torque": torque, "speed": speed,
                     "max_force": float(np.max(np.abs(force))), "max_velocity": float(np.max(np.abs(vel))),
                     "max_power": float(np.max(power)),
                     "max_force_nr": float(np.nanmax(np.abs(force_nr))), "max_power_nr": float(np.nanmax(power_nr))}
    return out


# --------------------------------------------------------------------------------------------
# output
# --------------------------------------------------------------------------------------------
def _write_grid_csv(path: Path, maps: dict, keys) -> None:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["pitch_rad", "roll_rad", *keys])
        for r, g in enumerate(maps["roll"]):
            for c, b in enumerate(maps["pitch"]):
                w.writerow([f"{b:.6g}", f"{g:.6g}", *(f"{float(maps[k][r, c]):.9g}" for k in keys)])


def write_analysis(params: VSMParams, design: dict, out_dir, *, n_pitch=None, n_roll=None, progress=None,
                   progress_total=None) -> dict:
    """Compute all design analyses and write PNG + CSV files into out_dir. Returns a summary dict.

    progress_total(n) is called once with the number of progress() steps that follow."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    maps_cfg = design["maps"]
    n_p = int(n_pitch or maps_cfg["n_pitch"])
    n_r = int(n_roll or maps_cfg["n_roll"])
    (p0, p1), (r0, r1) = design_range(design)
    wp, wr = params.limits.pitch_range, params.limits.roll_range
    # maps cover the Table 3 design range and the rig's work range
    m_p0, m_p1, m_r0, m_r1 = min(p0, wp[0]), max(p1, wp[1]), min(r0, wr[0]), max(r1, wr[1])
    pitch = np.linspace(m_p0, m_p1, n_p)
    roll = np.linspace(m_r0, m_r1, n_r)
    pitch_w = np.linspace(wp[0], wp[1], n_p)
    roll_w = np.linspace(wr[0], wr[1], n_r)
    preloads = [float(s) for s in maps_cfg.get("stiffness_preloads", [0.0])]
    if progress_total is not None:
        progress_total(n_r * (1 + len(preloads)) + 1)
    files = []

    # Fig. 4.3: manipulability and dexterity, non-redundant vs redundant
    mm = manipulability_maps(params, pitch, roll, design["non_redundant_legs"], progress=progress)
    _write_grid_csv(out / "manipulability.csv", mm, ("manip_nr", "manip_r", "dext_nr", "dext_r", "det_jnr"))
    files.append("manipulability.csv")
    ext = [math.degrees(m_p0), math.degrees(m_p1), math.degrees(m_r0), math.degrees(m_r1)]
    fig, axes = plt.subplots(2, 2, figsize=(11, 7))
    for ax, key, title in ((axes[0, 0], "manip_nr", "manipulability det(JtJ), non-redundant [m^4]"),
                           (axes[0, 1], "manip_r", "manipulability det(JtJ), redundant [m^4]"),
                           (axes[1, 0], "dext_nr", "dexterity 1/cond, non-redundant"),
                           (axes[1, 1], "dext_r", "dexterity 1/cond, redundant")):
        im = ax.imshow(mm[key], origin="lower", aspect="auto", extent=ext, cmap="viridis")
        fig.colorbar(im, ax=ax)
        ax.contour(np.degrees(pitch), np.degrees(roll), mm["det_jnr"], levels=[0.0], colors="r", linewidths=1.5)
        ax.add_patch(plt.Rectangle((math.degrees(wp[0]), math.degrees(wr[0])), math.degrees(wp[1] - wp[0]),
                                   math.degrees(wr[1] - wr[0]), fill=False, ls="--", ec="w"))
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("pitch beta [deg]")
        ax.set_ylabel("roll gamma [deg]")
    fig.suptitle("Fig. 4.3: red = non-redundant singularity (det J_nr = 0), dashed = rig work range")
    fig.subplots_adjust(left=0.08, right=0.97, bottom=0.08, top=0.9, wspace=0.3, hspace=0.35)
    fig.savefig(out / "manipulability_dexterity.png", dpi=90)
    plt.close(fig)
    files.append("manipulability_dexterity.png")
    sing_design = singular_poses(mm, (p0, p1), (r0, r1))
    sing_work = singular_poses(mm, wp, wr)

    # Fig. 4.9: stiffness eigenvalues over the work range, zero load
    stiff_summary = {}
    for s in preloads:
        sm = stiffness_maps(params, pitch_w, roll_w, s, progress=progress)
        tag = f"preload_{s:g}N"
        _write_grid_csv(out / f"stiffness_{tag}.csv", sm, ("eig_min", "eig_max", "k_bb", "k_gg", "k_bg"))
        files.append(f"stiffness_{tag}.csv")
        fig, axes = plt.subplots(1, 2, figsize=(11, 4))
        extw = [math.degrees(wp[0]), math.degrees(wp[1]), math.degrees(wr[0]), math.degrees(wr[1])]
        for ax, key, title in ((axes[0], "eig_min", "smaller eigenvalue of K"),
                               (axes[1], "eig_max", "larger eigenvalue of K")):
            im = ax.imshow(sm[key], origin="lower", aspect="auto", extent=extw, cmap="plasma")
            fig.colorbar(im, ax=ax, label="k [Nm/rad]")
            ax.set_title(f"{title}, preload {s:g} N, zero load", fontsize=9)
            ax.set_xlabel("pitch beta [deg]")
            ax.set_ylabel("roll gamma [deg]")
        d0s = sorted({sp.d0 for sp in params.springs})
        fig.suptitle(f"Fig. 4.9: stiffness eigenvalues over the work range (d0 = {'/'.join(f'{v:g}' for v in d0s)} m)")
        fig.subplots_adjust(left=0.08, right=0.97, bottom=0.14, top=0.84, wspace=0.3)
        fig.savefig(out / f"stiffness_{tag}.png", dpi=90)
        plt.close(fig)
        files.append(f"stiffness_{tag}.png")
        stiff_summary[tag] = {"eig_min_range": [float(np.nanmin(sm["eig_min"])), float(np.nanmax(sm["eig_min"]))],
                              "eig_max_range": [float(np.nanmin(sm["eig_max"])), float(np.nanmax(sm["eig_max"]))],
                              "infeasible_cells": int(np.isnan(sm["eig_min"]).sum())}

    # Table 4: actuator force, speed, power
    tr = transmission(params, design)
    with (out / "actuator_table4.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["direction", "torque_Nm", "speed_rad_s", "max_force_N", "max_velocity_m_s", "max_power_W",
                    "max_force_nonredundant_N", "max_power_nonredundant_W"])
        for name in ("roll", "pitch"):
            t = tr[name]
            w.writerow([name, f"{t['torque']:.6g}", f"{t['speed']:.6g}", f"{t['max_force']:.6g}",
                        f"{t['max_velocity']:.6g}", f"{t['max_power']:.6g}", f"{t['max_force_nr']:.6g}",
                        f"{t['max_power_nr']:.6g}"])
    files.append("actuator_table4.csv")
    with (out / "actuator_transmission.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["direction", "angle_rad", *[f"force{i + 1}_N" for i in range(3)],
                    *[f"velocity{i + 1}_m_s" for i in range(3)], *[f"power{i + 1}_W" for i in range(3)]])
        for name in ("roll", "pitch"):
            t = tr[name]
            for k, ang in enumerate(t["angle"]):
                w.writerow([name, f"{ang:.6g}", *(f"{v:.6g}" for v in t["force"][k]),
                            *(f"{v:.6g}" for v in t["velocity"][k]), *(f"{v:.6g}" for v in t["power"][k])])
    files.append("actuator_transmission.csv")
    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex="col")
    for col, name in enumerate(("pitch", "roll")):
        t = tr[name]
        ang = np.degrees(t["angle"])
        for row, (key, unit) in enumerate((("force", "N"), ("velocity", "m/s"), ("power", "W"))):
            ax = axes[row, col]
            for i in range(3):
                ax.plot(ang, t[key][:, i], label=f"act {i + 1}")
            ax.set_ylabel(f"{key} [{unit}]")
            ax.grid(True, alpha=0.3)
        axes[0, col].set_title(f"pure {name}: torque {t['torque']:.4g} Nm, speed {t['speed']:g} rad/s", fontsize=9)
        axes[2, col].set_xlabel(f"{name} [deg]")
        axes[0, col].legend(fontsize=8)
    fig.suptitle("Fig. 4.4-4.7 / Table 4: rigid redundant design, minimum-norm force distribution")
    fig.subplots_adjust(left=0.08, right=0.97, bottom=0.08, top=0.9, wspace=0.3, hspace=0.35)
    fig.savefig(out / "actuator_transmission.png", dpi=90)
    plt.close(fig)
    files.append("actuator_transmission.png")
    if progress is not None:
        progress()

    return {
        "files": files,
        "design_range_rad": {"pitch": [p0, p1], "roll": [r0, r1]},
        "work_range_rad": {"pitch": list(wp), "roll": list(wr)},
        "redundant_never_below_non_redundant": bool(np.all(mm["manip_r"] >= mm["manip_nr"] * (1 - 1e-12))),
        "min_manipulability_redundant": float(mm["manip_r"].min()),
        "min_manipulability_non_redundant": float(mm["manip_nr"].min()),
        "non_redundant_singular_in_design_range": sing_design["in_range"],
        "non_redundant_singular_in_work_range": sing_work["in_range"],
        "non_redundant_singular_examples": sing_design["examples"],
        "stiffness": stiff_summary,
        "table4": {name: {"max_force_N": tr[name]["max_force"], "max_velocity_m_s": tr[name]["max_velocity"],
                          "max_power_W": tr[name]["max_power"], "max_force_nonredundant_N": tr[name]["max_force_nr"],
                          "max_power_nonredundant_W": tr[name]["max_power_nr"]} for name in ("roll", "pitch")},
    }
