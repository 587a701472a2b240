"""The driver on a truth rig (vsm_sim truth_moderate.yaml: moved attachment points, unequal filling
pressures, dead volume, 10 N seal friction, load-cell offsets and gains, angle offsets, encoder
offsets) with sensor noise: with the rig file calibrated from the truth (support.truth_calibration) it
runs without fault and its corrected measurement (what RigState carries) matches the true forces and
pose within the sensor noise; a stuck or disconnected force sensor still faults; with the ideal
rig.yaml (the model really is wrong there) it faults on the spring-model cross-check.
In-process, the simulator's true state read directly. Units: N, rad, m."""
from __future__ import annotations

import numpy as np
import pytest

from vsm_control.driver.messages import build_rig_state
from vsm_control.driver.states import DriverFault
from vsm_sim.sensors import RigSensors

from support.driver_harness import rig_and_driver

DYNAMIC = {"cycle_period": 0.004}
FORCE_NOISE, ANGLE_NOISE = 0.5, 2.0e-4          # [N], [rad] sim.yaml sensors noise_std
FORCE_COUNT, ANGLE_COUNT = 0.1, 1.9175e-4       # [N], [rad] sim.yaml quanta (the module's counts are finer)


def _move(h, q, what: str) -> None:
    h.command_toward(q, lambda: np.max(np.abs(h.measured().actuator_positions - q)) < 3e-6, what)


def _compare_at_rest(h, truth, samples: int = 100) -> tuple[float, float]:
    """Largest |corrected - true| of the leg forces [N] (VSM and control unit) and of the pose [rad]
    over `samples` cycles, as RigState carries them."""
    f_err, a_err = 0.0, 0.0
    for _ in range(samples):
        h.wait_cycles(1)
        with h.rig._lock:
            true_f = np.concatenate([h.model.leg_forces, h.model.load_unit_forces])
            true_x = h.model.pose
            msg = build_rig_state(h.cycle.snapshot(), None)
        measured_f = np.concatenate([msg.leg_forces, msg.load_unit_forces])
        f_err = max(f_err, float(np.max(np.abs(measured_f - true_f))))
        a_err = max(a_err, float(np.max(np.abs(np.array([msg.pitch, msg.roll]) - true_x))))
    return f_err, a_err


def test_the_calibrated_truth_rig_runs_and_reports_the_true_forces(truth, calibrated):
    gain = min(truth.imperfections.force_gain)
    # one sample: noise (a 4.5 sigma bound over the samples), the sensor's quantum, the module's count,
    # and the sampling skew of force and model state within one cycle
    f_tol = (4.5 * FORCE_NOISE + FORCE_COUNT) / gain + 0.1
    a_tol = 4.5 * ANGLE_NOISE + ANGLE_COUNT + 1e-4
    with rig_and_driver(truth=truth, limits=calibrated, sensors=RigSensors.from_file(), **DYNAMIC) as h:
        assert h.cycle.state == "RUNNING" and all(h.cycle.referenced)
        q0 = h.measured().actuator_positions.copy()
        for dq, what in ((np.array([-0.004, -0.004, -0.004]), "preload"), (np.array([0.003, -0.002, 0.001]), "pose"),
                         (np.zeros(3), "back")):
            _move(h, q0 + dq, what)
            h.wait_cycles(40)
            assert h.cycle.state == "RUNNING", h.cycle.fault_reason
            f_err, a_err = _compare_at_rest(h, truth)
            print(f"{what}: corrected vs true: forces within {f_err:.3f} N (tolerance {f_tol:.3f}), "
                  f"pose within {a_err:.2e} rad (tolerance {a_tol:.2e})")
            assert f_err < f_tol and a_err < a_tol
        # the control unit lets go (zero torque: the ankle free) and takes a torque; still no fault
        h.cycle.command_load(1, torque=[1.5, -0.5])
        h.wait_cycles(150)
        assert h.cycle.state == "RUNNING", h.cycle.fault_reason
        f_err, _ = _compare_at_rest(h, truth, 50)
        assert f_err < f_tol


@pytest.mark.parametrize("fault", ["stick_sensor", "disconnect_sensor"])
def test_a_stuck_or_disconnected_force_sensor_still_faults_on_the_calibrated_rig(truth, calibrated, fault):
    with rig_and_driver(truth=truth, limits=calibrated, sensors=RigSensors.from_file(), **DYNAMIC) as h:
        q0 = h.measured().actuator_positions.copy()
        _move(h, q0 - 0.004, "preload")                    # about -80 N in each leg: a disconnected cell reads 0
        h.wait_cycles(30)
        assert h.cycle.state == "RUNNING"
        getattr(h.faults, fault)("leg_force_2")
        h.command_toward(q0 - np.array([0.004, 0.0, 0.004]), lambda: h.cycle.state == "FAULT", "the cross-check")
        assert h.cycle.fault_reason.startswith("leg 2 sensors implausible"), h.cycle.fault_reason


def test_the_uncalibrated_truth_rig_faults_on_the_cross_check(truth):
    with pytest.raises(DriverFault, match=r"leg \d sensors implausible: measured force .* spring model"):
        with rig_and_driver(truth=truth, sensors=RigSensors.from_file(), **DYNAMIC):
            pass
