"""Synthetic identification data for the calibration tests, computed with the model library's own
scalar code (vsm_control.model.kinematics, the springs' SpringLaw), independent of the vectorised
measurement model it checks: a rig with known parameters theta, held at poses, one leg at a time
set to deflections passed in both directions (the seal friction's sign), the control unit's forces
from the torque balance (eq. 3.12), read through the load cells' gain and offset."""
from __future__ import annotations

import numpy as np

from vsm_control.calibration.parameters import TareResult, params_of, unpack
from vsm_control.calibration.samples import SampleBuffer
from vsm_control.model import kinematics
from vsm_control.model.params import load_params

POSES = [(-0.35, -0.12), (-0.35, 0.12), (0.0, 0.0), (0.3, -0.1), (0.3, 0.1), (0.15, 0.0), (-0.15, 0.05)]
SPEED = 0.025          # [m/s] the piston's speed in the sweeps
NOISE_FORCE = 0.5      # [N]
NOISE_POSE = 2e-4      # [rad]


def nominal():
    return load_params()


def true_theta(prior, rng: np.random.Generator, spread: float = 1.0) -> np.ndarray:
    """A rig drawn from the prior (each parameter within +-spread prior std, uniformly), kept valid."""
    theta = prior.mean + prior.std * rng.uniform(-spread, spread, prior.mean.size) * np.sqrt(3.0)
    return np.clip(theta, prior.lower, prior.upper)


def synthetic(theta, nom, rng: np.random.Generator | None = None, poses=POSES, fraction: float = 0.7,
              points: int = 25):
    """(Samples, TareResult) of the rig theta: at each pose each leg's spring driven from
    -fraction d0 to +fraction d0 and back (`points` deflections each way); noise when rng is given."""
    params = params_of(theta, nom)
    p = unpack(theta)
    buf = SampleBuffer()
    t = 0.0
    segment = 0
    zero = [law.deflection(0.0) for law in params.laws]
    for pose in poses:
        x = np.array(pose, dtype=float)
        lengths = kinematics.leg_lengths(params, x)
        jac = kinematics.jacobian_pinv(params, x)
        jac_lu = kinematics.load_unit_jacobian(params.load_unit, x)
        for leg in range(3):
            d0 = params.springs[leg].d0
            up = np.linspace(-fraction * d0, fraction * d0, points)
            previous = up[0]
            for direction, path in ((1.0, up), (-1.0, up[::-1])):
                for q in path:
                    t += abs(q - previous) / SPEED      # the time the sweep takes between the deflections
                    previous = q
                    q_f = list(zero)
                    q_f[leg] = q
                    q_a = lengths - np.array(q_f)
                    tau = np.array([law.force(v) for law, v in zip(params.laws, q_f)])
                    tau[leg] -= p.friction[leg] * direction         # friction opposes dq_f/dt = direction * SPEED
                    tau_lu = np.linalg.solve(jac_lu.T, -(jac.T @ tau))
                    raw = p.gain * np.concatenate([tau, tau_lu]) + p.offset
                    pose_raw = x + p.angle
                    if rng is not None:
                        raw = raw + rng.normal(0.0, NOISE_FORCE, 5)
                        pose_raw = pose_raw + rng.normal(0.0, NOISE_POSE, 2)
                    velocity = np.zeros(3)
                    velocity[leg] = -direction * SPEED                 # q_a' = -dq_f/dt at a held pose
                    buf.append(t, q_a, velocity, pose_raw, raw, segment, leg)
            segment += 1
            t += 1.0
    tare = TareResult(force_offsets=p.offset, force_std=np.full(5, NOISE_FORCE), angle_offsets=p.angle,
                      angle_std=np.full(2, NOISE_POSE), samples=400)
    return buf.freeze(), tare
