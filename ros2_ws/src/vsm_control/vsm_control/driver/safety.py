"""Safety limits of the driver, enforced whatever the controller sends. Plain Python, no ROS.

Limits (sources):
  * actuator stroke ranges of the VSM legs and load-unit legs, 500 N leg force, 10 bar chamber
    pressure, spring stroke, work range: config/rig.yaml via vsm_control.model.params;
  * velocity / force-rate limits, command watchdog, margins, sensor cross-check: config/driver.yaml.

Two kinds of checks:
  * commands (`validate_actuator_command`, `validate_load_command`): NaN, wrong length, beyond a
    limit -> `CommandRejected` with the reason; nothing is clipped and the previous target stays;
  * feedback (`FeedbackMonitor.check`): measured force > 500 N, chamber pressure > 10 bar (from
    the measured force through each leg's own spring model, thesis eq. 3.15-3.17, VSMParams.laws[i]),
    spring beyond its stroke (limits.spring_strokes[i]), positions / pose outside their ranges, and
    the plausibility cross-check of the sensors F_model = F_i(|d_i(x)| - q_a,i) (eq. 3.3, 3.4, 3.16)
    against the measured leg force (driver.plausibility: a band of floor + relative force + seal
    friction). Any of them returns a fault reason; the cycle then quick-stops every drive. The
    measurement is the calibrated one (driver.corrections). A drive not referenced yet (incremental,
    not homed) has no known position: its position checks and its leg's cross-check are skipped
    (the driver never enables such a drive; homing bounds its travel instead, driver.homing).

Units SI (m, m/s, N, Pa, rad); leg indices 0..2 = thesis legs 1..3.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vsm_control.config import config_path, load_yaml, require, section_integer, section_number
from vsm_control.model import kinematics
from vsm_control.model.params import VSMParams, load_params

from .plausibility import SpringCrossCheck
from .soft_limits import SoftLimitConfig, load_soft_limit_config

DRIVER_CONFIG_FILE = "driver.yaml"
PA_PER_BAR = 1e5

# LoadCommand modes (vsm_interfaces/LoadCommand MODE_*).
LOAD_MODE_OFF = 0
LOAD_MODE_TORQUE = 1
LOAD_MODE_LEG_POSITION = 2
LOAD_MODE_LEG_FORCE = 3
LOAD_MODES = {LOAD_MODE_OFF: "off", LOAD_MODE_TORQUE: "torque", LOAD_MODE_LEG_POSITION: "leg position",
              LOAD_MODE_LEG_FORCE: "leg force"}


class CommandRejected(ValueError):
    """A command that is malformed, stale or beyond a limit; the message is the reason."""


@dataclass(frozen=True, eq=False)
class SafetyLimits:
    params: VSMParams
    # VSM drives
    actuator_min: np.ndarray            # (3,) [m]
    actuator_max: np.ndarray            # (3,) [m]
    vsm_velocity_limit: float           # [m/s]
    vsm_position_margin: float          # [m]
    # load unit
    load_min: np.ndarray                # (2,) [m]
    load_max: np.ndarray                # (2,) [m]
    load_max_force: float               # [N]
    load_velocity_limit: float          # [m/s]
    load_force_rate_limit: float        # [N/s]
    load_position_margin: float         # [m]
    # measured quantities
    max_leg_force: float                # [N]
    force_margin: float                 # [N]
    max_chamber_pressure: float         # [Pa] absolute
    max_spring_stroke: float            # [m]
    pitch_range: tuple[float, float]    # [rad]
    roll_range: tuple[float, float]     # [rad]
    pose_margin: float                  # [rad]
    plausibility_tolerance: float       # [N] floor of the cross-check band (driver.plausibility)
    plausibility_cycles: int
    plausibility_relative_tolerance: float   # [-] of the model force
    feedback_hold_cycles: int           # consecutive incomplete SYNCs after which the setpoints are held
    # commands and timing
    watchdog_timeout: float             # [s]
    max_command_age: float              # [s]
    enable_timeout: float               # [s]
    disable_timeout: float              # [s]
    # ROS side
    rig_state_rate: float               # [Hz]
    diagnostics_rate: float             # [Hz]
    stale_sensor_age: float             # [s]
    # commissioning (driver.homing, driver.tare)
    homing_max_force: float = 250.0     # [N] any measured leg force beyond this aborts homing
    tare_samples: int = 200             # readings a Tare request averages by default
    tare_max_samples: int = 20000       # largest Tare request
    tare_max_force_std: float = 5.0     # [N] a noisier force channel: the rig is not at rest, tare refused
    tare_max_angle_std: float = 0.002   # [rad]
    # [s] a fresh command-authority claim's time to its first command (driver.authority)
    claim_grace: float = 10.0
    #: soft limits (driver.soft_limits: config/driver.yaml soft_limits); None: only the hard faults
    soft: SoftLimitConfig | None = None

    @property
    def vsm_position_limits(self) -> list[tuple[float, float]]:
        return [(float(a), float(b)) for a, b in zip(self.actuator_min, self.actuator_max)]

    @property
    def load_position_limits(self) -> list[tuple[float, float]]:
        return [(float(a), float(b)) for a, b in zip(self.load_min, self.load_max)]


def load_safety_limits(driver_config: str | Path | None = None,
                       params: VSMParams | None = None) -> SafetyLimits:
    """Combine config/driver.yaml with the rig parameters (config/rig.yaml)."""
    path = Path(driver_config) if driver_config is not None else config_path(DRIVER_CONFIG_FILE)
    raw = load_yaml(path)
    params = load_params() if params is None else params
    if params.load_unit is None:
        raise ValueError("rig parameters have no load_unit section (needed for the load drives)")
    vsm, load, cmd, fb, en, ros, hm, tare = (
        require(raw, k, str(path)) for k in ("vsm_drives", "load_drives", "command", "feedback", "enable", "ros",
                                             "homing", "tare"))
    lim, lu = params.limits, params.load_unit.limits
    return SafetyLimits(
        params=params,
        actuator_min=np.array(lim.actuator_min, dtype=float), actuator_max=np.array(lim.actuator_max, dtype=float),
        vsm_velocity_limit=section_number(vsm, "velocity_limit", "vsm_drives", positive=True),
        vsm_position_margin=section_number(vsm, "position_margin", "vsm_drives", nonneg=True),
        load_min=np.array(lu.actuator_min, dtype=float), load_max=np.array(lu.actuator_max, dtype=float),
        load_max_force=float(lu.max_leg_force),
        load_velocity_limit=section_number(load, "velocity_limit", "load_drives", positive=True),
        load_force_rate_limit=section_number(load, "force_rate_limit", "load_drives", positive=True),
        load_position_margin=section_number(load, "position_margin", "load_drives", nonneg=True),
        max_leg_force=float(lim.max_leg_force),
        force_margin=section_number(fb, "force_margin", "feedback", nonneg=True),
        max_chamber_pressure=float(lim.max_chamber_pressure), max_spring_stroke=float(lim.max_spring_stroke),
        pitch_range=tuple(lim.pitch_range), roll_range=tuple(lim.roll_range),
        pose_margin=section_number(fb, "pose_margin", "feedback", nonneg=True),
        plausibility_tolerance=section_number(fb, "plausibility_force_tolerance", "feedback", positive=True),
        plausibility_cycles=section_integer(fb, "plausibility_cycles", "feedback", lo=1),
        feedback_hold_cycles=section_integer(fb, "hold_missed_cycles", "feedback", lo=1),
        plausibility_relative_tolerance=section_number(fb, "plausibility_relative_tolerance", "feedback",
                                                       nonneg=True),
        watchdog_timeout=section_number(cmd, "watchdog_timeout", "command", positive=True),
        max_command_age=section_number(cmd, "max_age", "command", positive=True),
        enable_timeout=section_number(en, "timeout", "enable", positive=True),
        disable_timeout=section_number(en, "disable_timeout", "enable", positive=True),
        rig_state_rate=section_number(ros, "rig_state_rate", "ros", positive=True),
        diagnostics_rate=section_number(ros, "diagnostics_rate", "ros", positive=True),
        stale_sensor_age=section_number(ros, "stale_sensor_age", "ros", positive=True),
        homing_max_force=section_number(hm, "max_force", "homing", positive=True),
        tare_samples=section_integer(tare, "samples", "tare", lo=2),
        tare_max_samples=section_integer(tare, "max_samples", "tare", lo=2),
        tare_max_force_std=section_number(tare, "max_force_std", "tare", positive=True),
        tare_max_angle_std=section_number(tare, "max_angle_std", "tare", positive=True),
        claim_grace=section_number(require(raw, "authority", str(path)), "claim_grace", "authority", positive=True),
        soft=load_soft_limit_config(path),
    )


# ---- commands ----------------------------------------------------------------------------------
def _finite_vector(values, n: int, what: str, unit: str) -> np.ndarray:
    try:
        arr = np.array(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise CommandRejected(f"{what}: not numeric: {values!r}") from None
    if arr.shape != (n,):
        raise CommandRejected(f"{what}: expected {n} values [{unit}], got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise CommandRejected(f"{what}: non-finite value in {arr.tolist()}")
    return arr


def validate_actuator_command(limits: SafetyLimits, actuator_lengths, velocity_limit: float = 0.0
                              ) -> tuple[np.ndarray, float]:
    """Check an ActuatorCommand: 3 finite targets inside the stroke range [m], velocity limit
    0/NaN (= configured) or in (0, configured] [m/s]. Returns (targets, velocity limit)."""
    targets = _finite_vector(actuator_lengths, 3, "actuator_lengths", "m")
    for i, (q, lo, hi) in enumerate(zip(targets, limits.actuator_min, limits.actuator_max)):
        if not lo <= q <= hi:
            raise CommandRejected(f"actuator_lengths[{i}] = {q:.6f} m outside the stroke range "
                                  f"[{lo:.6f}, {hi:.6f}] m of leg {i + 1}")
    v = float(velocity_limit) if velocity_limit is not None else 0.0
    if math.isnan(v) or v == 0.0:
        v = limits.vsm_velocity_limit
    elif not 0.0 < v <= limits.vsm_velocity_limit:
        raise CommandRejected(f"velocity_limit = {v:g} m/s outside (0, {limits.vsm_velocity_limit:g}] m/s")
    return targets, v


@dataclass(frozen=True)
class LoadTarget:
    """A validated load-unit target: mode 'hold', 'position' [m] or 'force' [N] per leg."""

    mode: str
    values: np.ndarray | None


def validate_load_command(limits: SafetyLimits, mode: int, torque=None, leg_targets=None,
                          pose=None) -> LoadTarget:
    """Check a LoadCommand (vsm_interfaces/LoadCommand). MODE_TORQUE maps the end-effector torque
    [Nm] to the two leg forces at the measured pose (f = J†_luᵀ τ, thesis eq. 3.12, non-redundant:
    unique), which must respect the load-unit force limit."""
    if mode not in LOAD_MODES:
        raise CommandRejected(f"load mode {mode!r} unknown (one of {sorted(LOAD_MODES)})")
    if mode == LOAD_MODE_OFF:
        return LoadTarget("hold", None)
    if mode == LOAD_MODE_LEG_POSITION:
        targets = _finite_vector(leg_targets, 2, "leg_targets", "m")
        for i, (q, lo, hi) in enumerate(zip(targets, limits.load_min, limits.load_max)):
            if not lo <= q <= hi:
                raise CommandRejected(f"leg_targets[{i}] = {q:.6f} m outside the load-unit stroke "
                                      f"[{lo:.6f}, {hi:.6f}] m")
        return LoadTarget("position", targets)
    if mode == LOAD_MODE_LEG_FORCE:
        forces = _finite_vector(leg_targets, 2, "leg_targets", "N")
    else:
        tau = _finite_vector(torque, 2, "torque", "Nm")
        if pose is None or not np.all(np.isfinite(pose)):
            raise CommandRejected("torque mode needs a measured pose (no feedback yet)")
        try:
            forces = kinematics.load_unit_leg_forces(limits.params.load_unit, pose, tau)
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise CommandRejected(f"torque {tau.tolist()} Nm cannot be mapped at pose "
                                  f"{[float(v) for v in pose]}: {exc}") from None
    for i, f in enumerate(forces):
        if abs(f) > limits.load_max_force:
            raise CommandRejected(f"load leg {i + 1} force {f:.1f} N beyond the {limits.load_max_force:.0f} N limit")
    return LoadTarget("force", np.array(forces, dtype=float))


def step_toward(current: float, target: float, max_step: float) -> float:
    """Rate limiting of one setpoint: toward `target` by at most `max_step` (velocity x period)."""
    return current + max(-max_step, min(max_step, target - current))


# ---- feedback ----------------------------------------------------------------------------------
@dataclass
class Measurement:
    """One cycle's feedback in SI units."""

    actuator_positions: np.ndarray      # (3,) q_a [m]
    leg_forces: np.ndarray              # (3,) measured, sign of eq. 3.17 [N]
    pose: np.ndarray                    # (2,) [beta, gamma] [rad]
    load_positions: np.ndarray          # (2,) [m]
    load_forces: np.ndarray             # (2,) measured by the load cells [N]


@dataclass
class SpringEstimate:
    deflections: np.ndarray             # (3,) q_f from the measured force [m]
    pressures_max: np.ndarray           # (3,) higher chamber pressure [Pa] absolute
    model_forces: np.ndarray            # (3,) F(|d_i(x)| - q_a,i) [N]


class FeedbackMonitor:
    """Checks every cycle's measurement; returns the first violated limit as a reason.
    `estimate` (deflections, pressures for RigState) is for the ROS side, not needed by `check`."""

    def __init__(self, limits: SafetyLimits):
        self.limits = limits
        self._laws = limits.params.laws
        self._strokes = tuple(float(s) for s in limits.params.limits.spring_strokes)
        self._cross = SpringCrossCheck(limits.params, limits.plausibility_tolerance,
                                       limits.plausibility_relative_tolerance, limits.plausibility_cycles)
        self._vsm_range = limits.vsm_position_limits
        self._load_range = limits.load_position_limits
        self.last_estimate: SpringEstimate | None = None
        # Each leg's spring law is a decreasing bijection F(q_f) and each chamber pressure is monotonic
        # in q_f, so "both pressures <= p_max" and "|q_f| <= stroke" are exactly force intervals per
        # leg: computed once here, compared every cycle (no inversion of eq. 3.16 in the cycle).
        self._pressure_force_range, self._stroke_force_range = [], []
        for law, stroke in zip(self._laws, self._strokes):
            q_lo, q_hi = law.deflection_for_pressure(limits.max_chamber_pressure)
            self._pressure_force_range.append((law.force(q_hi), law.force(q_lo)))
            self._stroke_force_range.append((law.force(stroke), law.force(-stroke)))

    def reset(self) -> None:
        self._cross.reset()

    def estimate(self, m: Measurement) -> SpringEstimate:
        """Spring deflection and chamber pressures from the measured forces (eq. 3.15-3.17 inverted)
        and the model force from the measured pose and actuator positions (eq. 3.3, 3.4)."""
        defl, pmax = [0.0] * 3, [0.0] * 3
        previous = self.last_estimate
        for i, law in enumerate(self._laws):
            guess = None if previous is None else float(previous.deflections[i])
            q = law.deflection(float(m.leg_forces[i]), guess)
            defl[i] = q
            pmax[i] = max(law.pressures(q))
        est = SpringEstimate(np.array(defl), np.array(pmax), np.array(self.model_forces(m)))
        self.last_estimate = est
        return est

    def check(self, m: Measurement, referenced=None, cross_check: bool = True) -> str | None:
        """First violated limit of this measurement, or None. Scalar code: runs every cycle.
        `referenced` (5 flags: 3 VSM drives, then the load-unit drives; None = all): drives whose
        position is known (module docstring). `cross_check` False: the spring-model cross-check is
        not evaluated (the driver's TARE state only: the rig's fixtures make the model wrong)."""
        lim = self.limits
        isfinite = math.isfinite
        for name, arr in (("actuator position", m.actuator_positions), ("leg force", m.leg_forces),
                          ("pose", m.pose), ("load-unit position", m.load_positions),
                          ("load-unit force", m.load_forces)):
            for v in arr:
                if not isfinite(v):
                    return f"non-finite {name} feedback {np.asarray(arr).tolist()}"
        force_limit = lim.max_leg_force + lim.force_margin
        forces = [float(f) for f in m.leg_forces]
        for i, f in enumerate(forces):
            if abs(f) > force_limit:
                return f"leg {i + 1} force {f:.1f} N exceeds the {lim.max_leg_force:.0f} N limit"
        load_force_limit = lim.load_max_force + lim.force_margin
        for i, f in enumerate(m.load_forces):
            if abs(f) > load_force_limit:
                return f"load leg {i + 1} force {f:.1f} N exceeds the {lim.load_max_force:.0f} N limit"
        for i, f in enumerate(forces):
            law = self._laws[i]
            (fp_lo, fp_hi), (fs_lo, fs_hi) = self._pressure_force_range[i], self._stroke_force_range[i]
            if not fp_lo <= f <= fp_hi:
                p = max(law.pressures(law.deflection(f)))
                return (f"leg {i + 1} chamber pressure {p / PA_PER_BAR:.2f} bar exceeds "
                        f"{lim.max_chamber_pressure / PA_PER_BAR:.1f} bar (spring model at the measured "
                        f"force {f:.1f} N)")
            if not fs_lo <= f <= fs_hi:
                return (f"leg {i + 1} spring deflection {law.deflection(f) * 1e3:.2f} mm beyond the "
                        f"{self._strokes[i] * 1e3:.2f} mm stroke")
        known = (True,) * 5 if referenced is None else referenced
        margin = lim.vsm_position_margin
        for i, q in enumerate(m.actuator_positions):
            lo, hi = self._vsm_range[i]
            if known[i] and not lo - margin <= q <= hi + margin:
                return f"leg {i + 1} actuator position {q:.6f} m outside [{lo:.6f}, {hi:.6f}] m"
        margin = lim.load_position_margin
        for i, q in enumerate(m.load_positions):
            lo, hi = self._load_range[i]
            if known[3 + i] and not lo - margin <= q <= hi + margin:
                return f"load leg {i + 1} position {q:.6f} m outside [{lo:.6f}, {hi:.6f}] m"
        margin = lim.pose_margin
        for k, (name, (lo, hi)) in enumerate((("pitch", lim.pitch_range), ("roll", lim.roll_range))):
            if not lo - margin <= m.pose[k] <= hi + margin:
                return f"measured {name} {m.pose[k]:.4f} rad outside the work range [{lo:.4f}, {hi:.4f}] rad"
        if not cross_check:
            self._cross.reset()
            return None
        return self._cross.check(forces, m.pose, m.actuator_positions, known[:3])

    def model_forces(self, m: Measurement) -> list[float]:
        """F_i(|d_i(x)| - q_a,i) [N] for the measured pose and actuator positions (eq. 3.3, 3.4, 3.16),
        each leg's own law; outside the chamber range the piston is on its end stop: +-inf."""
        return self._cross.model_forces(m.pose, m.actuator_positions)
