"""The direct executor: the identification script on vsm_sim's dynamic rig in this process, no ROS.

It stands in for the driver and the simulated devices, so that many truths can be identified in a
test in seconds (the ROS executor runs the same script through the real driver):
  * the rig: vsm_sim.physics.DynamicRig of the truth (its geometry, per-leg springs, seal friction),
    stepped at sim.yaml's cycle (2 ms);
  * the sensors: the truth's transducers (vsm_sim.sensors.transduced: load-cell gain/offset, angle
    offset), then sim.yaml's noise model (vsm_sim.sensors.RigSensors); drive encoders count from the
    truth's power-up encoder offsets until home() references them (vsm_sim.devices.drive: after
    homing the counter reads the true coordinate to the count quantum);
  * the driver: actuator targets validated (vsm_control.driver.safety.validate_actuator_command) and
    rate-limited at the commanded speed; every cycle's feedback checked by the driver's
    FeedbackMonitor (500 N, 10 bar, strokes, work range, the plausibility cross-check with the
    calibration's tolerance, config/calibration.yaml driver) with the nominal rig file: a violation
    aborts as the driver's fault would; one sample per sample_period (the RigState rate);
  * the fixtures of the tare state (vsm_interfaces/SetFixture: springs vented, control unit detached,
    ankle pinned): every true force 0 and the pose 0, read through the same sensor models.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from vsm_control.calibration.experiment import ExperimentAborted
from vsm_control.calibration.parameters import TareResult
from vsm_control.calibration.settings import CalibrationSettings
from vsm_control.driver.safety import (CommandRejected, FeedbackMonitor, Measurement, load_safety_limits,
                                       validate_actuator_command)
from vsm_control.model.params import VSMParams
from vsm_sim.physics import DynamicRig
from vsm_sim.sensors import RigSensors, transduced
from vsm_sim.sim_config import load_sim_params
from vsm_sim.truth import Truth

ARRIVED = 2e-5            # [m] a ramp has arrived when every actuator is this close to its target
RAMP_SLACK = 2.0          # [s] a ramp taking this much longer than distance / speed has stalled


class DirectExecutor:
    """Executor (vsm_control.calibration.experiment) on the in-process dynamic rig of `truth`.

    `nominal` the rig file the driver would run with (its limits and cross-check), `sensor_seed`
    the sensor noise's seed (default sim.yaml's), `stuck_force_channel` fault injection: that raw
    force channel (0-2 VSM legs, 3-4 control-unit legs) keeps reading its tare value, a stuck load
    cell (as vsm_sim.faults stick_sensor on the bus)."""

    def __init__(self, truth: Truth, nominal: VSMParams, settings: CalibrationSettings, sensor_seed: int | None = None,
                 stuck_force_channel: int | None = None):
        self.truth = truth
        self.sim = load_sim_params()
        self.rig = DynamicRig(params=truth.params, sim=self.sim, imperfections=truth.imperfections)
        self.sensors = RigSensors.from_file(seed=sensor_seed)
        self.dt = self.sim.cycle_time
        self.sample_steps = max(1, round(settings.experiment.sample_period / self.dt))
        limits = load_safety_limits(params=nominal)
        self.limits = replace(limits, plausibility_tolerance=settings.plausibility_force_tolerance)
        self.monitor = FeedbackMonitor(self.limits)
        self.encoder_offset = np.array(truth.imperfections.encoder_offset[:3], dtype=float)
        self.homed = bool(np.all(self.encoder_offset == 0.0))
        self.rig.set_drives_enabled([True] * 5)
        self.rig.set_load_unit_targets([0.0, 0.0], "force")
        self.setpoint = self.rig.actuator_positions + self.encoder_offset    # in the drives' frame
        self.goal = self.setpoint.copy()
        self.speed = 0.0
        self.steps = 0
        self.last = None
        # [N] largest |measured - nominal model| leg force of the samples (cross-check's margin)
        self.max_mismatch = 0.0
        self.stuck = stuck_force_channel

    # ---- the driver's cycle ----------------------------------------------------------------------
    def _read(self):
        r = self.sensors.read(transduced(self.rig, self.truth.imperfections))
        q_a = r.actuator_positions + self.encoder_offset
        if self.stuck is not None:
            legs, lu = r.leg_forces.copy(), r.load_unit_forces.copy()
            (legs if self.stuck < 3 else lu)[self.stuck % 3] = self.truth.imperfections.force_offset[self.stuck]
            r = replace(r, leg_forces=legs, load_unit_forces=lu)
        return r, q_a

    def _cycle(self) -> bool:
        """One rig cycle, its feedback checked as the driver checks every cycle; True when a sample
        is due (then self.last holds it)."""
        step = self.speed * self.dt
        self.setpoint = self.setpoint + np.clip(self.goal - self.setpoint, -step, step)
        self.rig.set_actuator_targets(self.setpoint - self.encoder_offset)
        self.rig.step(self.dt)
        self.steps += 1
        r, q_a = self._read()
        measurement = Measurement(q_a, r.leg_forces, r.pose, r.load_unit_positions, r.load_unit_forces)
        problem = self.monitor.check(measurement)
        if problem:
            self.rig.set_drives_enabled([False] * 5)
            raise ExperimentAborted(f"the driver would fault: {problem}")
        if self.steps % self.sample_steps:
            return False
        model = self.monitor.model_forces(measurement)
        self.max_mismatch = max(self.max_mismatch, float(np.max(np.abs(np.array(model) - r.leg_forces))))
        self.last = (self.rig.time, q_a, self.rig.actuator_velocities, r.pose,
                     np.concatenate([r.leg_forces, r.load_unit_forces]))
        return True

    # ---- Executor ------------------------------------------------------------------------------------
    def home(self) -> None:
        """The drives' homing: the counters read the true coordinate from now on (count quantum in
        the sensor model); the setpoint moves into the referenced frame with them."""
        self.setpoint = self.setpoint - self.encoder_offset
        self.goal = self.goal - self.encoder_offset
        self.encoder_offset = np.zeros(3)
        self.homed = True

    def tare(self, samples: int) -> TareResult:
        """Readings in the tare state: true forces 0 (springs vented, control unit detached), pose 0
        (pinned), through the truth's transducers and the noise model."""
        imp = self.truth.imperfections
        raw_f = np.array([np.concatenate([self.sensors.leg_forces(np.array(imp.force_offset[:3])),
                                          self.sensors.load_unit_forces(np.array(imp.force_offset[3:5]))])
                          for _ in range(samples)])
        raw_a = np.array([self.sensors.pose(np.array(imp.angle_offset)) for _ in range(samples)])
        return TareResult(force_offsets=raw_f.mean(axis=0), force_std=raw_f.std(axis=0, ddof=1),
                          angle_offsets=raw_a.mean(axis=0), angle_std=raw_a.std(axis=0, ddof=1), samples=samples)

    def set_load(self, mode: str) -> None:
        if mode == "transparent":
            self.rig.set_load_unit_targets([0.0, 0.0], "force")
        elif mode == "hold":
            self.rig.set_load_unit_targets(self.rig.load_unit_positions, "position")
        else:
            raise ValueError(f"load mode {mode!r}: 'transparent' or 'hold'")

    def ramp(self, target, speed, record, segment, sweep_leg, stop) -> bool:
        if not self.homed:
            raise ExperimentAborted("the drives are not homed (positions not referenced)")
        try:
            goal, speed = validate_actuator_command(self.limits, target, speed)
        except CommandRejected as exc:
            raise ExperimentAborted(f"the driver would reject the command: {exc}") from None
        self.goal, self.speed = goal, speed
        distance = float(np.max(np.abs(goal - self.setpoint)))
        deadline = self.rig.time + distance / speed + RAMP_SLACK
        while True:
            if not self._cycle():
                continue
            t, q_a, v, pose, forces = self.last
            if record is not None:
                record.append(t, q_a, v, pose, forces, segment, sweep_leg)
            if stop is not None and stop(self.last):
                return True
            if np.array_equal(self.setpoint, self.goal) and np.max(np.abs(q_a - goal)) < ARRIVED:
                return False
            if t > deadline:
                raise ExperimentAborted(f"actuators did not reach {goal.tolist()} m (at {q_a.tolist()} m)")

    def settle(self, duration: float) -> None:
        for _ in range(max(1, math.ceil(duration / self.dt))):
            self._cycle()

    def finish(self) -> None:
        self.rig.set_load_unit_targets([0.0, 0.0], "force")
