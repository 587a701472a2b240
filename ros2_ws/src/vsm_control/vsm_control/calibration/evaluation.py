"""How well a rig model predicts a reference rig (e.g. the simulator's truth): leg forces and stiffness
at configurations the identification did not use, and the stiffness a controller using the model
realises on the reference during the gait stance.

A configuration is what the rig's sensors define: the true pose x and the homed actuator
coordinates q_a. The model sees the pose through its own angle calibration: the raw reading is
x + angle_offset_ref, the model corrects it with its own offset, so it evaluates at
x + angle_offset_ref - angle_offset_model (what a driver applying the calibration would hand it).
Leg forces are the spring forces of eq. 3.16 (no friction: the quasi-static force a controller
plans with), K = -df/dx at fixed q_a (vsm_control.model.stiffness, eq. 3.18).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from vsm_control.controller.logic import ControllerConfig
from vsm_control.model import gait, kinematics, quasistatic
from vsm_control.model.params import VSMParams
from vsm_control.model.spring import leg_deflections
from vsm_control.model.stiffness import stiffness


@dataclass(frozen=True, eq=False)
class Configurations:
    poses: np.ndarray            # (N,2) true poses [rad]
    actuators: np.ndarray        # (N,3) q_a [m]


def held_out_configurations(reference: VSMParams, rng: np.random.Generator, n: int, max_force: float,
                            pose_fraction: float = 0.9) -> Configurations:
    """`n` configurations of the reference rig: poses uniform within pose_fraction of the work range,
    each leg's true spring force uniform in [-max_force, max_force] [N] (q_a = l(x) - q_f(force))."""
    lim = reference.limits
    poses, qas = [], []
    while len(poses) < n:
        pose = np.array([rng.uniform(*lim.pitch_range), rng.uniform(*lim.roll_range)]) * pose_fraction
        q_f = leg_deflections(reference.springs, rng.uniform(-max_force, max_force, 3))
        q_a = kinematics.leg_lengths(reference, pose) - q_f
        if np.all(q_a >= lim.actuator_min) and np.all(q_a <= lim.actuator_max):
            poses.append(pose)
            qas.append(q_a)
    return Configurations(np.array(poses), np.array(qas))


@dataclass(frozen=True, eq=False)
class Comparison:
    """Model against reference at configurations: forces (N,3) [N], K (N,2,2) [Nm/rad]."""

    force_model: np.ndarray
    force_reference: np.ndarray
    k_model: np.ndarray
    k_reference: np.ndarray

    @property
    def force_error(self) -> np.ndarray:
        """(N,3) [N]; inf where the model cannot represent the configuration (a piston beyond its
        chamber range in the model's geometry)."""
        return np.where(np.isfinite(self.force_model), self.force_model - self.force_reference, np.inf)

    def force_within(self, relative: float, absolute: float) -> np.ndarray:
        """(N,3) bool: |error| <= relative |reference| + absolute."""
        return np.abs(self.force_error) <= relative * np.abs(self.force_reference) + absolute

    @property
    def force_excess(self) -> float:
        """max over samples of |error| / (0.02 |reference| + 1 N): <= 1 meets the issue's 2 % (+1 N)."""
        return float(np.max(np.abs(self.force_error) / (0.02 * np.abs(self.force_reference) + 1.0)))

    @property
    def k_relative_error(self) -> np.ndarray:
        """(N,) ||K_model - K_ref||_F / ||K_ref||_F (inf where the model is undefined)."""
        diff = np.linalg.norm(self.k_model - self.k_reference, axis=(1, 2))
        return np.where(np.isfinite(diff), diff / np.linalg.norm(self.k_reference, axis=(1, 2)), np.inf)

    def summary(self) -> dict:
        rel_k = self.k_relative_error
        return {"configurations": int(self.force_model.shape[0]),
                "undefined_in_model": int(np.sum(~np.isfinite(self.force_model).all(axis=1))),
                "force_error_max_N": float(np.max(np.abs(self.force_error))),
                "force_error_rms_N": float(np.sqrt(np.mean(self.force_error ** 2))),
                "force_excess_max": self.force_excess,
                "k_relative_error_max": float(np.max(rel_k)),
                "k_relative_error_rms": float(np.sqrt(np.mean(rel_k ** 2)))}


def model_pose(pose, model_angle_offset, reference_angle_offset) -> np.ndarray:
    """The pose the model is handed for true pose `pose` (module docstring)."""
    return np.asarray(pose, dtype=float) + np.asarray(reference_angle_offset) - np.asarray(model_angle_offset)


def compare(model: VSMParams, reference: VSMParams, configs: Configurations,
            reference_angle_offset=(0.0, 0.0)) -> Comparison:
    """Leg forces and K of `model` and `reference` at the configurations (module docstring); NaN
    where the model's geometry puts a piston beyond its chamber range."""
    fm, fr, km, kr = [], [], [], []
    for pose, q_a in zip(configs.poses, configs.actuators):
        ref = stiffness(reference, pose, q_a)
        try:
            mod = stiffness(model, model_pose(pose, model.calibration.angle_offset, reference_angle_offset), q_a)
            fm.append(mod.leg_forces)
            km.append(mod.matrix)
        except ValueError:
            fm.append(np.full(3, np.nan))
            km.append(np.full((2, 2), np.nan))
        fr.append(ref.leg_forces)
        kr.append(ref.matrix)
    return Comparison(np.array(fm), np.array(fr), np.array(km), np.array(kr))


@dataclass(frozen=True, eq=False)
class GaitCheck:
    """The stance as the controller runs it (compliant mode, the gait's feed-forward torque): per
    stance point the commanded K of the model's inverse solution and the K the reference realises
    with those actuator lengths under the same load (its own quasi-static equilibrium)."""

    phase: str
    torque_scale: float
    k_commanded: np.ndarray     # (N,2,2)
    k_realised: np.ndarray      # (N,2,2)
    pose_commanded: np.ndarray  # (N,2)
    pose_realised: np.ndarray   # (N,2)

    @property
    def diagonal_relative_rms(self) -> np.ndarray:
        """rms over the stance of (K_real - K_cmd)/K_cmd of [k_pitch, k_roll]."""
        kc = np.stack([self.k_commanded[:, 0, 0], self.k_commanded[:, 1, 1]], 1)
        kr = np.stack([self.k_realised[:, 0, 0], self.k_realised[:, 1, 1]], 1)
        return np.sqrt(np.mean(((kr - kc) / kc) ** 2, axis=0))


def planning_limits(params: VSMParams, limit_margin: float | None = None):
    """The limits the controller plans with: limit_margin (default ControllerConfig's) of the leg
    force and chamber pressure limits."""
    lm = ControllerConfig().limit_margin if limit_margin is None else float(limit_margin)
    return replace(params.limits, max_leg_force=lm * params.limits.max_leg_force,
                   max_chamber_pressure=lm * params.limits.max_chamber_pressure)


TARGET_AXES = ("pitch_stiffness", "roll_stiffness")


@dataclass(frozen=True)
class GaitPlan:
    """What the demo runs: the gait load scale and, per phase, the stiffness targets [Nm/rad]."""

    scale: float
    targets: dict


def reachable_targets(params: VSMParams, profile, mode_cfg: dict, limits, target_margin: float) -> dict:
    """The phase's stiffness targets: kept when all are reachable at every stance pose at zero load
    within `limits`; else each is capped to target_margin of its smallest reachable maximum (or
    raised to 1/target_margin of its largest reachable minimum) over the stance poses, which leaves
    the preload room to carry the load: a rig with softer springs than the thesis's (dead volume)
    cannot reach 900 Nm/rad."""
    wanted = {k: float(mode_cfg[k]) for k in TARGET_AXES if k in mode_cfg}
    if not wanted:
        return {}
    _, pitch, _ = profile.sample()
    lo = {k: -np.inf for k in wanted}
    hi = {k: np.inf for k in wanted}
    objective = mode_cfg.get("objective", "weighted_fit")
    for b in pitch:
        res = quasistatic.solve_inverse(params, (float(b), profile.roll), (0.0, 0.0), objective, limits=limits,
                                        report_range=True, **wanted)
        for k in wanted:
            r_lo, r_hi = res.reachable_range[k]
            lo[k], hi[k] = max(lo[k], r_lo), min(hi[k], r_hi)
    if all(lo[k] <= v <= hi[k] for k, v in wanted.items()):
        return wanted
    return {k: float(min(max(v, lo[k] / target_margin), target_margin * hi[k])) for k, v in wanted.items()}


def gait_plan(params: VSMParams, profile, phases, margin: float, limit_margin: float | None = None,
              target_margin: float = 0.9) -> GaitPlan:
    """The demo's plan on this rig model: stiffness targets within reach (reachable_targets), then the
    rig's admissible load scale
    (gait.rig_torque_scale, VSM and control-unit legs, times `margin`), lowered by 10 % steps until
    every phase has a solution at every stance point within the controller's planning limits
    (planning_limits)."""
    limits = planning_limits(params, limit_margin)
    modes = profile.study["modes"]
    targets = {phase: reachable_targets(params, profile, modes[phase], limits, target_margin) for phase in phases}
    scale = gait.rig_torque_scale(params, profile, margin=margin)
    for _ in range(30):
        runs = [gait.solve_stance(params, profile, phase, {**modes[phase], **targets[phase]}, torque_scale=scale,
                                  limits=limits, back_compute=False) for phase in phases]
        if all(run.success.all() for run in runs):
            return GaitPlan(scale=scale, targets=targets)
        scale *= 0.9
    raise ValueError("no gait load scale lets every phase solve within the controller's limits")


def gait_check(model: VSMParams, reference: VSMParams, phase: str, torque_scale: float, targets=None,
               limit_margin: float | None = None, n_points: int | None = None) -> GaitCheck:
    """Replay stance phase `phase` of config/gait_stance.yaml at `torque_scale` (e.g. gait_load_scale)
    through the model's inverse solutions within the controller's planning limits, then settle the
    reference rig at each commanded set of actuator lengths under the same load (the control unit
    applying -f exactly) and evaluate its stiffness there. `targets` overrides the phase's stiffness
    targets (e.g. GaitPlan.targets[phase])."""
    profile = gait.load_stance_profile()
    mode_cfg = {**profile.study["modes"][phase], **(targets or {})}
    run = gait.solve_stance(model, profile, phase, mode_cfg, torque_scale=torque_scale,
                            limits=planning_limits(model, limit_margin), n_points=n_points, back_compute=False)
    kc, kr, pc, pr = [], [], [], []
    for res in run.results:
        if not res.success:
            raise ValueError(f"gait check: the model has no solution at pitch {res.pose[0]:.3f} rad: {res.reason}")
        fwd = quasistatic.solve_forward(reference, res.actuator_lengths, res.external_torque, x0=res.pose)
        if fwd.status not in ("ok", "limits_exceeded"):
            raise ValueError(f"gait check: the reference rig has no equilibrium at pitch {res.pose[0]:.3f} rad: "
                             f"{fwd.reason}")
        kc.append(res.stiffness_matrix)
        kr.append(stiffness(reference, fwd.pose, res.actuator_lengths).matrix)
        pc.append(res.pose)
        pr.append(fwd.pose)
    return GaitCheck(phase, float(torque_scale), np.array(kc), np.array(kr), np.array(pc), np.array(pr))
