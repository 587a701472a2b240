"""The force-based loop (vsm_control.controller.force_loop) closed around the dynamic rig model
(vsm_sim.physics.DynamicRig: inertia, servos, chamber thermodynamics, seal friction) in one process:
truth_moderate.yaml's geometry and springs with 20 N seal friction per piston, the controller on
rig.yaml (no calibration), hold-pose mode against a torque on the end-effector. The realised preload
(the truth's kernel direction · the true leg forces) and the pose reach the solution's, no leg
passes the soft limit, and the preload error decays without a limit cycle (stick-slip hunting)."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from vsm_control.controller.force_loop import ForceLoopConfig
from vsm_control.controller.logic import (
    MODE_HOLD_POSE, STATUS_OK, ControllerConfig, RigMeasurement, Setpoint, StiffnessController,
)
from vsm_control.model import kinematics
from vsm_control.model.params import load_params
from vsm_sim.physics import DynamicRig
from vsm_sim.truth import load_truth

TRUTH = Path(__file__).resolve().parents[1] / "config" / "truth_moderate.yaml"
DT, SUBSTEPS = 0.01, 10          # [s] controller step, rig steps per controller step
SOFT_FORCE = 450.0               # [N]


def test_loop_reaches_the_solution_on_the_dynamic_truth_rig_with_20N_seal_friction():
    truth = load_truth(TRUTH)
    rig = DynamicRig(truth.params, imperfections=replace(truth.imperfections, seal_friction=(20.0, 20.0, 20.0)))
    rig.set_drives_enabled([True] * 5)
    rig.set_load_unit_targets([0.0, 0.0], "force")
    rig.set_external_torque((3.0, -2.0))
    ctrl = StiffnessController(load_params(), ControllerConfig(force_loop=ForceLoopConfig(enabled=True)))
    import time
    now = time.monotonic()
    for _ in range(100):
        rig.step(DT / SUBSTEPS)

    def measure():
        ctrl.update_rig(RigMeasurement(now, rig.pose, rig.leg_forces, rig.actuator_positions, True, False))
    measure()
    ctrl.step(now)
    setpoint = Setpoint(0.1, 0.05, 600.0, 700.0, (0.0, 0.0), MODE_HOLD_POSE)
    assert ctrl.set_setpoint(setpoint)[0] == STATUS_OK
    errors, max_force = [], 0.0
    for _ in range(1400):
        now += DT
        measure()
        result = ctrl.step(now)
        assert result.status == STATUS_OK, result.status_text
        rig.set_actuator_targets(result.command)
        for _ in range(SUBSTEPS):
            rig.step(DT / SUBSTEPS)
        state = ctrl.force_loop.state
        errors.append(state.preload_target - state.preload_measured)
        max_force = max(max_force, float(np.max(np.abs(rig.leg_forces))))
    s_true = float(kinematics.kernel_direction(truth.params, rig.pose) @ rig.leg_forces)
    errors = np.array(errors)
    print(f"preload target {result.solution.preload:.2f} N, realised {s_true:.2f} N, correction "
          f"{state.preload_correction:.1f} N; error at 2/4/8/14 s "
          f"{[round(float(errors[int(t / DT) - 1]), 2) for t in (2, 4, 8, 14)]} N; "
          f"pose {rig.pose}, max |tau| {max_force:.1f} N")
    assert abs(s_true - result.solution.preload) < 1.0
    assert np.all(np.abs(rig.pose - setpoint.pose) < 1e-4)
    assert max_force <= SOFT_FORCE
    late = errors[-300:]
    assert np.max(np.abs(late)) < 1.0 and np.ptp(late) < 1.0          # settled, no hunting
