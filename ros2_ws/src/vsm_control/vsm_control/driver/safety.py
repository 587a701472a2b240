"""Safety limits of the driver, enforced whatever the controller sends. Plain Python, no ROS.

Limits (sources):
  * actuator stroke ranges of the VSM legs and load-unit legs, 500 N leg force, 10 bar chamber
    pressure, spring stroke, work range: config/rig.yaml via vsm_control.model.params;
  * velocity / force-rate limits, command watchdog, margins, sensor cross-check: config/driver.yaml.

Two kinds of checks:
  * commands (`validate_actuator_command`, `validate_load_command`): NaN, wrong length, beyond a
    limit -> `CommandRejected` with the reason; nothing is clipped and the previous target stays;
  * feedback (`FeedbackMonitor.check`): measured force > 500 N, chamber pressure > 10 bar (from
    the measured force through the spring model, thesis eq. 3.15-3.17), spring beyond its stroke,
    positions / pose outside their ranges, and the plausibility cross-check of the sensors
    F_model = F(|d_i(x)| - q_a,i) (eq. 3.3, 3.4, 3.17) against the measured leg force. Any of them
    returns a fault reason; the cycle then quick-stops every drive.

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
    plausibility_tolerance: float       # [N]
    plausibility_cycles: int
    # commands and timing
    watchdog_timeout: float             # [s]
    max_command_age: float              # [s]
    enable_timeout: float               # [s]
    disable_timeout: float              # [s]
    # ROS side
    rig_state_rate: float               # [Hz]
    diagnostics_rate: float             # [Hz]
    stale_sensor_age: float             # [s]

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
    vsm, load, cmd, fb, en, ros = (require(raw, k, str(path)) for k in ("vsm_drives", "load_drives", "command",
                                                                        "feedback", "enable", "ros"))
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
        watchdog_timeout=section_number(cmd, "watchdog_timeout", "command", positive=True),
        max_command_age=section_number(cmd, "max_age", "command", positive=True),
        enable_timeout=section_number(en, "timeout", "enable", positive=True),
        disable_timeout=section_number(en, "disable_timeout", "enable", positive=True),
        rig_state_rate=section_number(ros, "rig_state_rate", "ros", positive=True),
        diagnostics_rate=section_number(ros, "diagnostics_rate", "ros", positive=True),
        stale_sensor_age=section_number(ros, "stale_sensor_age", "ros", positive=True),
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
        law = self._law = limits.params.spring.law
        self._implausible = [0, 0, 0]
        self._vsm_range = limits.vsm_position_limits
        self._load_range = limits.load_position_limits
        self.last_estimate: SpringEstimate | None = None
        # The spring law is a decreasing bijection F(q_f) and each chamber pressure is monotonic in
        # q_f, so "both pressures <= p_max" and "|q_f| <= stroke" are exactly force intervals:
        # computed once here, compared every cycle (no inversion of eq. 3.16 in the cycle).
        q_lo, q_hi = law.deflection_for_pressure(limits.max_chamber_pressure)
        self._pressure_force_range = (law.force(q_hi), law.force(q_lo))
        stroke = limits.max_spring_stroke
        self._stroke_force_range = (law.force(stroke), law.force(-stroke))

    def reset(self) -> None:
        self._implausible = [0, 0, 0]

    def estimate(self, m: Measurement) -> SpringEstimate:
        """Spring deflection and chamber pressures from the measured forces (eq. 3.15-3.17 inverted)
        and the model force from the measured pose and actuator positions (eq. 3.3, 3.4)."""
        law = self._law
        defl, pmax = [0.0] * 3, [0.0] * 3
        previous = self.last_estimate
        for i in range(3):
            guess = None if previous is None else float(previous.deflections[i])
            q = law.deflection(float(m.leg_forces[i]), guess)
            defl[i] = q
            pmax[i] = max(law.pressures(q))
        est = SpringEstimate(np.array(defl), np.array(pmax), np.array(self.model_forces(m)))
        self.last_estimate = est
        return est

    def check(self, m: Measurement) -> str | None:
        """First violated limit of this measurement, or None. Scalar code: runs every cycle."""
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
        law = self._law
        (fp_lo, fp_hi), (fs_lo, fs_hi) = self._pressure_force_range, self._stroke_force_range
        for i, f in enumerate(forces):
            if not fp_lo <= f <= fp_hi:
                p = max(law.pressures(law.deflection(f)))
                return (f"leg {i + 1} chamber pressure {p / PA_PER_BAR:.2f} bar exceeds "
                        f"{lim.max_chamber_pressure / PA_PER_BAR:.1f} bar (spring model at the measured "
                        f"force {f:.1f} N)")
            if not fs_lo <= f <= fs_hi:
                return (f"leg {i + 1} spring deflection {law.deflection(f) * 1e3:.2f} mm beyond the "
                        f"{lim.max_spring_stroke * 1e3:.2f} mm stroke")
        margin = lim.vsm_position_margin
        for i, q in enumerate(m.actuator_positions):
            lo, hi = self._vsm_range[i]
            if not lo - margin <= q <= hi + margin:
                return f"leg {i + 1} actuator position {q:.6f} m outside [{lo:.6f}, {hi:.6f}] m"
        margin = lim.load_position_margin
        for i, q in enumerate(m.load_positions):
            lo, hi = self._load_range[i]
            if not lo - margin <= q <= hi + margin:
                return f"load leg {i + 1} position {q:.6f} m outside [{lo:.6f}, {hi:.6f}] m"
        margin = lim.pose_margin
        for k, (name, (lo, hi)) in enumerate((("pitch", lim.pitch_range), ("roll", lim.roll_range))):
            if not lo - margin <= m.pose[k] <= hi + margin:
                return f"measured {name} {m.pose[k]:.4f} rad outside the work range [{lo:.4f}, {hi:.4f}] rad"
        model = self.model_forces(m)
        tol = lim.plausibility_tolerance
        counts = self._implausible
        for i in range(3):
            counts[i] = counts[i] + 1 if abs(model[i] - forces[i]) > tol else 0
        for i in range(3):
            if counts[i] >= lim.plausibility_cycles:
                return (f"leg {i + 1} sensors implausible: measured force {forces[i]:.1f} N, spring model "
                        f"{model[i]:.1f} N at the measured pose and actuator position for "
                        f"{counts[i]} cycles (stuck or faulty force/angle sensor?)")
        return None

    def model_forces(self, m: Measurement) -> list[float]:
        """F(|d_i(x)| - q_a,i) [N] for the measured pose and actuator positions (eq. 3.3, 3.4, 3.16);
        outside the chamber range the piston is on its end stop: +-inf."""
        law = self._law
        lengths, _, _ = kinematics.leg_geometry_scalar(self.limits.params, float(m.pose[0]), float(m.pose[1]),
                                                       second_order=False)
        out = []
        for length, q_a in zip(lengths, m.actuator_positions):
            q = length - float(q_a)
            out.append(law.force(q) if -law.d_a < q < law.d_b else math.copysign(math.inf, -q))
        return out
