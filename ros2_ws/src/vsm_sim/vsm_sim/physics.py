"""Dynamic model of the VSM test rig (thesis sections 3.7 and 5), the `RigModel` behind the
simulated CAN devices.

What is modelled (parameters: config/rig.yaml via vsm_control.model for geometry and the spring
law, or a truth file's own true values and imperfections (vsm_sim.truth); sim.yaml
(vsm_sim.sim_config) for everything below):

* End-effector: the gimbal of ring (pitch beta about y) and plate (roll gamma about x), two rigid
  bodies with principal inertias, nested as the rotation convention says (intrinsic
  R = Rx(gamma) Ry(beta), thesis eq. 3.2: the roll body is the outer one). Lagrange's equations
      M(x) x'' + c(x, x') = Q_legs + Q_load_unit + t_ext - delta x'
  with the configuration-dependent inertia of the inner body, its velocity-product terms c, and
  viscous joint damping delta (0.05 Nms/rad, thesis 4.7), t_ext the external torque applied on
  the end-effector (= -f, the load torque of model.quasistatic). Centres of mass on the axes: no
  gravity.
  Pistons/rods of the VSM legs and the load-unit leg tubes move with their leg lengths; their
  mass m enters as the constant inertia m J0^T J0 with the leg Jacobian J0 at the home pose.
* VSM legs (thesis eq. 3.4): leg length L_i(x) = q_a,i + q_f,i; the spring deflection q_f = L - q_a
  is not a state of its own (the piston rides on the end-effector). Spring force F_i (eq. 3.16,
  positive = leg pushes) acts on the end-effector as Q = J^T F with J = dL/dx (eq. 3.12), and
  pushes the spindle nut back with -F. One spring law per leg (vsm_sim.truth.leg_springs:
  params.springs where the parameters have per-leg springs, else params.spring in all three).
  Dead volume (V0 > A d0) lets the piston reach its end stops at q_f = +-d0: a contact stiffness
  (sim.yaml springs.end_stop_stiffness) adds to the gas force beyond them.
* Seal friction (truth imperfections.seal_friction F_i): a smooth Coulomb force between piston and
  cylinder, -F_i tanh(v / v_eps) on the piston's relative velocity v = dq_f/dt = J_i x' - q_a',
  v_eps = sim.yaml springs.seal_friction_velocity. It is part of the leg force F_i above: gas force,
  end stop and seal friction all act between piston and cylinder, so the end-effector, the spindle
  nut and the leg's load cell (in series with the whole cylinder, at its rod end) carry their sum;
  the spring law alone gives the force only "under negligence of friction" (thesis 5.1).
* Chamber model: `adiabatic` (thesis eq. 3.15/3.16: pressure is a function of the piston position,
  no state) or `thermal` (one temperature state per chamber, heat exchange with the wall).
* Spindle drives (3 VSM + 2 load unit), CSP position servo: P position loop, velocity limit,
  P velocity loop, force limit; the drive's current loop rejects the load up to the force limit
  (ideal load feed-forward), so unsaturated the closed loop is
      q'' = w_v (w_p (q_target - q) - q'),    -3 dB at position_bandwidth_hz,
  and saturated the load back-drives the nut of mass m: m q'' = F_drive - F_load - c q' (ball
  screw with viscous spindle/gear friction c, which the unsaturated loop also compensates).
  A disabled (quick-stopped) drive brakes and holds its position.
* Load unit (thesis 5): two rigid legs = drive carriage p in series with a stiff leg k (+ damping):
  F_lu = k (p - L_lu(x)) + c (p' - L_lu'). Position mode: carriage servo as above.
  Force mode: the leg force follows a first-order force loop to the target, minus the drive's
  speed limiter beyond its velocity limit.
* Workshop fixtures (set_fixtures; vsm_interfaces/SetFixture, the tare state of commissioning):
  vent_springs (both chambers of every spring open: no gas force, the seals' friction and the end
  stops remain; closing them refills the chambers to the truth's p0 at q_f = 0, so the spring law is
  the truth's again), detach_load_unit (the control unit's legs unpinned: no load-unit force; pinned
  again where they stand, at zero force), pin_ankle (the pose held at zero, rates zero; the technician
  moves the ankle there: with the control unit attached and braked that meets its rigid legs).
* Integrator: classical RK4 with a fixed step h = cycle_time / substeps (2 ms / 2 = 1 ms default).
  Stability: RK4 is stable for |lambda h| < 2.78 on the imaginary axis. The stiffest modes are the
  load-unit legs in position mode or braked (k = 2e6 N/m on the reflected end-effector inertia,
  ~630 rad/s) and the springs near the end of their stroke; measured with stability_number():
  max |lambda h| = 0.63 with the load unit holding, 0.82 with the springs at 90 % stroke (h = 1 ms).
  The force-mode speed limiter gain is bounded for the same reason (sim.yaml).
  A step that still leaves the valid state space (non-finite state, a spring outside its chamber
  range) raises SimulationDiverged and keeps the state of before the step.

The inner loop uses plain floats and `math` (numpy on 3-vectors costs microseconds per call):
geometry and the spring law come from the model's scalar hot paths
(vsm_control.model.kinematics.leg_geometry_scalar, vsm_control.model.params.SpringParams.law).
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from vsm_control.model import params as model_params, quasistatic, spring as model_spring
from vsm_control.model.kinematics import leg_geometry_scalar

# vsm_sim.sim_config owns the sim.yaml loaders; ServoParams, load_sim_config and sim_config_path are
# re-exported here for the old import path (vsm_control's test/driver_harness.py) while callers move.
from .sim_config import ServoParams, SimParams, load_sim_config, load_sim_params, sim_config_path  # noqa: F401
from .truth import Imperfections, leg_springs

N_LEGS = 3
N_LU = 2
N_DRIVES = N_LEGS + N_LU
LIMIT_SLACK = 2e-6   # [m] accepted beyond the actuator limits: one encoder count, rounding of the devices

# state layout (plain list of floats)
_IX = 0            # beta, gamma
_IV = 2            # beta', gamma'
_IQA = 4           # q_a (3)
_IVA = 7           # q_a' (3)
_IP = 10           # load-unit carriage positions (2)
_IVP = 12          # load-unit carriage velocities (2)
_IFF = 14          # load-unit force-loop states (2)
_ITH = 16          # chamber temperature ratios T/T_wall, (a, b) per leg (thermal model only)
_N_BASE = 16


class SimulationDiverged(RuntimeError):
    """The integrator left the valid state space; the rig state is that of before the step."""


# --------------------------------------------------------------------------------------------
# float helpers
# --------------------------------------------------------------------------------------------
def _chamber_volumes(law, area: float, q_f: float) -> tuple[float, float]:
    """Chamber volumes [m^3] at deflection q_f: V_a = A (d_a + q_f), V_b = A (d_b - q_f) (eq. 3.16)."""
    return area * (law.d_a + q_f), area * (law.d_b - q_f)


# --------------------------------------------------------------------------------------------
# the dynamic rig
# --------------------------------------------------------------------------------------------
class DynamicRig:
    """Dynamic model of the test rig implementing vsm_sim.rig_interface.RigModel.

    RigModel API: set_actuator_targets(q_a (3,) m), set_load_unit_targets(target (2,), 'position'
    [m] | 'force' [N]), set_external_torque(t (2,) Nm applied on the end-effector), set_drives_enabled((5,)
    bool), step(dt s); properties time, actuator_positions, actuator_velocities, leg_forces, pose,
    load_unit_positions, load_unit_forces. Extras: pose_rates, spring_deflections, leg_lengths,
    chamber_pressures, drive_forces, load_unit_mode, drives_enabled, mass_matrix(pose),
    mechanical_energy(), equilibrium_residual(), stability_number().

    Inputs and outputs are SI (m, m/s, N, rad, Nm); pose = [beta, gamma] (see module docstring).
    At construction every drive is disabled with its brake holding (power-up state); the load
    unit is in force mode with zero force targets, so once enabled it is transparent.

    Args:
        params: VSMParams (vsm_control.model.params.load_params()) - geometry and spring law.
        sim: SimParams (load_sim_params()) - inertia, damping, servos, chambers, integrator.
        initial_actuator_positions: q_a at t = 0 [m]; the rig starts in the quasi-static
            equilibrium of these (model.quasistatic.solve_forward). Default: the home pose with
            springs at their zero-force deflection.
        external_torque: initial external torque on the end-effector [Nm] (part of the initial
            equilibrium; see set_external_torque for the sign).
        imperfections: vsm_sim.truth.Imperfections of a truth file; the rig model uses its
            seal_friction (default: none, the ideal rig).
    """

    def __init__(self, params=None, sim: SimParams | None = None,
                 initial_actuator_positions: Sequence[float] | None = None,
                 external_torque: Sequence[float] | None = None,
                 imperfections: Imperfections | None = None):
        self.params = params if params is not None else model_params.load_params()
        self.sim = sim if sim is not None else load_sim_params()
        self.imperfections = imperfections if imperfections is not None else Imperfections()
        p = self.params
        self._intrinsic = self._is_intrinsic(p.convention)
        lu = p.load_unit
        self._springs = leg_springs(p)
        self._laws = [s.law for s in self._springs]   # the model's scalar eq. 3.16 (SpringLaw), per leg
        self._areas = [float(s.area) for s in self._springs]
        self._d0s = [float(s.d0) for s in self._springs]
        self._seal = [float(f) for f in self.imperfections.seal_friction]       # [N] per leg
        self._inv_v_seal = 1.0 / self.sim.seal_friction_velocity                 # [s/m]
        # what the derivative kernel needs of each leg, in one tuple (one lookup per leg)
        self._leg_constants = tuple(zip(range(N_LEGS), self._laws, self._d0s, self._seal))
        self._thermal = self.sim.chamber_model == "thermal"
        if lu is None:
            raise ValueError("DynamicRig needs the load-unit parameters (rig.yaml section load_unit)")
        self._lu = lu
        self._q_a_limits = (np.asarray(p.limits.actuator_min, dtype=float),
                            np.asarray(p.limits.actuator_max, dtype=float))
        self._lu_limits = (np.asarray(lu.limits.actuator_min, dtype=float),
                           np.asarray(lu.limits.actuator_max, dtype=float))
        self._k_stop = self.sim.end_stop_stiffness

        self._init_inertia()
        self._init_gains()

        # inputs (mutable lists, read by the derivative kernel)
        self._vented = False
        self._detached = False
        self._pinned = False
        self._enabled = [False] * N_DRIVES
        self._lu_mode = "force"
        self._tau_ext = [0.0, 0.0]
        self._time = 0.0
        self._h_max = self.sim.cycle_time / self.sim.substeps
        self._inv_tau_th = 1.0 / self.sim.thermal_time_constant

        if external_torque is not None:
            self._tau_ext = list(self._checked_vector(external_torque, 2, "external_torque"))
        if initial_actuator_positions is None:
            pose0 = (0.0, 0.0)
            q_f0 = [float(model_spring.spring_deflection(spring, 0.0)) for spring in self._springs]
            lengths = self._geometry(0.0, 0.0)[0]
            q_a0 = [length - q for length, q in zip(lengths, q_f0)]
            if any(self._tau_ext):
                pose0 = self._solve_pose(q_a0)
        else:
            q_a0 = list(self._checked_vector(initial_actuator_positions, 3, "initial_actuator_positions"))
            pose0 = self._solve_pose(q_a0)
        lengths, _, lu_len, _ = self._geometry(pose0[0], pose0[1])
        y = [0.0] * (_N_BASE + (2 * N_LEGS if self._thermal else 0))
        y[_IX], y[_IX + 1] = pose0
        y[_IQA:_IQA + 3] = q_a0
        y[_IP:_IP + 2] = lu_len
        if self._thermal:
            for i, law in enumerate(self._laws):
                q_f = lengths[i] - q_a0[i]
                # chambers start in the adiabatic state of the initial deflection
                y[_ITH + 2 * i] = (law.d_a / (law.d_a + q_f)) ** (law.kappa - 1.0)
                y[_ITH + 2 * i + 1] = (law.d_b / (law.d_b - q_f)) ** (law.kappa - 1.0)
        self._y = y
        self._q_a_target = list(q_a0)
        self._lu_pos_target = list(lu_len)
        self._lu_force_target = [0.0, 0.0]
        self._check_state(y)
        self._out = self._outputs(y)

    # ---------------------------------------------------------------- construction helpers
    def _geometry(self, beta: float, gamma: float):
        """(VSM lengths, VSM J rows, load-unit lengths, load-unit J rows) from the model (eq. 3.4, 3.12)."""
        lengths, jac, _ = leg_geometry_scalar(self.params, beta, gamma, False)
        lu_len, lu_jac, _ = leg_geometry_scalar(self._lu, beta, gamma, False)
        return lengths, jac, lu_len, lu_jac

    @staticmethod
    def _is_intrinsic(convention) -> bool:
        c = str(getattr(convention, "value", convention)).lower()
        if c not in ("intrinsic", "extrinsic"):
            raise ValueError(f"rotation convention must be 'intrinsic' or 'extrinsic', got {convention!r}")
        return c == "intrinsic"

    def _init_inertia(self) -> None:
        """Gimbal inertia (see module docstring) plus the leg masses as m J0^T J0 at home."""
        ring = self.sim.ring_inertia
        plate = self.sim.plate_inertia
        if self._intrinsic:
            # outer: roll body (plate) about x; inner: pitch body (ring), omega = [cb g', b', sb g']
            self._var_k, self._var_j = 1, 0             # M[1][1] varies with x[0] (beta)
            self._m_const = [ring[1], plate[0]]          # constant part of diag
            self._m_cos, self._m_sin = ring[0], ring[2]  # M_kk += I_cos cos^2 x_j + I_sin sin^2 x_j
        else:
            # outer: pitch body (ring) about y; inner: roll body (plate), omega = [g', cg b', -sg b']
            self._var_k, self._var_j = 0, 1
            self._m_const = [ring[1], plate[0]]
            self._m_cos, self._m_sin = plate[1], plate[2]
        _, jac, _, lu_jac = self._geometry(0.0, 0.0)
        jb = [a for a, _ in jac]
        jg = [b for _, b in jac]
        lb = [a for a, _ in lu_jac]
        lg = [b for _, b in lu_jac]
        mp = self.sim.piston_moving_mass
        ml = self.sim.load_unit_leg_moving_mass
        self._dm = [
            mp * sum(a * a for a in jb) + ml * sum(a * a for a in lb),
            mp * sum(a * b for a, b in zip(jb, jg)) + ml * sum(a * b for a, b in zip(lb, lg)),
            mp * sum(a * a for a in jg) + ml * sum(a * a for a in lg),
        ]
        m0 = self.mass_matrix(np.zeros(2))
        minv = np.linalg.inv(m0)
        # load-unit leg damping from its damping ratio on the reflected end-effector mass
        k = self.sim.load_unit_leg_stiffness
        self._lu_damping = []
        for j in range(N_LU):
            jrow = np.array([lb[j], lg[j]])
            m_eff = 1.0 / float(jrow @ minv @ jrow)
            self._lu_damping.append(2.0 * self.sim.load_unit_leg_damping_ratio * math.sqrt(k * m_eff))

    def _init_gains(self) -> None:
        self._wp, self._wv = self.sim.vsm_drive.loop_gains()
        self._lu_wp, self._lu_wv = self.sim.load_unit_drive.loop_gains()
        self._lu_wf = 2.0 * math.pi * self.sim.load_unit_force_bandwidth_hz

    def _solve_pose(self, q_a) -> tuple[float, float]:
        lo, hi = self._q_a_limits
        q = np.asarray(q_a, dtype=float)
        if np.any(q < lo - LIMIT_SLACK) or np.any(q > hi + LIMIT_SLACK):
            raise ValueError(f"initial actuator positions {q} outside the actuator limits [{lo}, {hi}] m")
        # the model's external_torque is the load the legs carry: f = -t_ext
        sol = quasistatic.solve_forward(self.params, q, -np.asarray(self._tau_ext, dtype=float))
        # an equilibrium beyond a force/pressure/work-range limit is still a valid start state
        if sol.status not in ("ok", "limits_exceeded"):
            raise ValueError(f"no quasi-static equilibrium for initial actuator positions {q}: {sol.reason}")
        return float(sol.pose[0]), float(sol.pose[1])

    # ---------------------------------------------------------------- input checks
    @staticmethod
    def _checked_vector(value, n: int, what: str) -> np.ndarray:
        arr = np.asarray(value, dtype=float)
        if arr.shape != (n,):
            raise ValueError(f"{what}: expected shape ({n},), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{what}: not finite: {arr}")
        return arr

    # ---------------------------------------------------------------- RigModel inputs
    def set_actuator_targets(self, q_a_target) -> None:
        """Position setpoints of the 3 VSM spindle drives [m]; ValueError (target unchanged)
        on wrong shape, NaN/inf or outside the actuator limits of the rig parameters."""
        q = self._checked_vector(q_a_target, 3, "actuator targets")
        lo, hi = self._q_a_limits
        if np.any(q < lo - LIMIT_SLACK) or np.any(q > hi + LIMIT_SLACK):
            raise ValueError(f"actuator targets {q} outside the actuator limits [{lo}, {hi}] m")
        self._q_a_target = [float(v) for v in q]

    def set_load_unit_targets(self, target, mode: str) -> None:
        """Load-unit setpoints: mode 'position' -> carriage/leg lengths [m], 'force' -> leg
        forces [N] (positive = pushes). ValueError (nothing changed) on bad mode or values."""
        if mode not in ("position", "force"):
            raise ValueError(f"load-unit mode must be 'position' or 'force', got {mode!r}")
        t = self._checked_vector(target, 2, "load-unit targets")
        if mode == "force":
            f_max = self.sim.load_unit_drive.force_limit
            if np.any(np.abs(t) > f_max):
                raise ValueError(f"load-unit force targets {t} exceed the force limit {f_max} N")
        else:
            lo, hi = self._lu_limits
            if np.any(t < lo - LIMIT_SLACK) or np.any(t > hi + LIMIT_SLACK):
                raise ValueError(f"load-unit position targets {t} outside the limits [{lo}, {hi}] m")
        if mode != self._lu_mode:
            self._switch_load_unit_mode(mode)
        if mode == "force":
            self._lu_force_target = [float(v) for v in t]
        else:
            self._lu_pos_target = [float(v) for v in t]

    def _switch_load_unit_mode(self, mode: str) -> None:
        """Bumpless switch: the carriage takes the position that carries the present leg force."""
        y = self._y
        f = self._out["lu_forces"]
        lengths = self._out["lu_lengths"]
        rates = self._out["lu_rates"]
        k = self.sim.load_unit_leg_stiffness
        for j in range(N_LU):
            if mode == "position":
                if self._enabled[N_LEGS + j]:
                    y[_IP + j] = lengths[j] + f[j] / k
                    y[_IVP + j] = rates[j]
            else:
                y[_IFF + j] = f[j]
        self._lu_mode = mode
        self._out = self._outputs(y)

    def set_external_torque(self, torque) -> None:
        """External torque t = [t_beta, t_gamma] [Nm] applied ON the end-effector about the pitch and
        roll joint axes (generalised force conjugate to the pose; as vsm_sim.quasistatic_rig): at
        rest J^T tau + J_lu^T tau_lu + t = 0, a small t deflects the pose by +K^-1 t. The model's
        quasistatic.solve_forward(external_torque=f) takes the load the legs carry, f = -t."""
        self._tau_ext = [float(v) for v in self._checked_vector(torque, 2, "external torque")]
        self._out = self._outputs(self._y)

    def set_fixtures(self, vent_springs: bool, detach_load_unit: bool, pin_ankle: bool) -> None:
        """The workshop fixtures of commissioning (module docstring); each applies until set False."""
        y = self._y
        if self._detached and not detach_load_unit:
            # pinned again where the legs stand: carriages (braked or held) at zero leg force
            lu_len = self._geometry(y[_IX], y[_IX + 1])[2]
            for j in range(N_LU):
                y[_IP + j] = lu_len[j]
                y[_IVP + j] = 0.0
                y[_IFF + j] = 0.0
        if pin_ankle:
            y[_IX] = y[_IX + 1] = y[_IV] = y[_IV + 1] = 0.0
        self._vented, self._detached, self._pinned = bool(vent_springs), bool(detach_load_unit), bool(pin_ankle)
        self._out = self._outputs(y)

    @property
    def fixtures(self) -> dict[str, bool]:
        return {"vent_springs": self._vented, "detach_load_unit": self._detached, "pin_ankle": self._pinned}

    def set_drives_enabled(self, enabled) -> None:
        """Per drive (3 VSM + 2 load unit): True = follows its target; False = brake holds."""
        arr = np.asarray(enabled)
        if arr.shape != (N_DRIVES,):
            raise ValueError(f"drives enabled: expected shape ({N_DRIVES},), got {arr.shape}")
        new = [bool(v) for v in arr]
        y = self._y
        k = self.sim.load_unit_leg_stiffness
        for i in range(N_DRIVES):
            if new[i] == self._enabled[i]:
                continue
            if i < N_LEGS:
                y[_IVA + i] = 0.0          # enabling or braking both start from rest of the nut
            else:
                j = i - N_LEGS
                if not new[i] and self._lu_mode == "force":
                    # brake the carriage where it carries the present force
                    y[_IP + j] = self._out["lu_lengths"][j] + self._out["lu_forces"][j] / k
                    y[_IVP + j] = 0.0
                elif not new[i]:
                    y[_IVP + j] = 0.0
                elif new[i] and self._lu_mode == "force":
                    y[_IFF + j] = self._out["lu_forces"][j]
        self._enabled = new
        self._out = self._outputs(y)

    # ---------------------------------------------------------------- dynamics
    def mass_matrix(self, pose) -> np.ndarray:
        """Generalised inertia M(x) [kg m^2] of the end-effector in pose coordinates."""
        m = self._m_entries(float(pose[self._var_j]))
        return np.array([[m[0], m[1]], [m[1], m[2]]])

    def _m_entries(self, xj: float):
        c = math.cos(xj)
        s = math.sin(xj)
        diag = [self._m_const[0], self._m_const[1]]
        diag[self._var_k] += self._m_cos * c * c + self._m_sin * s * s
        return diag[0] + self._dm[0], self._dm[1], diag[1] + self._dm[2]

    def _deriv(self, y):
        """dy/dt and the forces of state y (plain floats)."""
        bd = y[2]
        gd = y[3]
        lengths, jac, _ = leg_geometry_scalar(self.params, y[0], y[1], False)
        lu_len, lu_jac, _ = leg_geometry_scalar(self._lu, y[0], y[1], False)
        dy = [0.0] * len(y)
        dy[0] = bd
        dy[1] = gd
        qb = self._tau_ext[0] - self.sim.joint_damping[0] * bd
        qg = self._tau_ext[1] - self.sim.joint_damping[1] * gd
        enabled = self._enabled
        k_stop = self._k_stop
        # --- VSM legs: spring + spindle drive
        drv = self.sim.vsm_drive
        wp, wv = self._wp, self._wv
        vmax, fmax, mass, fric = drv.velocity_limit, drv.force_limit, drv.moving_mass, drv.viscous_friction
        leg_forces = [0.0, 0.0, 0.0]
        drive_forces = [0.0] * N_DRIVES     # force on the nut/carriage by the motor or the brake
        for i, law, d0, f_seal in self._leg_constants:
            qa = y[_IQA + i]
            va = y[_IVA + i]
            jb, jg = jac[i]
            q_f = lengths[i] - qa
            if not -law.d_a < q_f < law.d_b:
                raise SimulationDiverged(f"spring {i}: deflection {q_f:.6g} m left the chamber range")
            if self._thermal:
                # closed chambers, ideal gas: p = p0 (d/l) (T/T_wall), l = chamber length
                la = law.d_a + q_f
                lb_ = law.d_b - q_f
                tha = y[_ITH + 2 * i]
                thb = y[_ITH + 2 * i + 1]
                force = self._areas[i] * (law.p0_a * law.d_a / la * tha - law.p0_b * law.d_b / lb_ * thb)
                qfd = jb * bd + jg * gd - va
                km1 = law.kappa - 1.0
                inv_tau = self._inv_tau_th
                dy[_ITH + 2 * i] = -km1 * tha * qfd / la + (1.0 - tha) * inv_tau
                dy[_ITH + 2 * i + 1] = km1 * thb * qfd / lb_ + (1.0 - thb) * inv_tau
            else:
                force = law.force(q_f)
            if self._vented:
                force = 0.0         # chambers open to ambient (fixture)
            if q_f > d0:            # piston on its end stop (reachable only with dead volume)
                force -= k_stop * (q_f - d0)
            elif q_f < -d0:
                force -= k_stop * (q_f + d0)
            if f_seal:
                # seal friction opposes the piston's relative velocity dq_f/dt (smooth Coulomb)
                force -= f_seal * math.tanh((jb * bd + jg * gd - va) * self._inv_v_seal)
            leg_forces[i] = force
            qb += jb * force
            qg += jg * force
            if enabled[i]:
                v_cmd = wp * (self._q_a_target[i] - qa)
                v_cmd = vmax if v_cmd > vmax else (-vmax if v_cmd < -vmax else v_cmd)
                f_drive = mass * wv * (v_cmd - va) + force + fric * va
                f_drive = fmax if f_drive > fmax else (-fmax if f_drive < -fmax else f_drive)
                dy[_IQA + i] = va
                dy[_IVA + i] = (f_drive - force - fric * va) / mass
                drive_forces[i] = f_drive
            else:
                drive_forces[i] = force      # brake reacts the spring
            # disabled: brake holds, derivatives stay 0
        # --- load unit
        lud = self.sim.load_unit_drive
        k_leg = self.sim.load_unit_leg_stiffness
        lu_forces = [0.0, 0.0]
        lu_rates = [0.0, 0.0]
        force_mode = self._lu_mode == "force"
        for j in range(N_LU):
            lb, lg = lu_jac[j]
            ld = lb * bd + lg * gd
            lu_rates[j] = ld
            en = enabled[N_LEGS + j]
            if force_mode and en:
                vmax_l = lud.velocity_limit
                over = ld - vmax_l if ld > vmax_l else (ld + vmax_l if ld < -vmax_l else 0.0)
                f = y[_IFF + j] - self.sim.load_unit_speed_limiter_gain * over
                fl = lud.force_limit
                f = fl if f > fl else (-fl if f < -fl else f)
                if self._detached:
                    f = 0.0
                dy[_IFF + j] = self._lu_wf * (self._lu_force_target[j] - y[_IFF + j])
            else:
                p = y[_IP + j]
                vp = y[_IVP + j] if en else 0.0
                # detached (fixture): the leg is unpinned from the end-effector and carries nothing
                f = 0.0 if self._detached else k_leg * (p - lu_len[j]) + self._lu_damping[j] * (vp - ld)
                if en:
                    v_cmd = self._lu_wp * (self._lu_pos_target[j] - p)
                    vl = lud.velocity_limit
                    v_cmd = vl if v_cmd > vl else (-vl if v_cmd < -vl else v_cmd)
                    fr = lud.viscous_friction * vp
                    f_drive = lud.moving_mass * self._lu_wv * (v_cmd - vp) + f + fr
                    fl = lud.force_limit
                    f_drive = fl if f_drive > fl else (-fl if f_drive < -fl else f_drive)
                    dy[_IP + j] = vp
                    dy[_IVP + j] = (f_drive - f - fr) / lud.moving_mass
                    drive_forces[N_LEGS + j] = f_drive
                else:
                    drive_forces[N_LEGS + j] = f
            lu_forces[j] = f
            qb += lb * f
            qg += lg * f
        # --- Lagrange: M x'' = Q + velocity-product terms of M_kk(x_j)
        k_idx, j_idx = self._var_k, self._var_j
        xj = y[j_idx]
        c = math.cos(xj)
        s = math.sin(xj)
        dm_kk = 2.0 * s * c * (self._m_sin - self._m_cos)      # dM_kk/dx_j
        vk = y[2 + k_idx]
        vj = y[2 + j_idx]
        q = [qb, qg]
        q[k_idx] -= dm_kk * vj * vk
        q[j_idx] += 0.5 * dm_kk * vk * vk
        m00, m01, m11 = self._m_entries(xj)
        det = m00 * m11 - m01 * m01
        if self._pinned:            # the ankle pinned at zero (fixture): the pin takes every torque
            dy[0] = dy[1] = 0.0
        else:
            dy[2] = (m11 * q[0] - m01 * q[1]) / det
            dy[3] = (m00 * q[1] - m01 * q[0]) / det
        return dy, lengths, leg_forces, lu_len, lu_forces, lu_rates, drive_forces

    def _rk4(self, y, h):
        f = self._deriv
        k1 = f(y)[0]
        y2 = [a + 0.5 * h * b for a, b in zip(y, k1)]
        k2 = f(y2)[0]
        y3 = [a + 0.5 * h * b for a, b in zip(y, k2)]
        k3 = f(y3)[0]
        y4 = [a + h * b for a, b in zip(y, k3)]
        k4 = f(y4)[0]
        h6 = h / 6.0
        return [a + h6 * (b1 + 2.0 * (b2 + b3) + b4) for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4)]

    def _check_state(self, y) -> None:
        if not all(math.isfinite(v) for v in y):
            raise SimulationDiverged("state became non-finite")
        lengths = self._geometry(y[0], y[1])[0]
        for i in range(N_LEGS):
            va, vb = _chamber_volumes(self._laws[i], self._areas[i], lengths[i] - y[_IQA + i])
            if va <= 0.0 or vb <= 0.0:
                q_f = lengths[i] - y[_IQA + i]
                raise SimulationDiverged(f"spring {i}: a chamber volume reached zero (q_f = {q_f:.6g} m)")
        if self._thermal and not all(v > 0.0 for v in y[_ITH:]):
            raise SimulationDiverged("chamber temperature left the positive range")

    @property
    def target_interpolation_step(self) -> float:
        """[s] the step at which vsm_sim.devices.sim_rig hands a SYNC period's targets over
        (sim.yaml integrator.cycle_time): a CSP drive interpolates between the targets it receives."""
        return self.sim.cycle_time

    def step(self, dt: float) -> None:
        """Advance by dt [s] with RK4 sub-steps of at most cycle_time/substeps."""
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be a finite positive number of seconds, got {dt}")
        n = max(1, math.ceil(dt / self._h_max - 1e-9))
        h = dt / n
        y = self._y
        try:
            for _ in range(n):
                y = self._rk4(y, h)
        except (OverflowError, ZeroDivisionError) as exc:
            raise SimulationDiverged(f"integration overflowed ({exc})") from exc
        self._check_state(y)
        self._y = y
        self._time += dt
        self._out = self._outputs(y)

    def _outputs(self, y) -> dict:
        _, lengths, leg_forces, lu_len, lu_forces, lu_rates, drive_forces = self._deriv(y)
        return {"lengths": lengths, "leg_forces": leg_forces, "lu_lengths": lu_len,
                "lu_forces": lu_forces, "lu_rates": lu_rates, "drive_forces": drive_forces}

    # ---------------------------------------------------------------- RigModel outputs
    @property
    def time(self) -> float:
        return self._time

    @property
    def actuator_positions(self) -> np.ndarray:
        return np.array(self._y[_IQA:_IQA + 3])

    @property
    def actuator_velocities(self) -> np.ndarray:
        return np.array(self._y[_IVA:_IVA + 3])

    @property
    def leg_forces(self) -> np.ndarray:
        return np.array(self._out["leg_forces"])

    @property
    def pose(self) -> np.ndarray:
        return np.array(self._y[_IX:_IX + 2])

    @property
    def load_unit_positions(self) -> np.ndarray:
        """Carriage positions [m] (in force mode: where the carriage carries the leg force)."""
        if self._lu_mode == "force":
            k = self.sim.load_unit_leg_stiffness
            return np.array([
                self._y[_IP + j] if not self._enabled[N_LEGS + j]
                else self._out["lu_lengths"][j] + self._out["lu_forces"][j] / k
                for j in range(N_LU)])
        return np.array(self._y[_IP:_IP + 2])

    @property
    def load_unit_forces(self) -> np.ndarray:
        return np.array(self._out["lu_forces"])

    # ---------------------------------------------------------------- extra diagnostics
    @property
    def pose_rates(self) -> np.ndarray:
        """[beta', gamma'] [rad/s]."""
        return np.array(self._y[_IV:_IV + 2])

    @property
    def spring_deflections(self) -> np.ndarray:
        """q_f = L(x) - q_a [m] (eq. 3.4)."""
        return np.array([self._out["lengths"][i] - self._y[_IQA + i] for i in range(N_LEGS)])

    @property
    def leg_lengths(self) -> np.ndarray:
        return np.array(self._out["lengths"])

    @property
    def chamber_pressures(self) -> np.ndarray:
        """(3, 2) absolute pressures [Pa] of chambers (a, b) of each spring."""
        out = np.zeros((N_LEGS, 2))
        for i, q_f in enumerate(self.spring_deflections):
            law = self._laws[i]
            q_f = float(q_f)
            if self._thermal:
                out[i] = (law.p0_a * law.d_a / (law.d_a + q_f) * self._y[_ITH + 2 * i],
                          law.p0_b * law.d_b / (law.d_b - q_f) * self._y[_ITH + 2 * i + 1])
            else:
                out[i] = law.pressures(q_f)
        return out

    @property
    def drive_forces(self) -> np.ndarray:
        """(5,) force of each motor (or holding brake) on its nut/carriage [N], +q direction;
        in load-unit force mode the delivered leg force."""
        return np.array(self._out["drive_forces"])

    def stability_number(self, h: float | None = None) -> float:
        """max |lambda| h of the dynamics linearised (central differences) at the present state,
        for step h (default: the integrator's sub-step). RK4 is stable for values below ~2.78."""
        h = self._h_max if h is None else float(h)
        y0 = list(self._y)
        n = len(y0)
        jac = np.zeros((n, n))
        for c in range(n):
            eps = 1e-7 * max(1.0, abs(y0[c]))
            yp = list(y0)
            ym = list(y0)
            yp[c] += eps
            ym[c] -= eps
            jac[:, c] = (np.array(self._deriv(yp)[0]) - np.array(self._deriv(ym)[0])) / (2.0 * eps)
        return float(np.max(np.abs(np.linalg.eigvals(jac)))) * h

    @property
    def load_unit_mode(self) -> str:
        return self._lu_mode

    @property
    def drives_enabled(self) -> np.ndarray:
        return np.array(self._enabled)

    def mechanical_energy(self) -> float:
        """Kinetic energy of the end-effector (+ leg masses) plus the potential energy of the
        adiabatic springs sum(pV)/(kappa-1) and of braked/position-mode load-unit legs [J].
        (Drive carriages are excluded: their servos do work.)"""
        if self._thermal:
            raise ValueError("mechanical_energy is defined for the adiabatic chamber model only")
        m = self.mass_matrix(self.pose)
        v = self.pose_rates
        e = 0.5 * float(v @ m @ v)
        for i, q in enumerate(self.spring_deflections):
            q = float(q)
            e += self._laws[i].energy(q)
            over = abs(q) - self._d0s[i]
            if over > 0.0:
                e += 0.5 * self._k_stop * over * over
        k = self.sim.load_unit_leg_stiffness
        for j in range(N_LU):
            if self._lu_mode == "position" or not self._enabled[N_LEGS + j]:
                e += 0.5 * k * (self._y[_IP + j] - self._out["lu_lengths"][j]) ** 2
        return e

    def equilibrium_residual(self) -> np.ndarray:
        """J^T F_legs + J_lu^T F_lu + t_ext [Nm]: zero at rest (eq. 3.12)."""
        _, jac, _, lu_jac = self._geometry(self._y[0], self._y[1])
        f = np.array(self._out["leg_forces"])
        fl = np.array(self._out["lu_forces"])
        return np.array(jac).T @ f + np.array(lu_jac).T @ fl + np.asarray(self._tau_ext)
