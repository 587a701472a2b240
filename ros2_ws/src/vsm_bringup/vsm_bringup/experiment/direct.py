"""The direct executor of the stiffness experiment: vsm_sim's dynamic rig in this process, no ROS
(`--executor direct`; the ROS runner, vsm_bringup.experiment.runner, is the default and the rig's
path). Like vsm_bringup.calibrate.direct it stands in for the driver and the simulated devices:
  * the rig: vsm_sim.physics.DynamicRig of the truth (or the ideal rig of config/rig.yaml), stepped
    at sim.yaml's cycle; the drives homed (encoders read the true q_a to their quantum);
  * the sensors: the truth's transducers, then sim.yaml's noise model; the readings corrected with
    the rig file's calibration as the driver corrects them;
  * the control unit in torque mode: leg forces J_lu^-T t at the measured pose (as the driver's
    validate_load_command maps them), applied by its force loop;
  * one reading every `sample_period` (the driver's RigState rate).
Same holds, same identification: a fast check of the method, not a replacement for the rig's path.
"""
from __future__ import annotations

import math

import numpy as np

from vsm_control.model.kinematics import load_unit_jacobian, load_unit_leg_forces
from vsm_control.model.params import VSMParams
from vsm_sim.physics import DynamicRig
from vsm_sim.sensors import RigSensors, transduced
from vsm_sim.sim_config import load_sim_params
from vsm_sim.truth import ideal_truth, load_truth

from .plan import GridPoint
from .holds import ExperimentFailed, Hold

SAMPLE_PERIOD = 0.010      # [s] as the ROS path: RigState at 100 Hz (config/driver.yaml rig_state_rate)


class DirectRunner:
    def __init__(self, truth_path, params: VSMParams, settings, say):
        self.truth = load_truth(truth_path) if truth_path else ideal_truth(params)
        self.params, self.settings, self.say = params, settings, say
        self.sim = load_sim_params()
        self.rig = DynamicRig(params=self.truth.params, sim=self.sim, imperfections=self.truth.imperfections)
        self.sensors = RigSensors.from_file()
        self.dt = self.sim.cycle_time
        self.sample_steps = max(1, round(SAMPLE_PERIOD / self.dt))
        self.rig.set_drives_enabled([True] * 5)
        self.rig.set_load_unit_targets([0.0, 0.0], "force")
        self.setpoint = np.array(self.rig.actuator_positions, dtype=float)
        self.torque = np.zeros(2)
        self.pose = self.params.calibration.correct_pose(self._read().pose)

    def _read(self):
        return self.sensors.read(transduced(self.rig, self.truth.imperfections))

    def _cycle(self, goal, speed):
        step = speed * self.dt
        self.setpoint = self.setpoint + np.clip(goal - self.setpoint, -step, step)
        self.rig.set_actuator_targets(self.setpoint)
        self.rig.set_load_unit_targets(load_unit_leg_forces(self.params.load_unit, self.pose, self.torque), "force")
        self.rig.step(self.dt)
        r = self._read()
        self.pose = self.params.calibration.correct_pose(r.pose)
        if not np.all(np.isfinite(self.pose)):
            raise ExperimentFailed("the simulated rig diverged")
        return r

    def _run(self, duration, collect=None):
        goal = self.setpoint
        for k in range(max(1, math.ceil(duration / self.dt))):
            r = self._cycle(goal, self.settings.move_speed)
            if collect is not None and k % self.sample_steps == 0:
                forces = self.params.calibration.correct_forces(np.concatenate([r.leg_forces, r.load_unit_forces]))
                collect.append((self.pose.copy(), np.array(self.rig.actuator_positions), forces))

    def run_point(self, point: GridPoint) -> list[Hold]:
        self.torque = np.zeros(2)
        goal = np.array(point.actuator_lengths, dtype=float)
        deadline = self.rig.time + float(np.max(np.abs(goal - self.setpoint))) / self.settings.move_speed + 5.0
        while np.max(np.abs(np.array(self.rig.actuator_positions) - goal)) >= self.settings.arrival_tolerance:
            self._cycle(goal, self.settings.move_speed)
            if self.rig.time > deadline:
                raise ExperimentFailed(f"actuators did not reach {goal.tolist()} m")
        holds = []
        for t in point.torques:
            self.torque = np.array(t, dtype=float)
            self._run(self.settings.settle_time)
            samples: list = []
            self._run(self.settings.average_time, samples)
            pose = np.array([s[0] for s in samples])
            qa = np.array([s[1] for s in samples])
            f = np.array([s[2] for s in samples])
            measured = np.array([load_unit_jacobian(self.params.load_unit, p).T @ fi[3:5] for p, fi in zip(pose, f)])
            n = len(samples)
            holds.append(Hold(self.torque.copy(), pose.mean(axis=0),
                              np.maximum(pose.std(axis=0, ddof=1) / math.sqrt(n), 1e-7),
                              qa.mean(axis=0), measured.mean(axis=0), f[:, :3].mean(axis=0), (True,) * 5, n))
        self.torque = np.zeros(2)
        return holds
