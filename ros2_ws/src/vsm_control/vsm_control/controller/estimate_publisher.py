"""Publishes the live stiffness estimate (vsm_control.estimation) on topics.STIFFNESS_ESTIMATE,
beside the model's K at the measured configuration.

Every RigState adds a sample (x_m, f_m = J†ᵀ(x_m) τ_m [Nm], q_a) to the estimator (eq. 3.12); a
timer publishes vsm_interfaces/StiffnessEstimate. The model's K (eq. 3.18, user sign K = -df/dx)
is that of the measured configuration: the spring deflections from the measured leg forces by the
spring law and the measured pose (thesis 5.1, model.stiffness.stiffness_from_leg_forces), so it
does not depend on the actuator encoders' references. SI units, frame {b}, row-major 2x2.
"""
from __future__ import annotations

import math

import numpy as np

from vsm_control import topics
from vsm_control.estimation import EstimatorConfig, StiffnessEstimator
from vsm_control.model import kinematics, stiffness
from vsm_interfaces.msg import StiffnessEstimate


class StiffnessEstimatePublisher:
    def __init__(self, node, params, config: EstimatorConfig, rate: float):
        self._node = node
        self._params = params
        self.estimator = StiffnessEstimator(config)
        self._last: tuple[np.ndarray, np.ndarray] | None = None
        self._pub = node.create_publisher(StiffnessEstimate, topics.STIFFNESS_ESTIMATE, topics.STATE_QOS)
        node.create_timer(1.0 / rate, self.publish)

    def set_config(self, config: EstimatorConfig) -> None:
        self.estimator.config = config
        self.estimator.reset()

    def add(self, pose, leg_forces, actuator_positions) -> None:
        pose = np.asarray(pose, dtype=float)
        tau = np.asarray(leg_forces, dtype=float)
        if not (np.all(np.isfinite(pose)) and np.all(np.isfinite(tau))):
            return
        try:
            torque = kinematics.torque_from_leg_forces(self._params, pose, tau)
        except ValueError:
            return
        self._last = (pose, tau)
        self.estimator.update(pose, torque, actuator_positions)

    def model_stiffness(self) -> np.ndarray:
        if self._last is None:
            return np.full((2, 2), math.nan)
        try:
            return stiffness.stiffness_from_leg_forces(self._params, *self._last).matrix
        except ValueError:       # a measured force beyond the spring's range: no model K
            return np.full((2, 2), math.nan)

    def message(self) -> StiffnessEstimate:
        est = self.estimator.estimate()
        msg = StiffnessEstimate()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.stiffness_matrix = [float(v) for v in est.stiffness.ravel()]
        msg.stiffness_std = [float(v) for v in est.std.ravel()]
        msg.model_stiffness_matrix = [float(v) for v in self.model_stiffness().ravel()]
        msg.pose = [float(v) for v in est.pose]
        msg.samples = int(est.samples)
        msg.excitation = float(est.excitation)
        msg.valid = bool(est.valid)
        return msg

    def publish(self) -> None:
        self._pub.publish(self.message())
