"""The ROS path of the identification: the same script through the real driver process and the
simulated rig process (python-can-remote bridge on loopback, real DDS), the controller not running.

  * The executor's motion and recording today (no homing or tare needed): on the ideal rig a held
    pose, one leg's sweep turned by its measured force, the recorded samples consistent with the
    rig file's model to the sensors' noise (the ideal rig is the model), the load cells balanced.
  * The whole tool (`calibrate`, truth_moderate.yaml): homing, the tare state with the simulated
    fixtures, the identification; the rig file must meet the accuracy statement against the truth.
Tolerances: sweep turn-around within 80 N of the stop force (extrapolated by stop_lead_time; a
RigState every 12 ms, DDS latency, the drive's lag, ~3 kN/s force rate near the ends); sweep speed
15 % (the driver steps v * period per cycle, the bridge's SYNC period follows the host's load, and
RigState's stamps jitter); model consistency 2.5 (whitened rms, 1 = noise; the
bridge delivers the cycle's feedback completely, but a late frame can mix two cycles' values).
"""
from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from accuracy import FRICTION_TOL_ROS, Z_MAX_ROS, check_truth_report
from support.cli import domain_for
from vsm_bringup.calibrate.ros_executor import ros_session
from vsm_bringup.system import executable
from vsm_control.calibration.experiment import LoadCellGuard, stop_rule, design_experiment
from vsm_control.calibration.measurement import MeasurementModel, segment_rates
from vsm_control.calibration.parameters import TareResult, nominal_theta
from vsm_control.calibration.samples import SampleBuffer
from vsm_control.calibration.settings import load_settings
from vsm_control.model.params import load_params

pytestmark = pytest.mark.integration

REPO = Path(__file__).resolve().parents[2]
TRUTH_MODERATE = REPO / "ros2_ws/src/vsm_sim/config/truth_moderate.yaml"
STARTUP_TIMEOUT = 40.0     # [s]
CLI_TIMEOUT = 900.0        # [s] the whole identification through ROS on a loaded host (~2-3 min idle)
TURN_OVERSHOOT = 80.0      # [N]
CONSISTENCY = 2.5          # [-] whitened rms


def _args(**kw):
    base = dict(rig="sim", truth=None, interface=None, channel=None, startup_timeout=STARTUP_TIMEOUT)
    base.update(kw)
    return SimpleNamespace(**base)


def test_ros_executor_sweeps_and_records_the_rig(tmp_path):
    settings = load_settings()
    nominal = load_params()
    design = design_experiment(nominal, settings.experiment)
    step = next(s for s in design.steps if abs(s.pose[0] - 0.2) < 1e-9 and s.pose[1] == 0.0)
    sweep = step.sweeps[2]                                  # the front leg
    offsets = np.zeros(5)                                   # the ideal rig: no load-cell offsets
    guard = LoadCellGuard(nominal, offsets, settings.experiment)
    buffer = SampleBuffer()
    with ros_session(_args(), settings, nominal, tmp_path, print, require_services=False) as ex:
        ex.set_load("transparent")
        assert not ex.ramp(step.actuators, settings.experiment.move_speed, None, -1, -1, stop_rule(guard))
        ex.settle(settings.experiment.settle_time)
        ex.set_load("hold")
        ex.settle(settings.experiment.settle_time)
        stop = stop_rule(guard, sweep.leg, -1.0, settings.experiment.stop_force, settings.experiment.stop_lead_time)
        turned = ex.ramp(sweep.extend, settings.experiment.sweep_speed, buffer, 0, sweep.leg, stop)
        assert not ex.ramp(step.actuators, settings.experiment.sweep_speed, buffer, 0, sweep.leg, stop_rule(guard))
        final = np.array(ex.node.rig_state.actuator_positions)
    samples = buffer.freeze()
    assert turned, "the sweep should turn at the stop force before the deflection cap"
    leg_force = samples.forces[:, sweep.leg]
    stop_force = settings.experiment.stop_force
    assert -stop_force - TURN_OVERSHOOT < leg_force.min() < -stop_force + TURN_OVERSHOOT
    np.testing.assert_allclose(final, step.actuators, atol=5e-5)
    speed = np.abs(segment_rates(samples, samples.actuator_positions)[:, sweep.leg])
    assert abs(np.median(speed[speed > 0.5 * settings.experiment.sweep_speed]) - settings.experiment.sweep_speed) \
        < 0.15 * settings.experiment.sweep_speed
    # the recordings are the rig's state: the ideal rig's model explains them to the noise
    tare = TareResult(offsets, np.full(5, 0.5), np.zeros(2), np.full(2, 2e-4), 250)
    model = MeasurementModel(samples, nominal, tare, settings.experiment.min_piston_speed)
    theta = nominal_theta(nominal, tare)
    model.set_whitening(theta)
    assert model.n > 50
    white = model.residuals(theta)
    assert float(np.sqrt(np.mean(white ** 2))) < CONSISTENCY
    print(f"load-cell guard: largest torque imbalance {guard.worst:.2f} Nm (it aborts beyond "
          f"{settings.experiment.balance_tolerance} Nm + {settings.experiment.balance_relative:.0%} of the torques)")


def test_calibrate_through_the_driver(tmp_path):
    """`./vsm calibrate --truth T`: homing, the tare state with the simulated fixtures, the
    identification through the driver, the rig file written and accurate against the truth."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_for(5))           # a domain of its own (support.cli: 1..4 are taken)
    out, report = tmp_path / "calibrated.yaml", tmp_path / "report"
    proc = subprocess.run([executable("vsm_bringup", "calibrate"), "--truth", str(TRUTH_MODERATE), "--out", str(out),
                           "--report", str(report)], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          text=True, timeout=CLI_TIMEOUT)
    print(proc.stdout[-4000:])
    assert proc.returncode == 0, proc.stdout[-3000:]
    check_truth_report(json.loads((report / "summary.json").read_text())["against_truth"],
                       friction_tol=FRICTION_TOL_ROS, z_max=Z_MAX_ROS)
