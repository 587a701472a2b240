"""vsm-model: command line of the VSM model library (no ROS).

  vsm-model inverse --pitch 0.1 --roll 0 --torque 20 0 --stiffness 900 800 --json
  vsm-model forward --actuators 0.30 0.30 0.30 --torque 0 0 --json
  vsm-model stiffness --actuators 0.30 0.30 0.30 [--pitch B --roll G] --json
  vsm-model analysis --out DIR        (PNG + CSV: Fig. 4.3, 4.9, Table 4)
  vsm-model gait --out DIR            (PNG + CSV: thesis 4.6, Fig. 4.15/4.16, Appendix D)

SI units: angles rad (--deg for degrees), lengths m, torques Nm, stiffness Nm/rad, forces N.
Sign conventions as in vsm_control.model: f = J†ᵀτ (torque the legs exert on the end-effector,
the load the ankle carries), τ > 0 = leg pushes, K = -df/dx at fixed q_a (positive definite).
--stiffness takes [k_pitch, k_roll] in pose order [beta, gamma].

--json prints one JSON object with the inputs, the full solution (status, pose, external_torque,
actuator_lengths, spring_deflections, leg_forces, stiffness_matrix, stiffness_eigenvalues,
residuals, iterations, ...) and the parameters used. Exit status: 0 ok, 1 the solve failed (status
says why), 2 bad input.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from .params import ParameterError, load_params


class ProgressBar:
    """Minimal progress bar on stderr (tqdm is not a dependency)."""

    def __init__(self, label: str, total: int = 0, stream=None, enabled: bool = True, width: int = 30):
        self.label = label
        self.total = max(int(total), 0)
        self.count = 0
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.width = width
        self.t0 = time.monotonic()

    def set_total(self, total: int) -> None:
        self.total = max(int(total), 0)
        self._draw()

    def __call__(self, n: int = 1) -> None:
        self.count += n
        self._draw()

    def _draw(self) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        done = self.total and self.count >= self.total
        if not done and now - getattr(self, "_last", 0.0) < 0.2:  # throttle redraws
            return
        self._last = now
        frac = min(self.count / self.total, 1.0) if self.total else 0.0
        filled = int(round(frac * self.width))
        bar = "#" * filled + "." * (self.width - filled)
        self.stream.write(f"\r{self.label} [{bar}] {100 * frac:5.1f}% ({self.count}/{self.total}) "
                          f"{time.monotonic() - self.t0:5.1f}s")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


def _clean(value):
    """JSON-safe: numpy to lists, NaN/inf to None."""
    if isinstance(value, np.ndarray):
        return _clean(value.tolist())
    if isinstance(value, (np.floating, np.integer)):
        return _clean(value.item())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    return value


def _params_block(params) -> dict:
    d = params.to_dict()
    return {"base_points": d["base_points"], "platform_points": d["platform_points"], "u": d["u"],
            "convention": d["convention"], "spring": d["spring"], "springs": d["springs"], "limits": d["limits"],
            "load_unit": d["load_unit"], "calibration": d["calibration"], "source": d["source"]}


UNITS = {"pose": "rad", "external_torque": "Nm", "actuator_lengths": "m", "spring_deflections": "m",
         "leg_forces": "N (positive = leg pushes, eq. 3.17)", "stiffness_matrix": "Nm/rad (K = -df/dx at fixed q_a)",
         "chamber_pressures": "Pa (absolute)", "preload": "N along kernel_direction", "spring_energy": "J"}


def _angle(value: float, deg: bool) -> float:
    return math.radians(value) if deg else value


def _print_solution(out: dict, stream=sys.stdout) -> None:
    w = stream.write
    w(f"status: {out['status']}" + (f" ({out['reason']})" if out.get("reason") else "") + "\n")

    def vec(name, unit, fmt="{:.6g}"):
        v = out.get(name)
        if v is None:
            return
        w(f"  {name:22s} [" + ", ".join("nan" if x is None else fmt.format(x) for x in v) + f"] {unit}\n")

    vec("pose", "rad")
    vec("external_torque", "Nm")
    vec("actuator_lengths", "m")
    vec("spring_deflections", "m")
    vec("leg_forces", "N")
    k = out.get("stiffness_matrix")
    if k is not None:
        w("  stiffness_matrix       [[" + ", ".join("nan" if x is None else f"{x:.6g}" for x in k[0]) + "], ["
          + ", ".join("nan" if x is None else f"{x:.6g}" for x in k[1]) + "]] Nm/rad\n")
    vec("stiffness_eigenvalues", "Nm/rad")
    for key in ("preload", "iterations"):
        if key in out:
            w(f"  {key:22s} {out[key]}\n")
    if out.get("reachable_range"):
        for name, rng in out["reachable_range"].items():
            w(f"  reachable {name:12s} [{rng[0]:.6g}, {rng[1]:.6g}] Nm/rad\n")
    if out.get("residuals"):
        w("  residuals              " + ", ".join(f"{k}={v:.3g}" for k, v in out["residuals"].items()
                                                  if v is not None) + "\n")
    for v in out.get("violations") or []:
        w(f"  violation: {v}\n")


def _emit(args, out: dict) -> int:
    out = _clean(out)
    if args.json:
        sys.stdout.write(json.dumps(out, indent=2, allow_nan=False) + "\n")
    else:
        _print_solution(out)
    return 0 if out.get("status") == "ok" else 1


def _cmd_inverse(args, params) -> int:
    from .quasistatic import solve_inverse

    pose = (_angle(args.pitch, args.deg), _angle(args.roll, args.deg))
    kw = {"objective": args.objective}
    if args.stiffness is not None:
        kw["pitch_stiffness"], kw["roll_stiffness"] = args.stiffness
    if args.pitch_stiffness is not None:
        kw["pitch_stiffness"] = args.pitch_stiffness
    if args.roll_stiffness is not None:
        kw["roll_stiffness"] = args.roll_stiffness
    if args.preload is not None:
        kw["preload"] = args.preload
    if args.weights is not None:
        kw["weights"] = args.weights
    if args.spring_stroke_limits is not None:
        kw["spring_stroke_limits"] = args.spring_stroke_limits
    if args.offline:
        from .gait import offline_limits

        kw["limits"] = offline_limits(params)
    res = solve_inverse(params, pose, tuple(args.torque), report_range=True, **kw)
    out = {"command": "inverse",
           "inputs": {"pose": list(pose), "external_torque": list(args.torque),
                      **{k: v for k, v in kw.items() if k != "limits"}, "offline_limits": bool(args.offline)}}
    out.update(res.to_dict())
    out["units"] = UNITS
    out["params"] = _params_block(params)
    return _emit(args, out)


def _cmd_forward(args, params) -> int:
    from .quasistatic import solve_forward

    x0 = None if args.x0 is None else (_angle(args.x0[0], args.deg), _angle(args.x0[1], args.deg))
    res = solve_forward(params, tuple(args.actuators), tuple(args.torque), x0=x0)
    out = {"command": "forward", "inputs": {"actuator_lengths": list(args.actuators),
                                            "external_torque": list(args.torque), "x0": x0}}
    out.update(res.to_dict())
    out["units"] = UNITS
    out["params"] = _params_block(params)
    return _emit(args, out)


def _cmd_stiffness(args, params) -> int:
    from .quasistatic import solve_forward
    from .stiffness import stiffness

    out = {"command": "stiffness", "inputs": {"actuator_lengths": list(args.actuators)}}
    if args.pitch is not None or args.roll is not None:
        pose = (_angle(args.pitch or 0.0, args.deg), _angle(args.roll or 0.0, args.deg))
        out["inputs"]["pose"] = list(pose)
        st = stiffness(params, pose, tuple(args.actuators))
        status, reason = ("ok", "") if st.positive_definite else (
            "unstable_equilibrium", "K is not positive definite at this configuration")
        out.update({"status": status, "reason": reason, "pose": st.pose, "external_torque": st.torque,
                    "actuator_lengths": st.actuator_lengths, "spring_deflections": st.spring_deflections,
                    "leg_forces": st.leg_forces})
    else:
        out["inputs"]["external_torque"] = list(args.torque)
        fw = solve_forward(params, tuple(args.actuators), tuple(args.torque))
        out.update({"status": fw.status, "reason": fw.reason, "pose": fw.pose, "external_torque": fw.external_torque,
                    "actuator_lengths": fw.actuator_lengths, "spring_deflections": fw.spring_deflections,
                    "leg_forces": fw.leg_forces, "iterations": fw.iterations, "residuals": fw.residuals,
                    "violations": list(fw.violations)})
        if not np.all(np.isfinite(fw.pose)):
            out["units"] = UNITS
            out["params"] = _params_block(params)
            return _emit(args, out)
        st = stiffness(params, fw.pose, tuple(args.actuators))
    out.update({"stiffness_matrix": st.matrix, "stiffness_active": st.active, "stiffness_passive": st.passive,
                "stiffness_eigenvalues": st.eigenvalues, "stiffness_eigenvectors": st.eigenvectors})
    out["units"] = UNITS
    out["params"] = _params_block(params)
    return _emit(args, out)


def _cmd_analysis(args, params) -> int:
    from .analysis import load_design, write_analysis

    design = load_design(args.design)
    bar = ProgressBar("analysis", enabled=not args.quiet)
    try:
        summary = write_analysis(params, design, args.out, n_pitch=args.n_pitch, n_roll=args.n_roll,
                                 progress=bar, progress_total=bar.set_total)
    finally:
        bar.close()
    out = {"command": "analysis", "status": "ok", "out": str(Path(args.out).resolve()), **summary,
           "params": _params_block(params)}
    out = _clean(out)
    if args.json:
        sys.stdout.write(json.dumps(out, indent=2, allow_nan=False) + "\n")
    else:
        sys.stdout.write(f"wrote {len(summary['files'])} files to {out['out']}\n")
        for name, t in summary["table4"].items():
            sys.stdout.write(f"  Table 4 {name:5s}: force {t['max_force_N']:.4g} N, velocity "
                             f"{t['max_velocity_m_s']:.3g} m/s, power {t['max_power_W']:.4g} W\n")
        sys.stdout.write("  non-redundant singular poses in work range: "
                         f"{summary['non_redundant_singular_in_work_range']}, "
                         f"in design range: {summary['non_redundant_singular_in_design_range']}\n")
    return 0


def _cmd_gait(args, params) -> int:
    from .gait import load_stance_profile, run_study, write_study

    profile = load_stance_profile(args.gait)
    n = args.points or int(profile.study.get("n_points", 51))
    modes = len(profile.study.get("modes", {})) or 1
    bar = ProgressBar("gait", total=n * modes * (1 if args.no_rig else 2), enabled=not args.quiet)
    try:
        study = run_study(params, profile, n_points=n, rig_scaled=not args.no_rig, progress=bar)
        summary = write_study(study, profile, args.out)
    finally:
        bar.close()
    out = _clean({"command": "gait", "status": "ok", "out": str(Path(args.out).resolve()), **summary,
                  "params": _params_block(study["params"])})
    if args.json:
        sys.stdout.write(json.dumps(out, indent=2, allow_nan=False) + "\n")
    else:
        sys.stdout.write(f"wrote {len(summary['files'])} files to {out['out']}\n")
        if summary.get("rig_scale") is not None:
            sys.stdout.write(f"  rig-scaled torque factor: {summary['rig_scale']:.4g}\n")
        for name, s in summary["runs"].items():
            unmet = (f" (+{s['stiffness_target_unreachable']} best fits, stiffness target out of reach)"
                     if s["stiffness_target_unreachable"] else "")
            sys.stdout.write(f"  {name:34s} solved {s['solved']}/{s['points']}{unmet}, within rig limits "
                             f"{s['within_rig_limits']}, max |tau| {s['max_abs_leg_force_N']:.4g} N, back error "
                             f"{s['max_back_pose_error_rad']:.2g} rad / {s['max_back_torque_error_Nm']:.2g} Nm\n")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="vsm-model", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.split("\n\n", 1)[1])
    parser.add_argument("--config", type=Path, default=None, help="rig parameter YAML (default config/rig.yaml)")
    sub = parser.add_subparsers(dest="command", required=True)

    def config_opt(p):
        p.add_argument("--config", type=Path, default=argparse.SUPPRESS, help="rig parameter YAML")

    def common(p):
        p.add_argument("--json", action="store_true", help="print one JSON object")
        p.add_argument("--deg", action="store_true", help="angles in degrees instead of rad")
        config_opt(p)

    p = sub.add_parser("inverse", help="actuator lengths for a pose, load and preload objective")
    common(p)
    p.add_argument("--pitch", type=float, required=True, help="beta [rad]")
    p.add_argument("--roll", type=float, required=True, help="gamma [rad]")
    p.add_argument("--torque", type=float, nargs=2, default=[0.0, 0.0], metavar=("F_BETA", "F_GAMMA"),
                   help="load f = J†ᵀτ [Nm]")
    p.add_argument("--stiffness", type=float, nargs=2, metavar=("K_PITCH", "K_ROLL"),
                   help="targets for K_bb, K_gg [Nm/rad] (weighted fit: one free preload)")
    p.add_argument("--pitch-stiffness", type=float, help="target K_bb [Nm/rad]")
    p.add_argument("--roll-stiffness", type=float, help="target K_gg [Nm/rad]")
    p.add_argument("--objective", choices=("pitch_stiffness", "roll_stiffness", "weighted_fit", "min_energy",
                                           "min_force", "preload"),
                   help="default: inferred from the targets, else min_energy")
    p.add_argument("--preload", type=float, help="internal preload s [N] (objective preload)")
    p.add_argument("--weights", type=float, nargs=2, metavar=("W_PITCH", "W_ROLL"), help="weighted-fit weights")
    p.add_argument("--spring-stroke-limits", type=float, nargs=3, metavar=("S1", "S2", "S3"),
                   help="per-leg |q_f| limits [m]")
    p.add_argument("--offline", action="store_true", help="lift the rig's force and pressure limits (thesis study)")

    p = sub.add_parser("forward", help="pose and spring deflections for actuator lengths and a load")
    common(p)
    p.add_argument("--actuators", type=float, nargs=3, required=True, metavar=("L1", "L2", "L3"), help="q_a [m]")
    p.add_argument("--torque", type=float, nargs=2, default=[0.0, 0.0], metavar=("F_BETA", "F_GAMMA"), help="[Nm]")
    p.add_argument("--x0", type=float, nargs=2, metavar=("BETA", "GAMMA"), help="start pose")

    p = sub.add_parser("stiffness", help="K at actuator lengths (forward solve, or at a given pose)")
    common(p)
    p.add_argument("--actuators", type=float, nargs=3, required=True, metavar=("L1", "L2", "L3"), help="q_a [m]")
    p.add_argument("--pitch", type=float, help="evaluate at this pose instead of the equilibrium")
    p.add_argument("--roll", type=float)
    p.add_argument("--torque", type=float, nargs=2, default=[0.0, 0.0], metavar=("F_BETA", "F_GAMMA"),
                   help="load of the forward solve [Nm]")

    p = sub.add_parser("analysis", help="design analysis plots and CSV (Fig. 4.3, 4.9, Table 4)")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--design", type=Path, default=None, help="default config/design_analysis.yaml")
    p.add_argument("--n-pitch", type=int, default=None)
    p.add_argument("--n-roll", type=int, default=None)
    p.add_argument("--json", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    config_opt(p)

    p = sub.add_parser("gait", help="offline gait study plots and CSV (thesis 4.6, Appendix D)")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--gait", type=Path, default=None, help="default config/gait_stance.yaml")
    p.add_argument("--points", type=int, default=None)
    p.add_argument("--no-rig", action="store_true", help="skip the rig-scaled study")
    p.add_argument("--json", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    config_opt(p)
    return parser


COMMANDS = {"inverse": _cmd_inverse, "forward": _cmd_forward, "stiffness": _cmd_stiffness,
            "analysis": _cmd_analysis, "gait": _cmd_gait}


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        params = load_params(args.config)
        return COMMANDS[args.command](args, params)
    except (ParameterError, ValueError, FileNotFoundError) as exc:
        sys.stderr.write(f"vsm-model {args.command}: error: {exc}\n")
        return 2


if __name__ == "__main__":
    sys.exit(main())
