"""`./vsm calibrate`: identify the rig's parameters and write a calibrated rig file (issue #11).

    ./vsm calibrate --out C [--truth T]                 simulated rig through the driver (ROS, default)
    ./vsm calibrate --out C --rig real -- ...           the real bus (driver_rig.yaml, interface/channel)
    ./vsm calibrate --out C --truth T --executor direct the same script on the in-process simulator (no ROS)

Runs the identification experiment of vsm_control.calibration.experiment (homing, tare, held poses
with spring sweeps) through an executor, fits the parameters the measurements identify
(vsm_control.calibration.fit), and writes
  C                         the calibrated rig file (config/rig.yaml format: geometry, per-leg
                            springs, calibration section with std per parameter and residuals);
  <report>/report.png       residuals before/after, spring laws, identified vs nominal, singular values;
  <report>/summary.txt|json the parameter table, residuals, what the experiment cannot separate,
                            timings, and with --truth the errors against the truth;
  <report>/samples.npz      the raw recordings (vsm_control.calibration.samples), <report>/logs/.
The fit never sees the truth (--truth only builds the simulated rig and, afterwards, the check).
Exit status: 0 written, 1 the experiment or the fit failed, 2 bad arguments or configuration,
3 a service the ROS path needs is missing (the message names it).
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from pathlib import Path

from vsm_control.calibration.experiment import ExperimentAborted, design_experiment, run_experiment
from vsm_control.calibration.fit import fit
from vsm_control.calibration.parameters import nominal_theta
from vsm_control.calibration.report import (calibration_metadata, parameter_rows, plot_report, write_rig_file,
                                            write_summary)
from vsm_control.calibration.samples import Samples
from vsm_control.calibration.settings import load_settings
from vsm_control.config import ConfigError
from vsm_control.model.params import load_params, params_to_dict

EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_MISSING_SERVICE = 3


class MissingService(RuntimeError):
    """A ROS service the calibration needs is not offered (the message names it and who provides it)."""


def _say(msg: str) -> None:
    print(f"[calibrate] {msg}", file=sys.stderr, flush=True)


def parse_args(argv):
    ap = argparse.ArgumentParser(prog="calibrate", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, type=Path, help="calibrated rig file to write (config/rig.yaml format)")
    ap.add_argument("--truth", type=Path, default=None,
                    help="simulated rig's truth file (vsm_sim truth; default: the ideal rig); also checks the result")
    ap.add_argument("--executor", choices=("ros", "direct"), default="ros",
                    help="ros: through the driver and the control unit (default); direct: in-process simulator")
    ap.add_argument("--rig", choices=("sim", "real"), default="sim",
                    help="ros executor: the simulated rig as its own process (default) or the real bus")
    ap.add_argument("--interface", default=None, help="--rig real: python-can interface (default: driver_rig.yaml's)")
    ap.add_argument("--channel", default=None, help="--rig real: CAN channel (default: driver_rig.yaml's)")
    ap.add_argument("--nominal", type=Path, default=None,
                    help="the uncalibrated rig file the experiment is planned with and the fit starts from "
                         "(default: config/rig.yaml)")
    ap.add_argument("--settings", type=Path, default=None,
                    help="calibration settings (default: config/calibration.yaml)")
    ap.add_argument("--report", type=Path, default=None, help="report directory (default: out/calibrate)")
    ap.add_argument("--samples", type=Path, default=None,
                    help="fit these recordings (a samples.npz with its summary.json's tare) "
                         "instead of running the experiment")
    ap.add_argument("--sensor-seed", type=int, default=None,
                    help="direct executor: sensor noise seed (default sim.yaml's)")
    ap.add_argument("--startup-timeout", type=float, default=40.0, help="ros executor: process start-up [s]")
    return ap.parse_args(argv)


def _run_direct(args, settings, nominal, design):
    from vsm_sim.truth import ideal_truth, load_truth

    from .direct import DirectExecutor
    truth = load_truth(args.truth) if args.truth else ideal_truth(nominal)
    return run_experiment(DirectExecutor(truth, nominal, settings, sensor_seed=args.sensor_seed), design, _say)


def _run_ros(args, settings, nominal, design, logs: Path):
    from .ros_executor import ros_session
    with ros_session(args, settings, nominal, logs, _say) as executor:
        return run_experiment(executor, design, _say)


def _recorded(args):
    """(samples, tare) of an earlier run (--samples)."""
    from vsm_control.calibration.parameters import TareResult
    summary = json.loads((args.samples.parent / "summary.json").read_text())
    return Samples.load(args.samples), TareResult(**summary["tare"])


def run(args) -> int:
    report_dir = (args.report or Path("out/calibrate")).resolve()
    logs = report_dir / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    settings = load_settings(args.settings)
    nominal = load_params(args.nominal)
    if not nominal.calibration.is_ideal:
        raise ConfigError(f"{nominal.source}: the nominal rig file already carries a calibration section; identify "
                          "from the uncalibrated file (--nominal config/rig.yaml), so that the driver reports raw "
                          "readings")
    design = design_experiment(nominal, settings.experiment)
    t0 = time.monotonic()
    if args.samples is not None:
        samples, tare = _recorded(args)
        experiment_s, log = 0.0, [f"recordings from {args.samples}"]
    else:
        _say(f"experiment: {len(design.steps)} poses, {design.n_sweeps} sweeps ({args.executor} executor)")
        run_exp = _run_direct if args.executor == "direct" else (lambda *a: _run_ros(*a, logs))
        record = run_exp(args, settings, nominal, design)
        samples, tare, experiment_s, log = record.samples, record.tare, record.duration, record.log
        samples.save(report_dir / "samples.npz")
    _say(f"fitting {len(samples)} samples")
    result = fit(samples, tare, nominal, settings)
    source = (f"./vsm calibrate ({args.executor} executor"
              f"{', simulated rig' if args.rig == 'sim' or args.executor == 'direct' else ', real rig'})")
    metadata = calibration_metadata(result, tare, source, {"nominal": str(nominal.source)})
    params = result.params(nominal, metadata)
    out = write_rig_file(params, args.out, "Calibrated rig parameters written by ./vsm calibrate (issue #11), "
                                           "config/rig.yaml format.\nValues identified from the rig's measurements; "
                                           "calibration.std holds one standard deviation per parameter (SI).")
    if params_to_dict(load_params(out)) != params_to_dict(params):
        raise RuntimeError(f"{out}: the written file does not load back to the identified parameters")
    truth_theta, extra, extra_lines = None, {}, []
    if args.truth is not None:
        from vsm_sim.truth import load_truth

        from . import truth_check
        truth = load_truth(args.truth)
        truth_theta = truth_check.truth_theta(truth, nominal)
        extra["against_truth"] = truth_check.truth_report(nominal, params, truth, result.theta, result.std)
        extra_lines = truth_check.truth_lines(extra["against_truth"])
    rows = parameter_rows(result, truth_theta)
    extra.update({"tare": tare.to_dict(), "experiment_seconds": experiment_s, "total_seconds": time.monotonic() - t0,
                  "experiment_log": log, "calibrated_file": str(out), "executor": args.executor})
    timing = ["", f"experiment {experiment_s:.1f} s, fit {result.seconds:.1f} s"]
    write_summary(report_dir / "summary.txt", report_dir / "summary.json", result, rows, extra, timing + extra_lines)
    png = plot_report(report_dir / "report.png", result, nominal_theta(nominal, tare), rows)
    print((report_dir / "summary.txt").read_text())
    print(f"written: {out}, {png}, {report_dir / 'summary.txt'}, {report_dir / 'summary.json'}")
    return 0


def _interrupt(*_):
    raise KeyboardInterrupt


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        return run(args)
    except MissingService as exc:
        _say(f"failed: {exc}")
        return EXIT_MISSING_SERVICE
    except (ConfigError, FileNotFoundError) as exc:
        _say(f"error: {exc}")
        return EXIT_USAGE
    except (ExperimentAborted, TimeoutError, RuntimeError, ValueError) as exc:
        _say(f"failed: {exc}")
        return EXIT_FAILED
    except KeyboardInterrupt:
        _say("interrupted: every process stopped")
        return 130


if __name__ == "__main__":
    sys.exit(main())
