"""The identification experiment: one script, run by any executor (in-process simulator or the ROS driver).

Order (issue #11): home the drives (positions referenced), tare the load cells and angle sensors
in the tare state (springs vented, control unit detached, ankle pinned: every true force 0, pose 0),
then the recorded part. At each pose of the design grid (config/calibration.yaml experiment):
  1. the control unit goes transparent (zero torque) and the VSM actuators move to the nominal
     model's zero-force lengths of the pose, q_a = l(x) - q_f0 (the ankle follows the legs);
  2. the control unit holds its legs (the pose stays put, it reacts whatever the legs push);
  3. each VSM leg in turn sweeps its spring at constant speed: extended until the measured force
     reaches stop_force (or the nominal deflection max_deflection d0), compressed the same way,
     back to its start. Every deflection is passed in both directions, so the seal friction's sign
     changes between the passes and its size is identified; the other legs stand still.
Recorded: every sample of the sweeps (raw sensor values, vsm_control.calibration.samples).

Executor (the interface both executors implement, plain methods):
  home()                            reference the drives' positions (the drives' homing)
  tare(samples) -> TareResult       readings in the tare state (fixtures set and released inside)
  set_load(mode)                    'transparent' (zero torque) or 'hold' (legs hold their positions)
  ramp(target, speed, record, segment, sweep_leg, stop) -> bool
                                    move the VSM actuators to `target` (3,) [m] at `speed` [m/s],
                                    appending each sample (time, q_a, q_a', pose_raw, forces_raw) to
                                    `record` (a SampleBuffer, or None) with its segment and sweep_leg;
                                    stop(sample) is called on every sample (it may raise
                                    ExperimentAborted); returns True as soon as it is True (the
                                    caller's next ramp reverses)
  settle(duration)                  wait [s] with the targets unchanged
  finish()                          leave the rig at rest with the control unit transparent
An executor raises ExperimentAborted when the rig refuses or faults (the reason is the message).

Guard (executor-independent): on every sample of every ramp the five load cells must balance the
ankle's torques (J^T tau + J_lu^T tau_lu = 0 with the nominal geometry and the tare's offsets,
within balance_tolerance + balance_relative of the torques, for balance_samples samples in a row);
a stuck or dead load cell breaks the balance and aborts the experiment. This replaces, during the
identification, the driver's cross-check against the spring model, which the uncalibrated model
cannot pass near the strokes' ends (config/calibration.yaml driver).
"""
from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from vsm_control.model import kinematics
from vsm_control.model.params import VSMParams
from vsm_control.model.spring import spring_deflection

from .parameters import TareResult
from .samples import SampleBuffer, Samples
from .settings import ExperimentSettings


class ExperimentAborted(RuntimeError):
    """The rig refused a step or faulted; nothing more is commanded."""


@dataclass(frozen=True)
class Sweep:
    leg: int                     # 0..2
    extend: np.ndarray           # (3,) q_a with leg `leg` at the extension end [m]
    compress: np.ndarray         # (3,) q_a at the compression end [m]


@dataclass(frozen=True)
class PoseStep:
    pose: np.ndarray             # (2,) nominal pose [rad]
    actuators: np.ndarray        # (3,) nominal zero-force q_a of the pose [m]
    sweeps: tuple[Sweep, ...]


@dataclass(frozen=True)
class ExperimentDesign:
    steps: tuple[PoseStep, ...]
    rest: np.ndarray             # (3,) nominal zero-force q_a of the zero pose (start and end) [m]
    settings: ExperimentSettings
    nominal: VSMParams           # the rig file it was planned with (the guard's geometry)

    @property
    def n_sweeps(self) -> int:
        return sum(len(s.sweeps) for s in self.steps)


def design_experiment(nominal: VSMParams, settings: ExperimentSettings) -> ExperimentDesign:
    """The pose grid and the sweep ends from the nominal rig (actuator ranges kept with a margin of
    the sweep: a pose whose sweeps leave the stroke range is refused with the reason)."""
    lim = nominal.limits
    q_f0 = np.array([float(spring_deflection(sp, 0.0)) for sp in nominal.springs])
    steps = []
    for pitch in settings.pitch:
        for roll in settings.roll:
            pose = np.array([pitch, roll])
            if not lim.pose_in_range(pose):
                raise ValueError(f"experiment pose {pose.tolist()} rad outside the work range")
            q_a0 = kinematics.leg_lengths(nominal, pose) - q_f0
            sweeps = []
            for i, sp in enumerate(nominal.springs):
                stroke = settings.max_deflection * sp.d0
                ext, comp = q_a0.copy(), q_a0.copy()
                ext[i] -= stroke - q_f0[i]       # q_f = l - q_a = +stroke
                comp[i] += stroke + q_f0[i]      # q_f = -stroke
                for q in (ext, comp):
                    if np.any(q < lim.actuator_min) or np.any(q > lim.actuator_max):
                        raise ValueError(f"experiment pose {pose.tolist()} rad: leg {i + 1}'s sweep leaves the "
                                         f"actuator range")
                sweeps.append(Sweep(leg=i, extend=ext, compress=comp))
            steps.append(PoseStep(pose=pose, actuators=q_a0, sweeps=tuple(sweeps)))
    if not steps:
        raise ValueError("experiment: no pose (experiment.pitch x experiment.roll is empty)")
    rest = kinematics.leg_lengths(nominal, (0.0, 0.0)) - q_f0
    return ExperimentDesign(steps=tuple(steps), rest=rest, settings=settings, nominal=nominal)


class LoadCellGuard:
    """The torque balance of the five load cells (module docstring), with the nominal geometry."""

    def __init__(self, nominal: VSMParams, offsets, settings: ExperimentSettings):
        self.nominal = nominal
        self.offsets = np.asarray(offsets, dtype=float)
        self.cfg = settings
        self.count = 0
        self.worst = 0.0            # [Nm] largest imbalance beyond the relative allowance seen

    def __call__(self, pose, forces) -> None:
        true = np.asarray(forces, dtype=float) - self.offsets
        j = kinematics.jacobian_pinv(self.nominal, pose)
        j_lu = kinematics.load_unit_jacobian(self.nominal.load_unit, pose)
        parts = np.vstack([j * true[:3, None], j_lu * true[3:5, None]])       # (5,2) torque of each leg [Nm]
        imbalance = np.abs(parts.sum(axis=0))
        allowed = self.cfg.balance_tolerance + self.cfg.balance_relative * np.abs(parts).sum(axis=0)
        excess = float(np.max(imbalance - allowed))
        self.worst = max(self.worst, float(np.max(imbalance)))
        self.count = self.count + 1 if excess > 0.0 else 0
        if self.count >= self.cfg.balance_samples:
            raise ExperimentAborted(
                f"the load cells disagree: their torques on the ankle do not balance (off by "
                f"{imbalance.round(2).tolist()} Nm at pose {np.round(pose, 4).tolist()} rad for {self.count} samples): "
                f"a stuck or dead load cell?")


RATE_WINDOW = 0.05   # [s] the force rate of the stop rule is the slope over this long (feedback stamps jitter)


def stop_rule(guard: LoadCellGuard, leg: int | None = None, direction: float = 0.0,
              stop_force: float = 0.0, lead_time: float = 0.0) -> Callable:
    """Per sample: the guard, then (for a sweep) turn back when the moving leg's force, extrapolated
    `lead_time` [s] ahead at its rate over the last RATE_WINDOW (the reversal's latency: feedback
    period, transport, the drive's lag), reaches stop_force on the side the ramp drives it
    (direction -1: extending, the spring pulls; +1: compressing), or when a control-unit leg does
    while the moving leg's force is on that side (the reaction grows with it)."""
    history: deque = deque()

    def stop(sample) -> bool:
        t, _, _, pose, forces = sample
        guard(pose, forces)
        if leg is None:
            return False
        true = np.asarray(forces, dtype=float) - guard.offsets
        side = true[leg] * direction
        reaction = float(np.max(np.abs(true[3:5])))
        history.append((t, side, reaction))
        while len(history) > 2 and t - history[1][0] >= RATE_WINDOW:
            history.popleft()
        t0, side0, reaction0 = history[0]
        ahead_side, ahead_reaction = side, reaction
        if t - t0 >= 0.5 * RATE_WINDOW:
            ahead_side += max(0.0, (side - side0) / (t - t0)) * lead_time
            ahead_reaction += max(0.0, (reaction - reaction0) / (t - t0)) * lead_time
        return bool(ahead_side >= stop_force or (side > 0.0 and ahead_reaction >= stop_force))
    return stop


@dataclass
class ExperimentRecord:
    """What an experiment run produced."""

    tare: TareResult
    samples: Samples
    duration: float                         # [s] wall time of the run
    turned_by_force: int                    # sweep ends reached by stop_force (the others by the deflection cap)
    balance_worst: float = 0.0              # [Nm] largest torque imbalance of the load cells seen (the guard)
    log: list[str] = field(default_factory=list)


def run_experiment(executor, design: ExperimentDesign, progress: Callable[[str], None] | None = None
                   ) -> ExperimentRecord:
    """Run the script on `executor` (see the module docstring); ExperimentAborted passes through
    after executor.finish()."""
    say = progress or (lambda msg: None)
    cfg = design.settings
    t0 = time.monotonic()
    log: list[str] = []

    def note(msg: str) -> None:
        log.append(msg)
        say(msg)

    note("homing the drives")
    executor.home()
    note(f"tare ({cfg.tare_samples} readings per channel)")
    tare = executor.tare(cfg.tare_samples)
    buffer = SampleBuffer()
    guard = LoadCellGuard(design.nominal, tare.force_offsets, cfg)
    guard_only = stop_rule(guard)
    segment = 0
    by_force = 0
    try:
        for k, step in enumerate(design.steps):
            note(f"pose {k + 1}/{len(design.steps)}: pitch {step.pose[0]:+.3f} rad, roll {step.pose[1]:+.3f} rad")
            executor.set_load("transparent")
            executor.ramp(step.actuators, cfg.move_speed, None, -1, -1, guard_only)
            executor.settle(cfg.settle_time)
            executor.set_load("hold")
            executor.settle(cfg.settle_time)
            for sweep in step.sweeps:
                for target, direction in ((sweep.extend, -1.0), (sweep.compress, 1.0)):
                    stop = stop_rule(guard, sweep.leg, direction, cfg.stop_force, cfg.stop_lead_time)
                    by_force += bool(executor.ramp(target, cfg.sweep_speed, buffer, segment, sweep.leg, stop))
                executor.ramp(step.actuators, cfg.sweep_speed, buffer, segment, sweep.leg, guard_only)
                segment += 1
        executor.set_load("transparent")
        executor.ramp(design.rest, cfg.move_speed, None, -1, -1, guard_only)
    finally:
        executor.finish()
    samples = buffer.freeze()
    note(f"recorded {len(samples)} samples in {segment} sweeps ({by_force} sweep ends turned by the force limit)")
    return ExperimentRecord(tare=tare, samples=samples, duration=time.monotonic() - t0, turned_by_force=by_force,
                            balance_worst=guard.worst, log=log)
