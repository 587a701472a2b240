"""The live stiffness estimate (vsm_control.estimation) on the quasi-static rig model: at fixed
actuator lengths the control unit's small load perturbations (±1 Nm steps on both axes, random
signs, every 0.5 s) move the ankle; the estimator identifies K = -df/dx from the measured pose and
f = J†ᵀ(x_m) τ_m with the simulated sensors' noise (sim.yaml: angle 2e-4 rad std, 15-bit quantum;
leg forces 0.5 N std, 0.1 N quantum) and must agree with the true K (the truth's parameters at the
rig's configuration) within its stated uncertainty."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vsm_control.estimation import EstimatorConfig, StiffnessEstimator
from vsm_control.model import kinematics, quasistatic, stiffness
from vsm_control.model.params import load_params
from vsm_sim.quasistatic_rig import QuasiStaticRig
from vsm_sim.truth import load_truth

TRUTH = Path(__file__).resolve().parents[1] / "config" / "truth_moderate.yaml"
ANGLE_STD, ANGLE_QUANTUM = 2e-4, 1.9175e-4     # [rad]
FORCE_STD, FORCE_QUANTUM = 0.5, 0.1             # [N]
DT = 0.01                                        # [s] RigState period
STEP = 1.0                                       # [Nm] perturbation amplitude
SEED = 20261222


def _identify(true_params, model_params, pose=(0.1, 0.05), pitch_stiffness=600.0, seconds=30.0):
    sol = quasistatic.solve_inverse(true_params, pose, (0.0, 0.0), objective="pitch_stiffness",
                                    pitch_stiffness=pitch_stiffness)
    assert sol.success, sol.reason
    rig = QuasiStaticRig(true_params, initial_actuator_positions=sol.actuator_lengths)
    rig.set_drives_enabled([True] * 5)
    rig.set_actuator_targets(sol.actuator_lengths)
    rig.set_load_unit_targets([0.0, 0.0], "force")
    rng = np.random.default_rng(SEED)
    print(f"seed {SEED}")
    est = StiffnessEstimator(EstimatorConfig())
    torque = np.zeros(2)
    for k in range(int(seconds / DT)):
        if k % 50 == 0:
            torque = rng.choice([-STEP, STEP], 2)
        rig.set_external_torque(torque)
        rig.step(DT)
        x = np.round((rig.pose + rng.normal(0.0, ANGLE_STD, 2)) / ANGLE_QUANTUM) * ANGLE_QUANTUM
        tau = np.round((rig.leg_forces + rng.normal(0.0, FORCE_STD, 3)) / FORCE_QUANTUM) * FORCE_QUANTUM
        est.update(x, kinematics.torque_from_leg_forces(model_params, x, tau), rig.actuator_positions)
    k_true = stiffness.stiffness_matrix(true_params, sol.pose, rig.actuator_positions)
    return est.estimate(), k_true


@pytest.mark.parametrize("case", ["ideal", "truth_calibrated"])
def test_estimate_converges_to_the_true_stiffness_within_its_uncertainty(case):
    model = load_params()
    true_params = model if case == "ideal" else load_truth(TRUTH).params
    e, k_true = _identify(true_params, true_params)
    z = (e.stiffness - k_true) / e.std
    print(f"{case}: K identified {e.stiffness.ravel().round(1)} ± {e.std.ravel().round(2)}, true "
          f"{k_true.ravel().round(1)}, z {z.ravel().round(2)}, excitation {e.excitation * 1e3:.2f} mrad")
    assert e.valid and e.samples >= 250
    assert np.all(np.abs(z) < 3.0)                      # within 3 stated standard deviations
    assert np.all(e.std[[0, 1], [0, 1]] < 0.01 * np.abs(np.diag(k_true)))   # and the uncertainty is small
    assert np.all(np.abs(np.diag(e.stiffness) - np.diag(k_true)) < 0.015 * np.diag(k_true))


def test_uncalibrated_model_biases_the_estimate_by_its_jacobian_only():
    """With rig.yaml's J† (attachment points 1 mm off) the torque from the leg forces is ~1 % off:
    the estimate stays within 3 % of the true K, outside its (purely statistical) uncertainty."""
    truth = load_truth(TRUTH)
    e, k_true = _identify(truth.params, load_params())
    rel = np.abs(np.diag(e.stiffness) - np.diag(k_true)) / np.diag(k_true)
    print(f"uncalibrated: K identified {e.stiffness.ravel().round(1)}, true {k_true.ravel().round(1)}, "
          f"diagonal errors {rel.round(4)}")
    assert e.valid and np.all(rel < 0.03)


def test_without_excitation_the_estimate_is_not_valid():
    model = load_params()
    sol = quasistatic.solve_inverse(model, (0.1, 0.05), (0.0, 0.0), objective="min_energy")
    rig = QuasiStaticRig(model, initial_actuator_positions=sol.actuator_lengths)
    rig.set_drives_enabled([True] * 5)
    rig.set_actuator_targets(sol.actuator_lengths)
    rig.set_load_unit_targets([0.0, 0.0], "force")
    rng = np.random.default_rng(SEED)
    est = StiffnessEstimator(EstimatorConfig())
    for _ in range(1000):
        rig.step(DT)
        x = rig.pose + rng.normal(0.0, ANGLE_STD, 2)
        est.update(x, kinematics.torque_from_leg_forces(model, x, rig.leg_forces), rig.actuator_positions)
    e = est.estimate()
    print(f"no excitation: excitation {e.excitation * 1e3:.3f} mrad, valid {e.valid}")
    assert e.samples == 100 and not e.valid and e.excitation < EstimatorConfig().min_excitation
