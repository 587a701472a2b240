"""The identification judged against a simulator's truth (vsm_sim.truth): never seen by the fit.

  * per-parameter errors and their ratio to the reported std (the truth in the fit's frame:
    base points relative to the nominal u, vsm_control.calibration.parameters.theta_of);
  * leg forces and K at held-out configurations (poses and deflections the experiment did not use):
    the issue's "within 2 % (+1 N)" and "K within 3 %";
  * the gait stance as the demo's controller runs it, with the nominal and with the calibrated file:
    the rms error of the stiffness the truth realises against the commanded one (before / after).
"""
from __future__ import annotations

import numpy as np

from vsm_control.calibration import evaluation
from vsm_control.calibration.parameters import NAMES, theta_of
from vsm_control.model import gait
from vsm_control.model.calibration import SensorCalibration
from vsm_control.model.params import VSMParams
from vsm_sim.truth import Truth

HELD_OUT_SEED = 20251111      # the held-out configurations are the same for every run
HELD_OUT_COUNT = 200
HELD_OUT_MAX_FORCE = 300.0    # [N] each leg's true spring force, the experiment's range
GAIT_PHASES = ("predefined_stiffness", "energy_optimal")


def truth_calibration(truth: Truth) -> SensorCalibration:
    """The truth's transducer errors and seal friction in the calibration's terms."""
    imp = truth.imperfections
    return SensorCalibration(force_offset=imp.force_offset, force_gain=imp.force_gain,
                             angle_offset=imp.angle_offset, seal_friction=imp.seal_friction)


def truth_theta(truth: Truth, nominal: VSMParams) -> np.ndarray:
    return theta_of(truth.params, truth_calibration(truth), u_reference=nominal.u)


def held_out(model: VSMParams, truth: Truth, max_force: float = HELD_OUT_MAX_FORCE,
             count: int = HELD_OUT_COUNT, seed: int = HELD_OUT_SEED) -> evaluation.Comparison:
    configs = evaluation.held_out_configurations(truth.params, np.random.default_rng(seed), count, max_force)
    return evaluation.compare(model, truth.params, configs, reference_angle_offset=truth.imperfections.angle_offset)


def gait_errors(model: VSMParams, truth: Truth, margin: float = 0.9) -> dict:
    """{phase: [k_pitch, k_roll] rms relative error of the realised against the commanded K} at the
    model's demo plan (load scale, stiffness targets: evaluation.gait_plan), as ./vsm demo runs it."""
    profile = gait.load_stance_profile()
    plan = evaluation.gait_plan(model, profile, GAIT_PHASES, margin)
    out = {"torque_scale": plan.scale, "targets": plan.targets}
    for phase in GAIT_PHASES:
        check = evaluation.gait_check(model, truth.params, phase, plan.scale, targets=plan.targets[phase])
        out[phase] = check.diagonal_relative_rms.tolist()
    return out


def truth_report(nominal: VSMParams, calibrated: VSMParams, truth: Truth, theta, std) -> dict:
    """Everything above as plain data (JSON), and the lines of the text summary."""
    err = np.asarray(theta) - truth_theta(truth, nominal)
    before, after = held_out(nominal, truth), held_out(calibrated, truth)
    out = {"truth": str(truth.source) if truth.source else None,
           "parameter_error_over_std_max": float(np.max(np.abs(err / std))),
           "parameters": {name: {"error": float(e), "std": float(sd)} for name, e, sd in zip(NAMES, err, std)},
           "held_out": {"nominal": before.summary(), "calibrated": after.summary(),
                        "forces_within_2pct_plus_1N": bool(after.force_within(0.02, 1.0).all()),
                        "k_within_3pct": bool(np.all(after.k_relative_error <= 0.03))}}
    out["gait"] = {}
    for which, model in (("nominal", nominal), ("calibrated", calibrated)):
        try:
            out["gait"][which] = gait_errors(model, truth)
        except ValueError as exc:   # a plan or an equilibrium the model cannot find: said, not hidden
            out["gait"][which] = {"error": str(exc)}
    return out


def truth_lines(report: dict) -> list[str]:
    h = report["held_out"]
    lines = ["", f"against the truth ({report['truth']}):",
             f"  max |error| / std over the parameters: {report['parameter_error_over_std_max']:.2f}",
             f"  held-out configurations ({h['calibrated']['configurations']}, leg forces within "
             f"+-{HELD_OUT_MAX_FORCE:.0f} N):      nominal      calibrated",
             f"    leg force error max [N]        {h['nominal']['force_error_max_N']:10.2f} "
             f"{h['calibrated']['force_error_max_N']:12.3f}",
             f"    K error max / rms [%]          {100 * h['nominal']['k_relative_error_max']:10.2f} "
             f"{100 * h['calibrated']['k_relative_error_max']:12.3f} / "
             f"{100 * h['calibrated']['k_relative_error_rms']:.3f}",
             f"    forces within 2 % + 1 N: {h['forces_within_2pct_plus_1N']}, K within 3 %: {h['k_within_3pct']}"]
    lines.append("  gait stance (demo plan), rms of (K_realised - K_commanded) / K_commanded [pitch, roll] %:")
    for which, g in report["gait"].items():
        if "error" in g:
            lines.append(f"    {which:10s} {g['error']}")
            continue
        for phase in GAIT_PHASES:
            lines.append(f"    {which:10s} {phase:22s} {np.round(100 * np.array(g[phase]), 2).tolist()}"
                         f"  (load scale {g['torque_scale']:.4f}, targets "
                         f"{ {k: round(v, 1) for k, v in g['targets'][phase].items()} })")
    return lines
