"""The simulated rig's own truth on ROS (topic vsm_sim/true_state, vsm_interfaces/SimTruth): the model's
true leg forces, chamber pressures, actuator coordinates and speeds, pose and load-unit state, for
tests that check the driver's limits against what really happened, not against what it measured.
Sampled at every SYNC (a SimRig sync hook, in the bus thread), published at TRUE_STATE_RATE with the
extremes since the previous message. vsm_control never imports this (dependencies one way).
Units SI: m, m/s, N, Pa absolute, rad.
"""
from __future__ import annotations

import math
import threading

import numpy as np

from vsm_interfaces.msg import SimTruth

TRUE_STATE_TOPIC = "vsm_sim/true_state"
TRUE_STATE_RATE = 50.0           # [Hz] (the extremes cover every SYNC in between)


class TruthRecorder:
    """Current values and extremes of a SimRig's model (sample() from the SYNC hook, take() from ROS)."""

    def __init__(self, rig):
        self.rig = rig
        self._lock = threading.Lock()
        self._reset()

    def _reset(self) -> None:
        self.peak_f = np.zeros(3)
        self.peak_p = np.zeros(3)
        self.peak_v = np.zeros(3)
        self.q_min, self.q_max = np.full(3, math.inf), np.full(3, -math.inf)
        self.x_min, self.x_max = np.full(2, math.inf), np.full(2, -math.inf)
        self.peak_lu = np.zeros(2)
        self.samples = 0

    def _state(self):
        m = self.rig.model
        pressures = getattr(m, "chamber_pressures", None)
        p = np.max(np.asarray(pressures, dtype=float), axis=1) if pressures is not None else np.full(3, math.nan)
        return (float(m.time), np.asarray(m.actuator_positions, float), np.asarray(m.actuator_velocities, float),
                np.asarray(m.leg_forces, float), p, np.asarray(m.pose, float),
                np.asarray(m.load_unit_positions, float), np.asarray(m.load_unit_forces, float))

    def sample(self) -> None:
        """One SYNC's true state into the extremes (plain floats: it runs in the rig's bus thread)."""
        m = self.rig.model
        try:
            q = [float(v) for v in m.actuator_positions]
            v = [abs(float(x)) for x in m.actuator_velocities]
            f = [abs(float(x)) for x in m.leg_forces]
            x = [float(a) for a in m.pose]
            f_lu = [abs(float(a)) for a in m.load_unit_forces]
            pressures = getattr(m, "chamber_pressures", None)
            p = [float(max(row)) for row in pressures] if pressures is not None else [math.nan] * 3
        except Exception:      # a diverged model: the rig logs it; the hook must not break the SYNC
            return
        with self._lock:
            # max() keeps a NaN only when it comes first: test it explicitly so it always shows
            for arr, new in ((self.peak_f, f), (self.peak_p, p), (self.peak_v, v), (self.peak_lu, f_lu)):
                for i, a in enumerate(new):
                    if not a <= arr[i]:
                        arr[i] = a
            for i, a in enumerate(q):
                if not a >= self.q_min[i]:
                    self.q_min[i] = a
                if not a <= self.q_max[i]:
                    self.q_max[i] = a
            for i, a in enumerate(x):
                if not a >= self.x_min[i]:
                    self.x_min[i] = a
                if not a <= self.x_max[i]:
                    self.x_max[i] = a
            self.samples += 1

    def take(self, msg: SimTruth) -> SimTruth:
        with self.rig._lock:
            t, q, v, f, p, x, q_lu, f_lu = self._state()
        with self._lock:
            if self.samples == 0:        # no SYNC since the last message: the current state only
                self.peak_f, self.peak_p, self.peak_v = np.abs(f), p.copy(), np.abs(v)
                self.q_min, self.q_max = q.copy(), q.copy()
                self.x_min, self.x_max = x.copy(), x.copy()
                self.peak_lu = np.abs(f_lu)
            msg.sim_time = t
            msg.actuator_positions, msg.actuator_velocities = q.tolist(), v.tolist()
            msg.leg_forces, msg.chamber_pressures_max, msg.pose = f.tolist(), p.tolist(), x.tolist()
            msg.load_unit_positions, msg.load_unit_forces = q_lu.tolist(), f_lu.tolist()
            msg.peak_abs_leg_forces, msg.peak_chamber_pressures = self.peak_f.tolist(), self.peak_p.tolist()
            msg.peak_abs_actuator_speeds = self.peak_v.tolist()
            msg.actuator_positions_min, msg.actuator_positions_max = self.q_min.tolist(), self.q_max.tolist()
            msg.pose_min, msg.pose_max = self.x_min.tolist(), self.x_max.tolist()
            msg.peak_abs_load_unit_forces = self.peak_lu.tolist()
            msg.samples = self.samples
            self._reset()
        return msg


def attach_true_state(node, rig) -> TruthRecorder:
    """Publish `rig`'s truth from `node` (rclpy) on TRUE_STATE_TOPIC (reliable, depth 50)."""
    recorder = TruthRecorder(rig)
    rig.sync_hooks.append(recorder.sample)
    pub = node.create_publisher(SimTruth, TRUE_STATE_TOPIC, 50)

    def publish():
        msg = recorder.take(SimTruth())
        msg.header.stamp = node.get_clock().now().to_msg()
        try:
            pub.publish(msg)
        except Exception:          # the node is being destroyed (rig shutting down)
            pass

    node.create_timer(1.0 / TRUE_STATE_RATE, publish)
    return recorder
