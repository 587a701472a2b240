"""The gait stance's energy budget measured on the rig (issue #15, thesis 1 and 4.2 Table 4).

From the demo's samples (RigState at the demo's rate, times t [s]):
  actuator power   P_i = tau_i * v_a,i [W]: the measured leg force (sign of eq. 3.17, positive = the
                   leg pushes; the spring in series carries the same force) times the actuator's
                   velocity (positive = extending): positive when the actuator delivers work;
  actuator work    W+ = int sum_i max(P_i, 0) dt, W- = int sum_i min(P_i, 0) dt [J] (an actuator
                   cannot hand its negative work to another one without regeneration);
  peak power       max_t |P_i| per actuator and max_t sum_i max(P_i, 0) [W];
  spring energy    E(t) = sum_i e_i(q_f,i) [J], e the spring law's potential (vsm_control.model.spring,
                   eq. 3.16 integrated: de/dq = -F) at the deflections RigState reports; stored = sum of
                   its increases, returned = sum of its decreases over the stance;
  rigid equivalent P_rigid = f . dx/dt [W], the power rigid actuators would deliver for the same
                   motion and load (thesis Table 4's computation): f the load the legs carry [Nm],
                   dx/dt the setpoint's rate [rad/s] (the measured pose's derivative is noise).
Power signals and E are smoothed with a centred moving average of `window` s first (noise would add
to both positive and negative parts). Plain numpy.
"""
from __future__ import annotations

import math

import numpy as np

from vsm_control.config import config_path, load_yaml, number, require

ENERGY_FILE = "energy_budget.yaml"


def load_energy_config(path=None) -> dict:
    data = load_yaml(path if path is not None else config_path(ENERGY_FILE))
    thesis = require(data, "thesis_rigid", "energy_budget")
    return {"smoothing_window": number(require(data, "smoothing_window", "energy_budget"), "smoothing_window",
                                       nonneg=True),
            "thesis_rigid": {k: number(require(thesis, k, "thesis_rigid"), f"thesis_rigid.{k}", positive=True)
                             for k in ("robot_mass", "pitch_power", "pitch_force", "pitch_velocity", "roll_power")}}


def smooth(t: np.ndarray, y: np.ndarray, window: float) -> np.ndarray:
    """Centred moving average over `window` [s] (in samples: window / median step, odd), per column;
    the ends use the samples available."""
    if window <= 0.0 or len(t) < 3:
        return y
    n = int(round(window / float(np.median(np.diff(t)))))
    if n < 2:
        return y
    n += 1 - n % 2
    kernel = np.ones(n)
    y2 = y.reshape(len(y), -1)
    out = np.empty_like(y2, dtype=float)
    norm = np.convolve(np.ones(len(y)), kernel, mode="same")
    for c in range(y2.shape[1]):
        out[:, c] = np.convolve(y2[:, c], kernel, mode="same") / norm
    return out.reshape(y.shape)


def _integral(t, p) -> float:
    return float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(t))) if len(t) > 1 else 0.0


def energy_budget(t, leg_forces, actuator_velocities, spring_energy, load=None, setpoint=None,
                  window: float = 0.0) -> dict:
    """The budget (module docstring) of samples t (n,) [s], leg_forces (n,3) [N], actuator_velocities
    (n,3) [m/s], spring_energy (n,) [J]; load (n,2) [Nm] and setpoint (n,2) [rad] add the rigid
    equivalent. Samples with a non-finite value are dropped."""
    t = np.asarray(t, dtype=float)
    tau = np.asarray(leg_forces, dtype=float).reshape(len(t), 3)
    v = np.asarray(actuator_velocities, dtype=float).reshape(len(t), 3)
    e = np.asarray(spring_energy, dtype=float).reshape(len(t))
    ok = np.isfinite(t) & np.all(np.isfinite(tau), axis=1) & np.all(np.isfinite(v), axis=1) & np.isfinite(e)
    t, tau, v, e = t[ok], tau[ok], v[ok], e[ok]
    if len(t) < 2:
        return {"samples": int(len(t))}
    p = smooth(t, tau * v, window)
    e_s = smooth(t, e, window)
    de = np.diff(e_s)
    out = {"samples": int(len(t)), "duration_s": float(t[-1] - t[0]),
           "actuator_work_positive_J": _integral(t, np.maximum(p, 0.0).sum(axis=1)),
           "actuator_work_negative_J": _integral(t, np.minimum(p, 0.0).sum(axis=1)),
           "actuator_work_net_J": _integral(t, p.sum(axis=1)),
           "peak_actuator_power_W": [float(v_) for v_ in np.max(np.abs(p), axis=0)],
           "peak_total_positive_power_W": float(np.max(np.maximum(p, 0.0).sum(axis=1))),
           "spring_energy_stored_J": float(np.sum(np.maximum(de, 0.0))),
           "spring_energy_returned_J": float(-np.sum(np.minimum(de, 0.0))),
           "spring_energy_start_J": float(e_s[0]), "spring_energy_end_J": float(e_s[-1]),
           "spring_energy_max_J": float(np.max(e_s))}
    if load is not None and setpoint is not None:
        f = np.asarray(load, dtype=float).reshape(-1, 2)[ok]
        x = np.asarray(setpoint, dtype=float).reshape(-1, 2)[ok]
        p_rigid = smooth(t, np.sum(f * np.gradient(x, t, axis=0), axis=1), window)
        out.update(rigid_work_positive_J=_integral(t, np.maximum(p_rigid, 0.0)),
                   rigid_work_negative_J=_integral(t, np.minimum(p_rigid, 0.0)),
                   rigid_peak_power_W=float(np.max(np.abs(p_rigid))))
    return out


def spring_energy(params, deflections) -> np.ndarray:
    """E (n,) [J] = sum_i e_i(q_f,i) of deflections (n,3) [m] (nan where a deflection leaves the
    chamber range or is missing)."""
    q = np.asarray(deflections, dtype=float).reshape(-1, 3)
    out = np.full(len(q), math.nan)
    for j, row in enumerate(q):
        if np.all(np.isfinite(row)) and all(-law.d_a < qi < law.d_b for law, qi in zip(params.laws, row)):
            out[j] = sum(law.energy(float(qi)) for law, qi in zip(params.laws, row))
    return out
