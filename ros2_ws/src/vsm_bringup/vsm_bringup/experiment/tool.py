"""`./vsm experiment stiffness --out DIR [--truth PATH] [--params PATH] [--config PATH]` (issue #15):
measure the rig's stiffness map.

Over the grid of config/stiffness_experiment.yaml (poses x preloads) the actuators are held at the
model's lengths and the control unit applies small torque steps; K = -df/dx at fixed actuator
lengths is identified from the settled poses by least squares, with standard deviations
(vsm_bringup.experiment: plan, runner, identification, evaluation). Writes into DIR:
  stiffness_map.csv          one row per grid point (measured pose and q_a, identified K and its std,
                             the model's K, with --truth the true and the nominal model's K, errors)
  k_map_model.png            identified vs the model's K (--params, default config/rig.yaml), errors
  k_map_truth.png            with --truth: identified vs the truth's K, errors
  holds.csv                  every hold: commanded and measured torque, mean pose and its standard error
  summary.txt / summary.json max and rms error per entry for each comparison (with --truth also the
                             model's before (config/rig.yaml) and after calibration (--params) against
                             the truth), the tolerances' checks
  logs/                      the rig's and the driver's logs
--truth only builds the simulated rig and, afterwards, the comparison: the identification never sees it.
Exit status: 0 written, 1 the rig refused or faulted (the message says why), 2 bad arguments,
configuration or grid (nothing was started).
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from contextlib import nullcontext
from pathlib import Path

import numpy as np

from vsm_control.config import ConfigError
from vsm_control.model.params import load_params

from . import evaluation, report
from .holds import ExperimentFailed, StartupFailed
from .identification import identify
from .plan import PlanError, make_plan
from .settings import load_settings

EXIT_FAILED = 1
EXIT_USAGE = 2


class UsageError(ValueError):
    """A bad argument: the message names it."""


def _say(msg: str) -> None:
    print(f"[experiment] {msg}", file=sys.stderr, flush=True)


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(message)


def parse_args(argv):
    ap = _Parser(prog="experiment", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="experiment", required=True)
    st = sub.add_parser("stiffness", help="identify K over a grid of poses and preloads")
    st.add_argument("--out", required=True, type=Path, help="output directory")
    st.add_argument("--truth", type=Path, default=None,
                    help="simulated rig's truth file (vsm_sim truth; default: the ideal rig); adds the true K")
    st.add_argument("--params", type=Path, default=None,
                    help="rig file of the driver and the model (config/rig.yaml format, e.g. ./vsm calibrate's "
                         "output); default config/rig.yaml")
    st.add_argument("--config", type=Path, default=None,
                    help="experiment settings (default config/stiffness_experiment.yaml)")
    st.add_argument("--executor", choices=("ros", "direct"), default="ros",
                    help="ros: the simulated rig and the driver as processes over DDS (default); direct: the "
                         "dynamic rig model in this process (a fast check of the method, no ROS)")
    st.add_argument("--rig", choices=("process", "in-driver"), default="process",
                    help="ros executor: the simulated rig as its own process behind a loopback CAN bridge (default, "
                         "10 ms cycle) or beside the driver in one process on the virtual bus (2 ms cycle)")
    st.add_argument("--startup-timeout", type=float, default=60.0, help="[s]")
    return ap.parse_args(argv)


def _check_file(path: Path | None, what: str) -> None:
    if path is not None and not path.is_file():
        raise UsageError(f"{what} {path}: no such file")


def prepare(args):
    """Everything checked before a process starts: (settings, params, nominal, truth, plan)."""
    for path, what in ((args.truth, "--truth"), (args.params, "--params"), (args.config, "--config")):
        _check_file(path, what)
    if args.out.exists() and not args.out.is_dir():
        raise UsageError(f"--out {args.out}: exists and is not a directory")
    if not args.startup_timeout > 0:
        raise UsageError(f"--startup-timeout must be > 0, got {args.startup_timeout}")
    settings = load_settings(args.config)
    try:
        params = load_params(args.params) if args.params else load_params()
        nominal = load_params()
    except (ValueError, KeyError, TypeError) as exc:
        raise UsageError(f"--params {args.params}: not a rig file: {exc}") from None
    truth = None
    if args.truth is not None:
        from vsm_bringup.demo.truth_eval import TruthStiffness
        try:
            truth = TruthStiffness(args.truth, params)
        except (ValueError, KeyError, TypeError) as exc:
            raise UsageError(f"--truth {args.truth}: not a truth file: {exc}") from None
    return settings, params, nominal, truth, make_plan(params, settings)


def _measure(runner, plan, params, truth, nominal, out, rows, hold_rows) -> None:
    """Every grid point through `runner`: holds, identification, the row (appended to `rows`)."""
    for point in plan:
        holds = runner.run_point(point)
        # the torque the control unit's load cells measured (J_lu^T F_lu), not the commanded one: the
        # drives' force command has a resolution of its own (percents of a 0.2-0.6 Nm step)
        ident = identify([h.measured_torque for h in holds], [h.pose for h in holds], [h.pose_sem for h in holds])
        hold_rows += [{"grid_index": point.index, "hold": j, **report.hold_columns(h)} for j, h in enumerate(holds)]
        report.write_holds(out / "holds.csv", hold_rows)
        row = evaluation.point_row(point, holds, ident, params, truth, nominal)
        rows.append(row)
        _say(f"point {point.index + 1}/{len(plan)} pitch {point.pitch:+.3f} roll {point.roll:+.3f} "
             f"preload {point.preload:.0f} N: K_id [{row['k_identified_pitch']:.2f}, {row['k_identified_roll']:.2f}, "
             f"{row['k_identified_offdiag']:.2f}] model [{row['k_model_pitch']:.2f}, {row['k_model_roll']:.2f}, "
             f"{row['k_model_offdiag']:.2f}]" + (f" true [{row['k_true_pitch']:.2f}, {row['k_true_roll']:.2f}, "
                                                  f"{row['k_true_offdiag']:.2f}]" if truth else "") + " Nm/rad")


def run(args) -> int:
    settings, params, nominal, truth, plan = prepare(args)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    logs = out / "logs"
    if args.truth is not None and args.params is None and args.executor == "ros":
        _say("--truth without --params: the driver's spring-model cross-check will likely refuse the "
             "uncalibrated rig (calibrate first: ./vsm calibrate --truth T --out C)")
    def session():
        if args.executor == "direct":
            from .direct import DirectRunner
            return nullcontext(DirectRunner(args.truth, params, settings, _say))
        from .runner import rig_session
        return rig_session(args, args.params, logs, _say, settings, params)
    per_point = sum(len(p.torques) for p in plan) * (settings.settle_time + settings.average_time)
    _say(f"{len(plan)} grid points, {len(settings.pattern)} holds each: about {per_point / 60:.1f} min of holds")
    t0 = time.monotonic()
    rows, hold_rows = [], []
    for attempt in range(1, settings.startup_attempts + 1):
        try:
            with session() as runner:
                _measure(runner, plan, params, truth, nominal, out, rows, hold_rows)
            break
        except StartupFailed as exc:
            if attempt == settings.startup_attempts:
                raise
            _say(f"{exc}; starting the processes again ({attempt}/{settings.startup_attempts})")
    duration = time.monotonic() - t0

    duration = time.monotonic() - t0
    report.write_csv(out / "stiffness_map.csv", rows, truth is not None)
    pngs = [report.plot_map(out / "k_map_model.png", rows, "model", "model")]
    if truth is not None:
        pngs.append(report.plot_map(out / "k_map_truth.png", rows, "true", "true"))
    errors = evaluation.error_summary(rows)
    tolerances = {"identified_vs_model": settings.model_tolerance}
    if truth is not None:
        tolerances["identified_vs_true"] = settings.truth_tolerance
    checks = {name: bool(all(e["max"] <= tol for e in errors[name].values())) for name, tol in tolerances.items()
              if name in errors}
    summary = {"points": len(rows), "errors": errors, "checks": checks, "tolerances": tolerances,
               "torque_steps": {a: sorted({round(r[f"torque_step_{a}"], 4) for r in rows}) for a in ("pitch", "roll")},
               "median_reduced_chi2": float(np.median([r["reduced_chi2"] for r in rows])),
               "duration_s": duration, "params": str(args.params) if args.params else "config/rig.yaml",
               "truth": str(args.truth) if args.truth else None,
               "config": str(settings.source), "executor": args.executor}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    lines = report.summary_lines(summary, tolerances)
    (out / "summary.txt").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"written: {out / 'stiffness_map.csv'}, {', '.join(str(p) for p in pngs)}, {out / 'summary.txt'}, "
          f"{out / 'summary.json'}")
    return 0


def _interrupt(*_):
    raise KeyboardInterrupt


def main(argv=None) -> int:
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        args = parse_args(sys.argv[1:] if argv is None else argv)
        return run(args)
    except (UsageError, ConfigError, PlanError, FileNotFoundError) as exc:
        _say(f"error: {exc}")
        return EXIT_USAGE
    except (ExperimentFailed, TimeoutError, RuntimeError) as exc:
        _say(f"failed: {exc}")
        return EXIT_FAILED
    except KeyboardInterrupt:
        _say("interrupted: every process stopped")
        return 130


if __name__ == "__main__":
    sys.exit(main())
