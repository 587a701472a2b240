"""Offline gait study (thesis 4.6, Fig. 4.13-4.16, Appendix D): a stance-phase profile solved
point by point with the inverse quasi-static model, warm-started, plus the back computation.

Profile: ``config/gait_stance.yaml`` (source and signs stated there): pitch angle beta [rad] and
pitch torque f_beta = J†ᵀτ per kg body mass [Nm/kg] over % stance; roll zero.

Modes (each a solve_inverse objective, see quasistatic): 'predefined_stiffness' (weighted fit to
pitch 800 / roll 900 Nm/rad, Fig. 4.16), 'energy_optimal' (min stored spring energy),
'front_spring_50pct' (min energy with |q_f,3| <= 0.5 d0, Fig. 4.15).

Back computation (Appendix D): each solution (q_a, q_f) is fed to the full forward model
(Alg. 3: pose and load from q_a + q_f) and to the forward model (Alg. 2: pose from q_a and the
load); the errors against the inputs are reported.

With a stiffness objective a target may lie outside what a stance point allows (e.g. pitch
800 Nm/rad under the 63 kg load, whose reachable pitch stiffness starts above it): that point is
reported as 'stiffness_target_unreachable' (success False, the ranges in its reason and
reachable_range) with the best-fit configuration, which is still valid (GaitRun.valid), so the
warm start and the back computation continue through it.

Offline conditions follow the thesis (only stroke, actuator range and work range enforced); the
rig's force/pressure limits are reported per point. The rig-scaled study scales the torque
profile down to what the rig can carry and enforces every limit; the rig includes the testbed's
control unit, which applies -f so that the VSM legs carry the ankle load f, and its leg forces
count too (rig_torque_scale, GaitRun.load_unit_forces, rig_ok).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .kinematics import load_unit_leg_forces, load_unit_leg_lengths
from vsm_control.config import config_path, load_yaml

from .params import Limits, VSMParams
from .quasistatic import InverseResult, solve_forward, solve_forward_full, solve_inverse

DEFAULT_GAIT_FILE = "gait_stance.yaml"


@dataclass(frozen=True, eq=False)
class StanceProfile:
    """Stance profile: percent (n,) [% stance], pitch (n,) [rad], torque_per_kg (n,) [Nm/kg],
    roll [rad], roll_torque_per_kg [Nm/kg], body_mass [kg], source text, study settings."""

    percent: np.ndarray
    pitch: np.ndarray
    torque_per_kg: np.ndarray
    roll: float
    roll_torque_per_kg: float
    body_mass: float
    source: str
    study: dict = field(default_factory=dict)

    def sample(self, n_points: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(percent, pitch [rad], torque per kg [Nm/kg]) at n_points equally spaced stance
        fractions, monotone cubic (PCHIP) interpolation of the profile points (no overshoot)."""
        from scipy.interpolate import PchipInterpolator

        n = int(n_points or self.study.get("n_points", 51))
        pct = np.linspace(self.percent[0], self.percent[-1], n)
        return (pct, PchipInterpolator(self.percent, self.pitch)(pct),
                PchipInterpolator(self.percent, self.torque_per_kg)(pct))


def load_stance_profile(path=None) -> StanceProfile:
    """Load and validate config/gait_stance.yaml (or ``path``)."""
    path = Path(path) if path is not None else config_path(DEFAULT_GAIT_FILE)
    data = load_yaml(path)
    pts = np.array(data.get("points", []), dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 4:
        raise ValueError(f"{path}: points: need >= 4 rows of [percent, pitch_deg, torque_per_kg]")
    if not np.all(np.isfinite(pts)) or np.any(np.diff(pts[:, 0]) <= 0):
        raise ValueError(f"{path}: points: percent must increase strictly and all values be finite")
    mass = float(data.get("body_mass", 0.0))
    if not mass > 0:
        raise ValueError(f"{path}: body_mass: must be > 0")
    return StanceProfile(percent=pts[:, 0], pitch=np.radians(pts[:, 1]), torque_per_kg=pts[:, 2],
                         roll=math.radians(float(data.get("roll_deg", 0.0))),
                         roll_torque_per_kg=float(data.get("roll_torque", 0.0)), body_mass=mass,
                         source=str(data.get("source", "")), study=dict(data.get("study", {})))


def offline_limits(params: VSMParams) -> Limits:
    """The thesis's offline conditions: the rig's force and pressure limits lifted (inf); stroke,
    actuator range and work range kept."""
    return replace(params.limits, max_leg_force=math.inf, max_chamber_pressure=math.inf)


@dataclass
class GaitRun:
    """One mode solved over the stance. Arrays are per point; ``results`` the InverseResults."""

    mode: str
    torque_scale: float
    percent: np.ndarray
    pitch: np.ndarray
    torque: np.ndarray               # f_beta [Nm] requested
    results: list
    rig_ok: np.ndarray               # within the rig's limits: VSM 500 N / 10 bar and control-unit legs
    back_pose: np.ndarray            # (n,2) pose from Alg. 3 (q_a + q_f -> x) [rad]
    back_torque: np.ndarray          # (n,2) load from Alg. 3 (f = J†ᵀ F(q_f)) [Nm]
    forward_pose: np.ndarray         # (n,2) pose from Alg. 2 (q_a, f -> x), cold start [rad]
    load_unit_forces: np.ndarray     # (n,2) control-unit leg forces F_lu, J_luᵀ F_lu = -f [N] (on the rig)

    @property
    def back_pose_error(self) -> np.ndarray:
        """max |x(Alg. 3) - x| per point [rad]."""
        return np.max(np.abs(self.back_pose - self.column("pose")), axis=1)

    @property
    def back_torque_error(self) -> np.ndarray:
        """max |f(Alg. 3) - f| per point [Nm]."""
        return np.max(np.abs(self.back_torque - self.column("external_torque")), axis=1)

    @property
    def forward_pose_error(self) -> np.ndarray:
        """max |x(Alg. 2) - x| per point [rad]."""
        return np.max(np.abs(self.forward_pose - self.column("pose")), axis=1)

    @property
    def success(self) -> np.ndarray:
        return np.array([r.success for r in self.results])

    @property
    def valid(self) -> np.ndarray:
        """Per point: the configuration holds pose and load within the limits (InverseResult.
        configuration_valid), including points where a stiffness target is unreachable and the
        best fit was returned (success False there)."""
        return np.array([r.configuration_valid for r in self.results])

    def column(self, name: str) -> np.ndarray:
        return np.array([getattr(r, name) for r in self.results])

    def table(self) -> tuple[list[str], np.ndarray]:
        """(header, rows) for CSV output."""
        header = ["percent", "pitch_rad", "roll_rad", "f_beta_Nm", "f_gamma_Nm", "q_a1_m", "q_a2_m", "q_a3_m",
                  "q_f1_m", "q_f2_m", "q_f3_m", "tau1_N", "tau2_N", "tau3_N", "k_bb", "k_bg", "k_gg",
                  "eig_min", "eig_max", "preload_N", "energy_J", "p_max_Pa", "success", "rig_limits_ok",
                  "back_pose_err_rad", "back_torque_err_Nm", "forward_pose_err_rad", "lu_force1_N", "lu_force2_N"]
        rows = []
        for i, r in enumerate(self.results):
            rows.append([self.percent[i], r.pose[0], r.pose[1], r.external_torque[0], r.external_torque[1],
                         *r.actuator_lengths, *r.spring_deflections, *r.leg_forces,
                         r.stiffness_matrix[0, 0], r.stiffness_matrix[0, 1], r.stiffness_matrix[1, 1],
                         *r.stiffness_eigenvalues, r.preload, r.spring_energy, float(np.max(r.chamber_pressures)),
                         float(r.success), float(self.rig_ok[i]), self.back_pose_error[i],
                         self.back_torque_error[i], self.forward_pose_error[i], *self.load_unit_forces[i]])
        return header, np.array(rows, dtype=float)


def _mode_kwargs(params: VSMParams, mode_cfg: dict) -> dict:
    kw = {"objective": mode_cfg.get("objective", "min_energy")}
    for key in ("pitch_stiffness", "roll_stiffness", "preload"):
        if key in mode_cfg:
            kw[key] = float(mode_cfg[key])
    if "spring_stroke_fraction" in mode_cfg:
        frac = [float(v) for v in mode_cfg["spring_stroke_fraction"]]
        kw["spring_stroke_limits"] = [f * sp.d0 for f, sp in zip(frac, params.springs)]  # per leg's d0
    return kw


def solve_stance(params: VSMParams, profile: StanceProfile, mode: str, mode_cfg: dict, *,
                 torque_scale: float = 1.0, limits: Limits | None = None, n_points: int | None = None,
                 back_compute: bool = True, progress=None) -> GaitRun:
    """Solve every stance point for one mode, warm-started from the previous point.

    torque_scale multiplies the torque profile (1 = the profile's body mass). limits: None = the
    thesis's offline conditions (offline_limits), or e.g. params.limits for the rig.
    """
    lim = offline_limits(params) if limits is None else limits
    pct, pitch, tq = profile.sample(n_points)
    torque = tq * profile.body_mass * torque_scale
    roll_torque = profile.roll_torque_per_kg * profile.body_mass * torque_scale
    kw = _mode_kwargs(params, mode_cfg)
    results: list[InverseResult] = []
    warm = None
    rig = params.limits
    lu_max = params.load_unit.limits.max_leg_force
    rig_ok, back_x, back_f, fwd_x, lu_forces = [], [], [], [], []
    nan2 = [math.nan, math.nan]
    for i in range(len(pct)):
        pose, load = (pitch[i], profile.roll), (torque[i], roll_torque)
        res = solve_inverse(params, pose, load, warm_start=warm, limits=lim, **kw)
        results.append(res)
        valid = res.configuration_valid  # also a best fit whose stiffness target is out of reach
        if valid:
            warm = res
        # on the rig the control unit applies -f, so that the VSM legs carry the ankle load f
        f_lu = load_unit_leg_forces(params.load_unit, pose, (-load[0], -load[1]))
        lu_forces.append(f_lu.tolist())
        slack = 1.0 + 1e-9  # the solver may sit exactly on a limit
        ok = bool(valid and np.all(np.abs(res.leg_forces) <= rig.max_leg_force * slack)
                  and np.all(res.chamber_pressures <= rig.max_chamber_pressure * slack)
                  and np.all(np.abs(f_lu) <= lu_max * slack))
        rig_ok.append(ok)
        if back_compute and valid:
            # no warm start: the back computation must find the pose on its own
            full = solve_forward_full(params, res.actuator_lengths, res.spring_deflections)
            back_x.append(full.pose.tolist() if full.success else nan2)
            back_f.append(full.external_torque.tolist() if full.success else nan2)
            fwd = solve_forward(params, res.actuator_lengths, res.external_torque, limits=lim)
            fwd_x.append(fwd.pose.tolist() if fwd.success else nan2)
        else:
            back_x.append(nan2)
            back_f.append(nan2)
            fwd_x.append(nan2)
        if progress is not None:
            progress()
    return GaitRun(mode=mode, torque_scale=torque_scale, percent=pct, pitch=pitch, torque=torque,
                   results=results, rig_ok=np.array(rig_ok), back_pose=np.array(back_x),
                   back_torque=np.array(back_f), forward_pose=np.array(fwd_x),
                   load_unit_forces=np.array(lu_forces).reshape(len(pct), 2))


def rig_torque_scale(params: VSMParams, profile: StanceProfile, n_points: int | None = None,
                     margin: float = 0.9, iterations: int = 30) -> float:
    """Largest factor on the torque profile that the rig can carry at every stance point within all
    its limits, times ``margin``.

    The rig is the VSM plus the testbed's control unit (thesis 5): the control unit applies -f to
    the end-effector so that the VSM legs carry the ankle load f (f = J†ᵀτ [Nm], thesis 3.6). A
    scale is feasible when at every stance point (pose (beta, gamma), load f = scale f_profile)
      1. the VSM holds pose and load within all its limits (leg force, chamber pressure, spring
         stroke, actuator range) with the min-force preload (solve_inverse 'min_force' succeeds), and
      2. both control-unit leg forces F_lu, J_luᵀ F_lu = -f (kinematics.load_unit_leg_forces), stay
         within params.load_unit.limits.max_leg_force [N].
    Condition 2 is linear in the scale (J_lu depends on the pose only), so its bound is exact; the
    largest scale meeting both is found by bisection (at most 1), and the margin applies to it, so
    both the VSM and the control unit keep the same margin. Raises ValueError when no load at all
    is feasible (a stance pose outside the VSM's or the control unit's actuator range).
    """
    pct, pitch, tq = profile.sample(n_points)
    lu = params.load_unit
    lu_max = float(lu.limits.max_leg_force)
    loads = [(tq[i] * profile.body_mass, profile.roll_torque_per_kg * profile.body_mass) for i in range(len(pct))]
    lu_peak = 0.0  # max |F_lu| over the stance at scale 1 [N]
    for i in range(len(pct)):
        pose = (pitch[i], profile.roll)
        lengths = load_unit_leg_lengths(lu, pose)
        if np.any(lengths < lu.limits.actuator_min) or np.any(lengths > lu.limits.actuator_max):
            raise ValueError(f"the control unit cannot reach the stance pose at {pct[i]:.1f} % stance "
                             f"(leg lengths {lengths.tolist()} m outside its actuator range)")
        lu_peak = max(lu_peak, float(np.max(np.abs(load_unit_leg_forces(lu, pose, (-loads[i][0], -loads[i][1]))))))

    def feasible(scale: float) -> bool:
        if scale * lu_peak > lu_max * (1.0 + 1e-12):  # control-unit legs
            return False
        for i in range(len(pct)):  # VSM legs and springs
            r = solve_inverse(params, (pitch[i], profile.roll), (loads[i][0] * scale, loads[i][1] * scale),
                              "min_force")
            if not r.success:
                return False
        return True

    hi = 1.0 if lu_peak * 1.0 <= lu_max else lu_max / lu_peak
    if feasible(hi):
        return hi * margin
    lo = 0.0
    if not feasible(lo):
        raise ValueError("the rig cannot hold the stance poses even without load")
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if feasible(mid):
            lo = mid
        else:
            hi = mid
    return lo * margin


def study_params(params: VSMParams, profile: StanceProfile) -> VSMParams:
    """Rig parameters with the gait study's spring stroke d0 in every leg (zero dead volume)."""
    d0 = profile.study.get("d0")
    if d0 is None or all(float(d0) == sp.d0 and sp.is_symmetric for sp in params.springs):
        return params
    return params.with_spring_stroke(float(d0))


def run_study(params: VSMParams, profile: StanceProfile, *, n_points: int | None = None, rig_scaled: bool = True,
              progress=None) -> dict:
    """All modes of profile.study under offline conditions, and (rig_scaled) with the torque scaled to
    the rig and all limits enforced. Returns {'offline': {mode: GaitRun}, 'rig': {...}, 'rig_scale': s}."""
    p = study_params(params, profile)
    modes = profile.study.get("modes", {"energy_optimal": {"objective": "min_energy"}})
    out: dict = {"offline": {}, "rig": {}, "rig_scale": None, "params": p}
    for name, cfg in modes.items():
        out["offline"][name] = solve_stance(p, profile, name, cfg, n_points=n_points, progress=progress)
    if rig_scaled:
        scale = rig_torque_scale(p, profile, n_points, margin=float(profile.study.get("rig_margin", 0.9)))
        out["rig_scale"] = scale
        for name, cfg in modes.items():
            out["rig"][name] = solve_stance(p, profile, name, cfg, torque_scale=scale, limits=p.limits,
                                            n_points=n_points, progress=progress)
    return out


def summary(run: GaitRun) -> dict:
    """Flat figures of one run (max forces, stiffness range, back-computation errors)."""
    ok = run.valid
    forces = np.array([r.leg_forces for r in run.results])
    k = np.array([r.stiffness_matrix for r in run.results])
    def finite_max(a):
        a = np.asarray(a, dtype=float)
        a = a[np.isfinite(a)]
        return float(a.max()) if a.size else math.nan
    return {
        "mode": run.mode, "torque_scale": run.torque_scale, "points": len(run.results),
        "solved": int(run.success.sum()), "valid_configurations": int(ok.sum()),
        "stiffness_target_unreachable": sum(r.status == "stiffness_target_unreachable" for r in run.results),
        "within_rig_limits": int(run.rig_ok.sum()),
        "max_abs_leg_force_N": finite_max(np.abs(forces)),
        "max_front_leg_force_N": finite_max(np.abs(forces[:, 2])),
        "pitch_stiffness_range": [float(np.nanmin(k[:, 0, 0])), float(np.nanmax(k[:, 0, 0]))] if ok.any() else None,
        "roll_stiffness_range": [float(np.nanmin(k[:, 1, 1])), float(np.nanmax(k[:, 1, 1]))] if ok.any() else None,
        "max_back_pose_error_rad": finite_max(run.back_pose_error),
        "max_back_torque_error_Nm": finite_max(run.back_torque_error),
        "max_forward_pose_error_rad": finite_max(run.forward_pose_error),
        "failures": sorted({r.status for r in run.results if not r.success}),
    }


def write_study(study: dict, profile: StanceProfile, out_dir) -> dict:
    """Write CSV per run and the plots (profile; q_a, q_f, τ, K per mode; Appendix D back computation)
    into out_dir. Returns a summary dict."""
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    pct, pitch, tq = profile.sample(None)
    fig, ax = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    ax[0].plot(pct, np.degrees(pitch))
    ax[0].plot(profile.percent, np.degrees(profile.pitch), "o", ms=3)
    ax[0].set_ylabel("pitch beta [deg] (+ = plantarflexion)")
    ax[1].plot(pct, tq)
    ax[1].plot(profile.percent, profile.torque_per_kg, "o", ms=3)
    ax[1].set_ylabel("f_beta [Nm/kg]")
    ax[1].set_xlabel("stance [%]")
    for a in ax:
        a.grid(True, alpha=0.3)
    fig.suptitle("Stance profile (thesis Fig. 4.13 reconstruction)", fontsize=10)
    fig.subplots_adjust(left=0.08, right=0.97, bottom=0.08, top=0.9, wspace=0.3, hspace=0.35)
    fig.savefig(out / "stance_profile.png", dpi=90)
    plt.close(fig)
    files.append("stance_profile.png")
    summaries = {}
    for cond in ("offline", "rig"):
        runs = study.get(cond) or {}
        if not runs:
            continue
        for name, run in runs.items():
            header, rows = run.table()
            fname = f"gait_{cond}_{name}.csv"
            with (out / fname).open("w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(header)
                for row in rows:
                    w.writerow([f"{v:.9g}" for v in row])
            files.append(fname)
            summaries[f"{cond}.{name}"] = summary(run)
        fig, axes = plt.subplots(4, len(runs), figsize=(4.2 * len(runs), 10), sharex=True, squeeze=False,
                                 )
        for col, (name, run) in enumerate(runs.items()):
            x = run.percent
            qa = run.column("actuator_lengths")
            qf = run.column("spring_deflections")
            tau = run.column("leg_forces")
            k = run.column("stiffness_matrix")
            for i in range(3):
                axes[0, col].plot(x, qa[:, i], label=f"q_a{i + 1}")
                axes[1, col].plot(x, qf[:, i] * 1e3, label=f"q_f{i + 1}")
                axes[2, col].plot(x, tau[:, i], label=f"tau{i + 1}")
            d0_max = max(sp.d0 for sp in study["params"].springs)
            axes[1, col].axhline(1e3 * d0_max, color="k", lw=0.5)
            axes[1, col].axhline(-1e3 * d0_max, color="k", lw=0.5)
            axes[2, col].axhline(study["params"].limits.max_leg_force, color="r", lw=0.5, ls="--")
            axes[2, col].axhline(-study["params"].limits.max_leg_force, color="r", lw=0.5, ls="--")
            axes[3, col].plot(x, k[:, 0, 0], label="k_bb (pitch)")
            axes[3, col].plot(x, k[:, 1, 1], label="k_gg (roll)")
            axes[3, col].plot(x, k[:, 0, 1], label="k_bg")
            axes[0, col].set_title(f"{name} (torque x {run.torque_scale:.3g})", fontsize=9)
            axes[0, col].set_ylabel("q_a [m]")
            axes[1, col].set_ylabel("q_f [mm]")
            axes[2, col].set_ylabel("leg force [N]")
            axes[3, col].set_ylabel("K [Nm/rad]")
            axes[3, col].set_xlabel("stance [%]")
            for r in range(4):
                axes[r, col].grid(True, alpha=0.3)
                axes[r, col].legend(fontsize=7)
        d0s = sorted({sp.d0 for sp in study["params"].springs})
        fig.suptitle(f"Gait study, {cond} conditions (d0 = {'/'.join(f'{v:g}' for v in d0s)} m); red: 500 N rig limit",
                     fontsize=10)
        fig.subplots_adjust(left=0.08, right=0.97, bottom=0.08, top=0.9, wspace=0.3, hspace=0.35)
        fig.savefig(out / f"gait_{cond}.png", dpi=90)
        plt.close(fig)
        files.append(f"gait_{cond}.png")
        # Appendix D: back computation of angle and torque from the solution (Alg. 3)
        fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        for name, run in runs.items():
            ok = run.valid
            axes[0].plot(run.percent[ok], np.degrees(run.pitch[ok]), "-", lw=2, alpha=0.4)
            axes[0].plot(run.percent[ok], np.degrees(run.back_pose[ok, 0]), ".",
                         ms=3, label=f"{name}: max err {np.nanmax(run.back_pose_error):.1e} rad")
            axes[1].plot(run.percent[ok], run.torque[ok], "-", lw=2, alpha=0.4)
            axes[1].plot(run.percent[ok], run.back_torque[ok, 0], ".", ms=3,
                         label=f"{name}: max err {np.nanmax(run.back_torque_error):.1e} Nm")
        axes[0].set_ylabel("pitch [deg]")
        axes[1].set_ylabel("f_beta [Nm]")
        axes[1].set_xlabel("stance [%]")
        for a in axes:
            a.legend(fontsize=7)
            a.grid(True, alpha=0.3)
        fig.suptitle(f"Appendix D: back computation (Alg. 3) vs input, {cond}", fontsize=10)
        fig.subplots_adjust(left=0.08, right=0.97, bottom=0.08, top=0.9, wspace=0.3, hspace=0.35)
        fig.savefig(out / f"gait_{cond}_back_computation.png", dpi=90)
        plt.close(fig)
        files.append(f"gait_{cond}_back_computation.png")
    return {"files": files, "rig_scale": study.get("rig_scale"), "runs": summaries,
            "profile_source": profile.source}
