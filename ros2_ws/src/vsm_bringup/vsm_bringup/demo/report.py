"""The gait demo's report: CSV of the sampled telemetry, PNG plots like thesis Fig. 4.14-4.16 and
a summary table of tracking and stiffness errors. Plain numpy/matplotlib, no ROS.

With --truth the rows carry the true K at the measured configuration (demo.truth_eval) and the
summary its rms relative error against the controller's commanded K (the solution's), over all
samples and over the settled ones: those where the rig's actuators have reached the solution's
lengths (measured within SETTLED_TOL per leg; the controller ramps its command at
max_actuator_speed, so after the solution jumps, e.g. between the weighted fit's negative- and
positive-preload branches, the rig passes through other preloads for a while)."""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

SETTLED_TOL = 2e-4     # [m] |measured q_a - solution q_a| per leg for a settled sample

# One row per demo sample; SI units (rad, N, m, Nm, Nm/rad, s).
COLUMNS = [
    "time", "phase", "stance_percent",
    "setpoint_pitch", "setpoint_roll", "load_torque_pitch", "load_torque_roll",
    "target_pitch_stiffness", "target_roll_stiffness",
    "measured_pitch", "measured_roll",
    "commanded_q_a_1", "commanded_q_a_2", "commanded_q_a_3",
    "measured_q_a_1", "measured_q_a_2", "measured_q_a_3",
    "solution_q_a_1", "solution_q_a_2", "solution_q_a_3",
    "solution_leg_force_1", "solution_leg_force_2", "solution_leg_force_3",
    "measured_leg_force_1", "measured_leg_force_2", "measured_leg_force_3",
    "solution_q_f_1", "solution_q_f_2", "solution_q_f_3",
    "measured_q_f_1", "measured_q_f_2", "measured_q_f_3",
    "solution_k_pitch", "solution_k_roll", "solution_k_offdiag",
    "measured_k_pitch", "measured_k_roll",
    "true_k_pitch", "true_k_roll", "true_k_offdiag",
    "controller_status", "rig_enabled",
    "measured_v_a_1", "measured_v_a_2", "measured_v_a_3",
]


def write_csv(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as out:
        writer = csv.DictWriter(out, fieldnames=COLUMNS)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: row.get(k, math.nan) for k in COLUMNS})


def _column(rows, key):
    return np.array([float(r.get(key, math.nan)) for r in rows], dtype=float)


def _rms(x):
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x ** 2))) if x.size else math.nan


def _max_abs(x):
    x = x[np.isfinite(x)]
    return float(np.max(np.abs(x))) if x.size else math.nan


def phase_summary(rows: list[dict]) -> dict:
    """Tracking and stiffness errors of one phase's rows."""
    err_pitch = _column(rows, "measured_pitch") - _column(rows, "setpoint_pitch")
    err_roll = _column(rows, "measured_roll") - _column(rows, "setpoint_roll")
    out = {
        "samples": len(rows),
        "pitch_rms_error_rad": _rms(err_pitch), "pitch_max_error_rad": _max_abs(err_pitch),
        "roll_rms_error_rad": _rms(err_roll), "roll_max_error_rad": _max_abs(err_roll),
        "max_measured_leg_force_N": _max_abs(np.concatenate([
            _column(rows, f"measured_leg_force_{i}") for i in (1, 2, 3)])),
        "leg_force_rms_error_N": _rms(np.concatenate([
            _column(rows, f"measured_leg_force_{i}") - _column(rows, f"solution_leg_force_{i}") for i in (1, 2, 3)])),
    }
    for axis in ("pitch", "roll"):
        target = _column(rows, f"target_{axis}_stiffness")
        solution = _column(rows, f"solution_k_{axis}")
        measured = _column(rows, f"measured_k_{axis}")
        out[f"k_{axis}_solution_range"] = [float(np.nanmin(solution)), float(np.nanmax(solution))] \
            if np.isfinite(solution).any() else [math.nan, math.nan]
        if np.isfinite(target).any():
            out[f"k_{axis}_solution_rel_error_max"] = _max_abs((solution - target) / target)
            out[f"k_{axis}_measured_rel_error_rms"] = _rms((measured - target) / target)
        out[f"k_{axis}_measured_vs_solution_rel_error_rms"] = _rms((measured - solution) / solution)
        true = _column(rows, f"true_k_{axis}")
        if np.isfinite(true).any():
            rel = (true - solution) / solution
            settled = _settled(rows)
            out[f"k_{axis}_true_vs_solution_rel_error_rms"] = _rms(rel)
            out[f"k_{axis}_true_vs_solution_rel_error_rms_settled"] = _rms(rel[settled])
            out["settled_fraction"] = float(np.mean(settled))
    return out


def _settled(rows) -> np.ndarray:
    """Samples whose actuators have reached the controller's solution (SETTLED_TOL)."""
    gap = np.stack([np.abs(_column(rows, f"measured_q_a_{i}") - _column(rows, f"solution_q_a_{i}")) for i in (1, 2, 3)])
    return np.all(gap <= SETTLED_TOL, axis=0)


def add_energy_budgets(summaries: dict, rows_by_phase: dict, params) -> None:
    """Each phase's summary gets 'energy_budget' (demo.energy: spring energy stored and returned,
    actuator work and peak power over the stance, measured from the rows' RigState columns)."""
    from . import energy

    cfg = energy.load_energy_config()
    for phase, rows in rows_by_phase.items():
        q_f = np.stack([_column(rows, f"measured_q_f_{i}") for i in (1, 2, 3)], axis=1)
        summaries[phase]["energy_budget"] = energy.energy_budget(
            _column(rows, "time"), np.stack([_column(rows, f"measured_leg_force_{i}") for i in (1, 2, 3)], axis=1),
            np.stack([_column(rows, f"measured_v_a_{i}") for i in (1, 2, 3)], axis=1),
            energy.spring_energy(params, q_f),
            load=np.stack([_column(rows, "load_torque_pitch"), _column(rows, "load_torque_roll")], axis=1),
            setpoint=np.stack([_column(rows, "setpoint_pitch"), _column(rows, "setpoint_roll")], axis=1),
            window=cfg["smoothing_window"])


def thesis_rigid_figure() -> dict:
    from . import energy

    return energy.load_energy_config()["thesis_rigid"]


def energy_lines(summaries: dict) -> list[str]:
    """The energy budget beside the thesis's rigid-actuator figure (summary.txt)."""
    th = thesis_rigid_figure()
    lines = ["", "energy budget over the stance (measured: leg forces x actuator velocities, spring law at the "
                 "measured deflections):",
             f"{'phase':24s} {'spring stored':>13s} {'returned':>9s} {'act W+':>8s} {'act W-':>8s} "
             f"{'peak P':>8s} {'rigid W+':>9s} {'rigid P':>8s}",
             f"{'':24s} {'[J]':>13s} {'[J]':>9s} {'[J]':>8s} {'[J]':>8s} {'[W]':>8s} {'[J]':>9s} {'[W]':>8s}"]
    for phase, s in summaries.items():
        b = s.get("energy_budget", {})
        if "actuator_work_positive_J" not in b:
            continue
        lines.append(f"{phase:24s} {b['spring_energy_stored_J']:13.4f} {b['spring_energy_returned_J']:9.4f} "
                     f"{b['actuator_work_positive_J']:8.4f} {b['actuator_work_negative_J']:8.4f} "
                     f"{max(b['peak_actuator_power_W']):8.4f} {b.get('rigid_work_positive_J', math.nan):9.4f} "
                     f"{b.get('rigid_peak_power_W', math.nan):8.4f}")
    lines.append(f"peak P: the largest |tau_i v_a,i| of one actuator; rigid: f . dx/dt of the same stance with rigid "
                 f"legs. Thesis (Table 4, rigid actuators, {th['robot_mass']:.0f} kg robot at walking speed): "
                 f"{th['pitch_power']:.0f} W peak for pitch "
                 f"({th['pitch_force']:.0f} N at {th['pitch_velocity']:.3f} m/s), "
                 f"{th['roll_power']:.2f} W for roll; the rig replays the stance scaled in load and slowed in time")
    return lines


def summary_table(summaries: dict, torque_scale: float, body_mass: float) -> str:
    truth = any("k_pitch_true_vs_solution_rel_error_rms" in s for s in summaries.values())
    lines = [f"gait load scale: {torque_scale:.4f} of a {body_mass:.0f} kg robot's stance torque "
             f"(peak {1.8 * body_mass * torque_scale:.2f} Nm of {1.8 * body_mass:.0f} Nm), "
             "from the rig's limits with margin",
             "",
             f"{'phase':24s} {'pitch rms':>10s} {'pitch max':>10s} {'roll rms':>10s} {'roll max':>10s} "
             f"{'|tau| max':>10s} {'k_p err':>9s} {'k_r err':>9s}"
             + (f" {'true k_p':>9s} {'true k_r':>9s}" if truth else ""),
             f"{'':24s} {'[mrad]':>10s} {'[mrad]':>10s} {'[mrad]':>10s} {'[mrad]':>10s} {'[N]':>10s} "
             f"{'[%]':>9s} {'[%]':>9s}" + (f" {'[%]':>9s} {'[%]':>9s}" if truth else "")]
    for phase, s in summaries.items():
        kp = s.get("k_pitch_measured_rel_error_rms", s["k_pitch_measured_vs_solution_rel_error_rms"])
        kr = s.get("k_roll_measured_rel_error_rms", s["k_roll_measured_vs_solution_rel_error_rms"])
        line = (f"{phase:24s} {1e3 * s['pitch_rms_error_rad']:10.3f} {1e3 * s['pitch_max_error_rad']:10.3f} "
                f"{1e3 * s['roll_rms_error_rad']:10.3f} {1e3 * s['roll_max_error_rad']:10.3f} "
                f"{s['max_measured_leg_force_N']:10.1f} {100 * kp:9.2f} {100 * kr:9.2f}")
        if truth:
            line += (f" {100 * s.get('k_pitch_true_vs_solution_rel_error_rms', math.nan):9.2f}"
                     f" {100 * s.get('k_roll_true_vs_solution_rel_error_rms', math.nan):9.2f}")
        lines.append(line)
    lines.append("")
    lines.append("k err: rms relative error of the stiffness computed from the measured leg forces and pose "
                 "against the target (predefined) or against the commanded solution (energy-optimal)")
    if truth:
        lines.append("true k: rms relative error of the truth's stiffness at the measured configuration (the "
                     "simulated rig's own parameters) against the controller's commanded K")
        for phase, s in summaries.items():
            if "settled_fraction" in s:
                lines.append(f"  {phase}: {100 * s['settled_fraction']:.0f} % of the samples settled (actuators at the "
                             f"solution's lengths), "
                             f"there true k_p {100 * s['k_pitch_true_vs_solution_rel_error_rms_settled']:.2f} %, "
                             f"true k_r {100 * s['k_roll_true_vs_solution_rel_error_rms_settled']:.2f} %")
    lines += energy_lines(summaries)
    return "\n".join(lines)


def plot_report(out_dir: Path, rows_by_phase: dict, torque_scale: float) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    for phase, rows in rows_by_phase.items():
        pct = _column(rows, "stance_percent")
        fig, axes = plt.subplots(4, 1, figsize=(9, 12), sharex=True)
        ax = axes[0]
        ax.plot(pct, np.degrees(_column(rows, "setpoint_pitch")), "k--", label="setpoint pitch")
        ax.plot(pct, np.degrees(_column(rows, "measured_pitch")), label="measured pitch")
        ax.plot(pct, np.degrees(_column(rows, "setpoint_roll")), "k:", label="setpoint roll")
        ax.plot(pct, np.degrees(_column(rows, "measured_roll")), label="measured roll")
        ax.set_ylabel("angle [deg]")
        ax2 = ax.twinx()
        ax2.plot(pct, _column(rows, "load_torque_pitch"), "r-", alpha=0.4, label="load torque f_pitch")
        ax2.set_ylabel("load torque [Nm]", color="r")
        ax.legend(loc="upper left", fontsize=8)
        ax.set_title(f"{phase}: stance on the simulated rig (gait load x {torque_scale:.3f})")
        ax = axes[1]
        for i in (1, 2, 3):
            line, = ax.plot(pct, _column(rows, f"measured_leg_force_{i}"), label=f"measured leg {i}")
            ax.plot(pct, _column(rows, f"solution_leg_force_{i}"), "--", color=line.get_color(),
                    label=f"solution leg {i}")
        ax.set_ylabel("leg force [N]")
        ax.legend(fontsize=7, ncol=3)
        ax = axes[2]
        for i in (1, 2, 3):
            line, = ax.plot(pct, 1e3 * _column(rows, f"measured_q_f_{i}"), label=f"measured spring {i}")
            ax.plot(pct, 1e3 * _column(rows, f"solution_q_f_{i}"), "--", color=line.get_color(),
                    label=f"solution spring {i}")
        ax.set_ylabel("spring deflection q_f [mm]")
        ax.legend(fontsize=7, ncol=3)
        ax = axes[3]
        for axis in ("pitch", "roll"):
            line, = ax.plot(pct, _column(rows, f"measured_k_{axis}"), label=f"k_{axis} from measurements")
            ax.plot(pct, _column(rows, f"solution_k_{axis}"), "--", color=line.get_color(), label=f"k_{axis} solution")
            true = _column(rows, f"true_k_{axis}")
            if np.isfinite(true).any():
                ax.plot(pct, true, "-.", color=line.get_color(), label=f"k_{axis} truth (measured configuration)")
            target = _column(rows, f"target_{axis}_stiffness")
            if np.isfinite(target).any():
                ax.plot(pct, target, ":", color=line.get_color(), label=f"k_{axis} target")
        ax.set_ylabel("stiffness [Nm/rad]")
        ax.set_xlabel("stance [%]")
        ax.legend(fontsize=7, ncol=3)
        fig.tight_layout()
        path = out_dir / f"gait_{phase}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        written.append(path)
    return written
