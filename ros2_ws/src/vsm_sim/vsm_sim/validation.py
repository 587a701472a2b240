"""Validation of the dynamic rig model against the quasi-static model, as thesis section 4.7 did
with its OpenModelica model.

Load cases (thesis 4.7 / Fig. 4.17-4.21; leg index 0..2 = thesis legs 1..3, leg 3 = front):
  front       the front actuator (index 2) swept from -A to +A of its zero-pose length
  front_rear  the front and the rear-left actuator (indices 2 and 0) together (mixed pitch + roll)
  all         all three actuators together
each as one slow linear motion of `duration` seconds (10 s as in the thesis), A = 20 %.

Setup (as the thesis's section 4.5/4.7 computations): the rig of config/rig.yaml with the spring
half stroke raised to d0 = 0.15 m ("increased by factor ten" for these load cases: with the rig's
0.015 m a 20 % actuator motion would drive the springs past their stroke), actuator limits
widened to the swept range and the work range opened to +-1 rad so the sweep is not cut off;
joint damping 0.05 Nms/rad (sim.yaml). The dynamic model starts at rest in the
quasi-static equilibrium of the first actuator positions; the load unit is enabled in force mode
with 0 N (transparent), as the thesis's model had no load unit.

Compared, over time:
  pose and leg forces of vsm_sim.physics.DynamicRig vs vsm_control.model.quasistatic.solve_forward
  at the dynamic model's actual actuator positions q_a(t) (so the servo lag is not counted as a
  model error);
  stiffness: two more dynamic runs with 0.1 Nm applied about the pitch and the roll axis from the
  start; the deflections against the unloaded run give the compliance columns
  Phi[:, j] = (x_j(t) - x_0(t)) / 0.1 (thesis 4.7), K_id = Phi^-1, whose eigenvalues are compared
  with those of the model's K = stiffness_matrix(params, x_qs, q_a) (eq. 3.18, K = -df/dx).

Relative errors: |dynamic - quasi-static| / max(|quasi-static|, floor) per sample, with the floor
5 % of the case's largest |value| (pose: at least 1 mrad, forces: at least 1 N) so that zero
crossings of a quantity do not divide by ~0; absolute errors are written too. "Steady state" is
t >= settle_fraction * duration (the start transient decays with 2 M / delta ~ 0.6-1.1 s).

Writes to --out: validation.json (numbers), validation_<case>.csv (time series) and
pose_errors.png, force_errors.png, stiffness_errors.png (matplotlib, Agg backend).

    python -m vsm_sim.validation --out build/validation [--duration 10]
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vsm_control.model import params as model_params
from vsm_control.model import quasistatic
from vsm_control.model.stiffness import stiffness_matrix

from vsm_sim.physics import DynamicRig
from vsm_sim.sim_config import SimParams, load_sim_params

LOAD_CASES: dict[str, tuple[int, ...]] = {
    "front": (2,),
    "front_rear": (2, 0),
    "all": (0, 1, 2),
}
THESIS_VALIDATION_STROKE = 0.15   # [m] spring half stroke of thesis 4.5/4.7
PROBE_TORQUE = 0.1                # [Nm] thesis 4.7
POSE_FLOOR = 1e-3                 # [rad] minimum denominator of relative pose errors
FORCE_FLOOR = 1.0                 # [N] minimum denominator of relative force errors
FLOOR_FRACTION = 0.05             # of the case's largest |value|


def validation_params(base=None, amplitude: float = 0.2, spring_stroke: float = THESIS_VALIDATION_STROKE):
    """The rig parameters of the thesis 4.7 validation (see module docstring)."""
    base = base if base is not None else model_params.load_params()
    lo, hi = 1.0 - amplitude - 0.05, 1.0 + amplitude + 0.05
    return base.derive({
        "spring": {"d0": float(spring_stroke), "chamber_a": {"V0": None}, "chamber_b": {"V0": None}},
        "limits": {"actuator_length_fraction": [lo, hi], "pitch_range": [-1.0, 1.0], "roll_range": [-1.0, 1.0]},
        "load_unit": {"limits": {"actuator_length_fraction": [0.5, 1.5]}},
    })


def actuator_trajectory(params, legs, amplitude: float, duration: float):
    """q_a(t) [m]: the listed legs swept linearly from (1 - A) to (1 + A) of their zero-pose length."""
    q0 = np.array(params.zero_pose_lengths, dtype=float)
    mask = np.zeros(3)
    mask[list(legs)] = 1.0

    def q_a(t: float) -> np.ndarray:
        s = min(max(t / duration, 0.0), 1.0)
        return q0 * (1.0 + mask * amplitude * (2.0 * s - 1.0))

    return q_a


@dataclass
class DynamicRun:
    t: np.ndarray            # (n,) [s]
    q_a: np.ndarray          # (n, 3) actual actuator positions [m]
    pose: np.ndarray         # (n, 2) [rad]
    leg_forces: np.ndarray   # (n, 3) [N]
    wall_time: float         # [s]


def run_dynamic(params, sim: SimParams, q_a_of_t, duration: float, sample_dt: float,
                external_torque=(0.0, 0.0)) -> DynamicRun:
    """One dynamic run at the rig cycle, starting in the quasi-static equilibrium of q_a(0)."""
    rig = DynamicRig(params, sim, initial_actuator_positions=q_a_of_t(0.0), external_torque=external_torque)
    rig.set_drives_enabled([True] * 5)           # load unit: force mode, 0 N -> transparent
    dt = sim.cycle_time
    n_steps = int(round(duration / dt))
    every = max(1, int(round(sample_dt / dt)))
    ts, qs, poses, forces = [rig.time], [rig.actuator_positions], [rig.pose], [rig.leg_forces]
    t0 = time.perf_counter()
    for k in range(n_steps):
        rig.set_actuator_targets(q_a_of_t(rig.time))
        rig.step(dt)
        if (k + 1) % every == 0:
            ts.append(rig.time)
            qs.append(rig.actuator_positions)
            poses.append(rig.pose)
            forces.append(rig.leg_forces)
    wall = time.perf_counter() - t0
    return DynamicRun(np.array(ts), np.array(qs), np.array(poses), np.array(forces), wall)


def relative_error(value: np.ndarray, reference: np.ndarray, min_floor: float) -> np.ndarray:
    """|value - reference| / max(|reference|, floor) per column, floor = max(5 % of the column's
    largest |reference|, min_floor)."""
    floor = np.maximum(FLOOR_FRACTION * np.max(np.abs(reference), axis=0), min_floor)
    return np.abs(value - reference) / np.maximum(np.abs(reference), floor)


@dataclass
class CaseResult:
    name: str
    legs: tuple[int, ...]
    t: np.ndarray
    q_a: np.ndarray
    pose_dyn: np.ndarray
    pose_qs: np.ndarray
    force_dyn: np.ndarray
    force_qs: np.ndarray
    k_id: np.ndarray          # (n, 2, 2) identified stiffness [Nm/rad]
    k_model: np.ndarray       # (n, 2, 2) model K at the quasi-static pose
    k_secant: np.ndarray      # (n, 2, 2) the probe method applied to the quasi-static model
    eig_id: np.ndarray        # (n, 2) ascending
    eig_model: np.ndarray     # (n, 2)
    eig_secant: np.ndarray    # (n, 2)
    pose_lag_pred: np.ndarray  # (n, 2) first-order dynamic lag -K^-1 (delta x' + M x'') of the quasi-static path
    pose_rel: np.ndarray
    force_rel: np.ndarray
    stiffness_rel: np.ndarray
    stiffness_rel_secant: np.ndarray   # dynamic identification vs the quasi-static probe (dynamics only)
    secant_rel: np.ndarray             # quasi-static probe vs model K (the probe method's own error)
    steady: np.ndarray        # (n,) bool
    sim_seconds: float
    wall_seconds: float
    summary: dict = field(default_factory=dict)


def run_case(name: str, params, sim: SimParams, duration: float = 10.0, amplitude: float = 0.2,
             sample_dt: float = 0.05, settle_fraction: float = 0.3,
             probe_torque: float = PROBE_TORQUE) -> CaseResult:
    """Run one load case (three dynamic runs) and compare with the quasi-static model."""
    legs = LOAD_CASES[name]
    q_a_of_t = actuator_trajectory(params, legs, amplitude, duration)
    base = run_dynamic(params, sim, q_a_of_t, duration, sample_dt)
    # the probe torque is applied on the end-effector (the model's load torque is then f = -t)
    run_b = run_dynamic(params, sim, q_a_of_t, duration, sample_dt, (probe_torque, 0.0))
    run_g = run_dynamic(params, sim, q_a_of_t, duration, sample_dt, (0.0, probe_torque))
    n = base.t.size
    pose_qs = np.zeros((n, 2))
    force_qs = np.zeros((n, 3))
    k_model = np.zeros((n, 2, 2))
    k_secant = np.zeros((n, 2, 2))
    x0 = None

    def solve(q_a, f, x_start, t, required=True):
        sol = quasistatic.solve_forward(params, q_a, f, x0=x_start)
        if sol.status not in ("ok", "limits_exceeded"):   # force/pressure limits are no model error
            if not required:
                return None
            raise RuntimeError(f"{name}: quasi-static forward solve failed at t = {t:.3f} s: {sol.reason}")
        return sol

    for k in range(n):
        sol = solve(base.q_a[k], np.zeros(2), x0, base.t[k])
        pose_qs[k] = sol.pose
        force_qs[k] = sol.leg_forces
        k_model[k] = stiffness_matrix(params, sol.pose, base.q_a[k])
        x0 = sol.pose
        # probe of the quasi-static model; near the soft end of front_rear the loaded equilibrium can
        # vanish (snap-through, K_min -> 0 under 0.1 Nm): then no secant value (NaN)
        loaded = [solve(base.q_a[k], -probe_torque * e, x0, base.t[k], required=False)
                  for e in (np.array([1.0, 0.0]), np.array([0.0, 1.0]))]
        if all(ld is not None for ld in loaded):
            k_secant[k] = np.linalg.inv(np.column_stack([(ld.pose - sol.pose) / probe_torque for ld in loaded]))
        else:
            k_secant[k] = np.nan
    # first-order dynamic correction of the quasi-static path: M x'' + delta x' = -K (x - x_qs)
    rig = DynamicRig(params, sim)
    damping = np.diag(sim.joint_damping)
    xd = np.gradient(pose_qs, base.t, axis=0)
    xdd = np.gradient(xd, base.t, axis=0)
    pose_lag_pred = np.array([-np.linalg.solve(k_model[k], damping @ xd[k] + rig.mass_matrix(pose_qs[k]) @ xdd[k])
                              for k in range(n)])
    # identified compliance columns (thesis 4.7) and stiffness
    phi = np.stack([(run_b.pose - base.pose) / probe_torque, (run_g.pose - base.pose) / probe_torque], axis=2)
    k_id = np.linalg.inv(phi)
    k_id_sym = 0.5 * (k_id + np.transpose(k_id, (0, 2, 1)))
    eig_id = np.linalg.eigvalsh(k_id_sym)
    eig_model = np.linalg.eigvalsh(k_model)
    has_secant = np.all(np.isfinite(k_secant), axis=(1, 2))
    eig_secant = np.full((n, 2), np.nan)
    eig_secant[has_secant] = np.linalg.eigvalsh(0.5 * (k_secant + np.transpose(k_secant, (0, 2, 1))))[has_secant]
    pose_rel = relative_error(base.pose, pose_qs, POSE_FLOOR)
    force_rel = relative_error(base.leg_forces, force_qs, FORCE_FLOOR)
    stiffness_rel = np.abs(eig_id - eig_model) / np.abs(eig_model)
    stiffness_rel_secant = np.abs(eig_id - eig_secant) / np.abs(eig_secant)
    secant_rel = np.abs(eig_secant - eig_model) / np.abs(eig_model)
    steady = base.t >= settle_fraction * duration
    res = CaseResult(name, legs, base.t, base.q_a, base.pose, pose_qs, base.leg_forces, force_qs, k_id, k_model,
                     k_secant, eig_id, eig_model, eig_secant, pose_lag_pred, pose_rel, force_rel, stiffness_rel,
                     stiffness_rel_secant, secant_rel, steady, 3 * duration,
                     base.wall_time + run_b.wall_time + run_g.wall_time)
    res.summary = summarize(res)
    return res


def summarize(r: CaseResult) -> dict:
    s = r.steady
    asym = np.abs(r.k_id[:, 0, 1] - r.k_id[:, 1, 0]) / np.linalg.norm(r.k_id, axis=(1, 2))
    return {
        "legs_moved": list(r.legs),
        "pose_range_rad": {"beta": [float(r.pose_qs[:, 0].min()), float(r.pose_qs[:, 0].max())],
                           "gamma": [float(r.pose_qs[:, 1].min()), float(r.pose_qs[:, 1].max())]},
        "force_range_N": [float(r.force_qs.min()), float(r.force_qs.max())],
        "model_stiffness_eig_range_Nm_per_rad": [float(r.eig_model.min()), float(r.eig_model.max())],
        "steady_state_from_s": float(r.t[s][0]),
        "pose_rel_err_max": [float(v) for v in r.pose_rel[s].max(axis=0)],
        "pose_rel_err_rms": [float(v) for v in np.sqrt(np.mean(r.pose_rel[s] ** 2, axis=0))],
        "pose_abs_err_max_rad": [float(v) for v in np.abs(r.pose_dyn - r.pose_qs)[s].max(axis=0)],
        "pose_abs_err_max_rad_whole_run": [float(v) for v in np.abs(r.pose_dyn - r.pose_qs).max(axis=0)],
        # what is left of the pose error once the first-order damping/inertia lag is accounted for
        "pose_abs_err_max_rad_after_lag_correction": [
            float(v) for v in np.abs(r.pose_dyn - r.pose_qs - r.pose_lag_pred)[s].max(axis=0)],
        "pose_lag_pred_max_rad": [float(v) for v in np.abs(r.pose_lag_pred)[s].max(axis=0)],
        "force_rel_err_max": [float(v) for v in r.force_rel[s].max(axis=0)],
        "force_rel_err_rms": [float(v) for v in np.sqrt(np.mean(r.force_rel[s] ** 2, axis=0))],
        "force_abs_err_max_N": [float(v) for v in np.abs(r.force_dyn - r.force_qs)[s].max(axis=0)],
        "stiffness_rel_err_max": [float(v) for v in r.stiffness_rel[s].max(axis=0)],
        "stiffness_rel_err_rms": [float(v) for v in np.sqrt(np.mean(r.stiffness_rel[s] ** 2, axis=0))],
        "stiffness_rel_err_vs_quasistatic_probe_max": [float(v) for v in np.nanmax(r.stiffness_rel_secant[s], axis=0)],
        "probe_method_rel_err_max": [float(v) for v in np.nanmax(r.secant_rel[s], axis=0)],
        "samples_without_loaded_quasistatic_equilibrium": int(np.sum(~np.isfinite(r.eig_secant[:, 0]))),
        "identified_K_asymmetry_max": float(asym[s].max()),
        "model_K_offdiag_ratio_max": float(np.max(np.abs(r.k_model[:, 0, 1]) / np.linalg.norm(r.k_model, axis=(1, 2)))),
        "sim_seconds": r.sim_seconds,
        "wall_seconds": r.wall_seconds,
        "realtime_factor": r.sim_seconds / r.wall_seconds,
    }


def write_csv(r: CaseResult, path: Path) -> None:
    header = (["t_s", "q_a0_m", "q_a1_m", "q_a2_m", "beta_dyn_rad", "gamma_dyn_rad", "beta_qs_rad", "gamma_qs_rad",
               "beta_rel_err", "gamma_rel_err"]
              + [f"F{i}_dyn_N" for i in range(3)] + [f"F{i}_qs_N" for i in range(3)]
              + [f"F{i}_rel_err" for i in range(3)]
              + ["k_id_min_Nm_per_rad", "k_id_max_Nm_per_rad", "k_model_min_Nm_per_rad", "k_model_max_Nm_per_rad",
                 "k_min_rel_err", "k_max_rel_err", "steady"])
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for k in range(r.t.size):
            w.writerow([f"{r.t[k]:.4f}", *(f"{v:.9g}" for v in r.q_a[k]), *(f"{v:.9g}" for v in r.pose_dyn[k]),
                        *(f"{v:.9g}" for v in r.pose_qs[k]), *(f"{v:.6g}" for v in r.pose_rel[k]),
                        *(f"{v:.9g}" for v in r.force_dyn[k]), *(f"{v:.9g}" for v in r.force_qs[k]),
                        *(f"{v:.6g}" for v in r.force_rel[k]), *(f"{v:.9g}" for v in r.eig_id[k]),
                        *(f"{v:.9g}" for v in r.eig_model[k]), *(f"{v:.6g}" for v in r.stiffness_rel[k]),
                        int(r.steady[k])])


def write_plots(results: list[CaseResult], out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    specs = [
        ("pose_errors.png", "pose [rad]", lambda r: (r.pose_qs, r.pose_dyn, r.pose_rel), ["beta", "gamma"]),
        ("force_errors.png", "leg force [N]", lambda r: (r.force_qs, r.force_dyn, r.force_rel),
         ["leg 1", "leg 2", "leg 3"]),
        ("stiffness_errors.png", "K eigenvalue [Nm/rad]", lambda r: (r.eig_model, r.eig_id, r.stiffness_rel),
         ["lambda_min", "lambda_max"]),
    ]
    for fname, ylabel, getter, labels in specs:
        fig, axes = plt.subplots(3, len(results), figsize=(5 * len(results), 9), sharex=True, squeeze=False)
        for c, r in enumerate(results):
            ref, dyn, rel = getter(r)
            for j, lab in enumerate(labels):
                axes[0, c].plot(r.t, ref[:, j], label=lab)
                axes[1, c].plot(r.t, dyn[:, j], label=lab)
                axes[2, c].semilogy(r.t, np.maximum(rel[:, j], 1e-12), label=lab)
            axes[0, c].set_title(f"{r.name} (legs {[i + 1 for i in r.legs]} thesis numbering)")
            axes[0, c].set_ylabel(f"quasi-static / model\n{ylabel}")
            axes[1, c].set_ylabel(f"dynamic\n{ylabel}")
            axes[2, c].set_ylabel("relative error")
            axes[2, c].axvline(r.t[r.steady][0], color="k", lw=0.8, ls="--")
            axes[2, c].set_xlabel("t [s]")
            for a in axes[:, c]:
                a.grid(True, alpha=0.3)
                a.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out / fname, dpi=110)
        plt.close(fig)
        files.append(fname)
    return files


def validate(out: Path, duration: float = 10.0, amplitude: float = 0.2, sample_dt: float = 0.05,
             settle_fraction: float = 0.3, cases=tuple(LOAD_CASES), params=None, sim: SimParams | None = None,
             plots: bool = True) -> dict:
    """Run the load cases, write CSV/PNG/JSON to `out`, return the JSON data."""
    out.mkdir(parents=True, exist_ok=True)
    params = params if params is not None else validation_params(amplitude=amplitude)
    sim = sim if sim is not None else load_sim_params()
    results = [run_case(c, params, sim, duration, amplitude, sample_dt, settle_fraction) for c in cases]
    for r in results:
        write_csv(r, out / f"validation_{r.name}.csv")
    files = write_plots(results, out) if plots else []
    data = {
        "description": "dynamic rig model (vsm_sim.physics) vs quasi-static model (vsm_control.model), thesis 4.7",
        "settings": {
            "duration_s": duration, "amplitude": amplitude, "sample_dt_s": sample_dt,
            "settle_fraction": settle_fraction, "probe_torque_Nm": PROBE_TORQUE,
            "spring_d0_m": float(params.spring.d0), "joint_damping_Nms_per_rad": list(sim.joint_damping),
            "cycle_time_s": sim.cycle_time, "substeps": sim.substeps, "chamber_model": sim.chamber_model,
            "relative_error_floor": {"fraction_of_max": FLOOR_FRACTION, "pose_rad": POSE_FLOOR, "force_N": FORCE_FLOOR},
        },
        "cases": {r.name: r.summary for r in results},
        "files": [f"validation_{r.name}.csv" for r in results] + files,
    }
    (out / "validation.json").write_text(json.dumps(data, indent=2) + "\n")
    return data


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("build/validation"), help="output directory")
    ap.add_argument("--duration", type=float, default=10.0, help="duration of each load-case motion [s]")
    ap.add_argument("--amplitude", type=float, default=0.2, help="actuator sweep +-A of the zero-pose length [-]")
    ap.add_argument("--sample-dt", type=float, default=0.05, help="comparison sample interval [s]")
    ap.add_argument("--cases", nargs="+", default=list(LOAD_CASES), choices=list(LOAD_CASES))
    ap.add_argument("--chamber-model", choices=("adiabatic", "thermal"), default=None,
                    help="override sim.yaml springs.chamber_model")
    args = ap.parse_args(argv)
    if not (args.duration > 0 and 0 < args.amplitude < 0.5 and args.sample_dt > 0):
        ap.error("duration and sample-dt must be > 0, amplitude in (0, 0.5)")
    sim = load_sim_params(overrides={"springs": {"chamber_model": args.chamber_model}} if args.chamber_model else None)
    t0 = time.perf_counter()
    data = validate(args.out, args.duration, args.amplitude, args.sample_dt, cases=tuple(args.cases), sim=sim)
    for name, s in data["cases"].items():
        print(f"{name:11s} pose rel err max {np.round(s['pose_rel_err_max'], 5)}  "
              f"force rel err max {np.round(s['force_rel_err_max'], 5)}  "
              f"stiffness rel err max {np.round(s['stiffness_rel_err_max'], 5)}  RTF {s['realtime_factor']:.1f}")
    print(f"wrote {args.out}/validation.json, CSV and PNG files in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
