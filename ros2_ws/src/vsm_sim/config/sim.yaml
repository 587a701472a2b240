# Simulator parameters of the VSM test rig (thesis section 5) for vsm_sim (read by vsm_sim.sim_config;
# found as config_path("sim.yaml", package="vsm_sim"): $VSM_CONFIG_DIR, share/vsm_sim/config, this folder).
# Geometry and the spring law are NOT here: they live in config/rig.yaml and vsm_control.model (the
# simulated rig's own true values, with its imperfections, in a truth file: vsm_sim.truth).
# This file holds the physics the simulator adds on top: inertia, damping, servo dynamics,
# chamber model, integrator, sensors. SI units throughout (m, kg, s, N, Nm, rad, Pa, Hz).
# Values marked TO_BE_MEASURED are plausible design estimates, not measurements.

end_effector:
  # Gimbal of the end-effector: ring (pitch, beta, about y) and plate (roll, gamma, about x).
  # Principal inertias [Ixx, Iyy, Izz] of each body about the joint centre, in the body frame
  # (aligned with {s} at the home pose) [kg m^2]. Centres of mass on the joint axes (balanced),
  # so gravity exerts no torque. Which body carries which is set by the rotation convention of
  # rig.yaml: intrinsic R = Rx(gamma) Ry(beta) -> the roll body is the outer one (only its Ixx
  # matters), the pitch body the inner one; extrinsic R = Ry(beta) Rx(gamma) -> the reverse.
  ring_inertia: [0.014, 0.012, 0.022]     # TO_BE_MEASURED: steel ring ~2 kg, r ~ 0.11 m
  plate_inertia: [0.010, 0.011, 0.020]    # TO_BE_MEASURED: plate + leg joints ~3 kg, 0.2 m square
  joint_damping: [0.05, 0.05]             # [pitch, roll] viscous joint damping [Nm s/rad], thesis 4.7

vsm_drives:
  # 3 spindle drives (thesis legs 1..3 = index 0..2), cyclic synchronous position mode.
  # Closed-loop model: P position loop -> velocity limit -> P velocity loop -> force limit,
  # the current loop rejecting the spring load (integral action) up to the force limit.
  position_bandwidth_hz: 15.0             # -3 dB frequency of the closed position loop [Hz]
  velocity_loop_ratio: 4.0                # velocity-loop gain / position-loop gain [-]
  velocity_limit: 0.10                    # [m/s] spindle speed limit
  force_limit: 1200.0                     # [N] actuator peak force (thesis 5); the 500 N software limit is the driver's
  moving_mass: 15.0                       # [kg] nut + cylinder body + rotor inertia reflected through the spindle, TO_BE_MEASURED
  viscous_friction: 1000.0                # [N s/m] spindle + gear friction (felt only when force-limited), TO_BE_MEASURED

springs:
  # Pneumatic spring of each VSM leg in series with its drive (thesis 3.4).
  # chamber_model:
  #   adiabatic: eq. 3.15/3.16 (isentropic, closed chambers): chamber pressures are a function of
  #              the piston position only, no extra state; force from vsm_control.model.spring.
  #   thermal:   closed chambers with heat exchange to the wall (temperature T_wall = the filling
  #              temperature), one temperature state per chamber: dT/dt = -(kappa-1) T dV/V/dt
  #              + (T_wall - T)/thermal_time_constant; adiabatic for fast, isothermal for slow motion.
  chamber_model: adiabatic
  thermal_time_constant: 2.0              # [s] only for chamber_model: thermal, TO_BE_MEASURED
  piston_moving_mass: 0.35                # [kg] piston + rod + rod-end joint, moves with the leg length, TO_BE_MEASURED
  # End stops at q_f = +-d0 (rig.yaml spring.d0). Without dead volume the adiabatic force diverges
  # before them; with dead volume they are reached and act as this contact stiffness.
  end_stop_stiffness: 2.0e6               # [N/m] TO_BE_MEASURED
  # Seal friction of a truth file (imperfections.seal_friction F_i) acts as the smooth Coulomb force
  # -F_i tanh(v / v_eps) on the piston's relative velocity v = dq_f/dt. v_eps is the smoothing: the
  # friction's slope F/v_eps is a viscous damper for RK4 (with F = 20 N: 4000 N s/m on the 15 kg nut
  # and ~0.0036 m^2 lever^2 on the ~0.015 kg m^2 end-effector: |lambda h| < ~1.5 at h = 1 ms).
  seal_friction_velocity: 0.005           # [m/s] v_eps; at 20 mm/s tanh = 0.9993 of F

load_unit:
  # The control unit's two rigid legs under the end-effector (thesis 5), each a spindle drive.
  # mode position: leg-length servo like the VSM drives; mode force: leg-force loop.
  position_bandwidth_hz: 10.0             # [Hz] -3 dB of the closed position loop
  velocity_loop_ratio: 4.0                # [-]
  force_bandwidth_hz: 30.0                # [Hz] -3 dB of the closed force loop (first order)
  velocity_limit: 0.10                    # [m/s]
  force_limit: 1200.0                     # [N]
  moving_mass: 15.0                       # [kg] reflected carriage mass, TO_BE_MEASURED
  viscous_friction: 1000.0                # [N s/m] spindle + gear friction, TO_BE_MEASURED
  leg_stiffness: 2.0e6                    # [N/m] axial stiffness of leg + spindle + bearings ("rigid"), TO_BE_MEASURED
  leg_damping_ratio: 0.2                  # [-] structural damping ratio of the leg stiffness mode
  leg_moving_mass: 0.30                   # [kg] leg tube + joint, moves with the leg length, TO_BE_MEASURED
  # force mode: the drive's speed limiter brakes viscously beyond velocity_limit. Explicit RK4 needs
  # c |J_lu|^2 / M * h < ~2 (M ~ 0.015 kg m^2, |J_lu| ~ 0.03 m, h = 1 ms): c <= ~3e4 N s/m.
  speed_limiter_gain: 1.0e4               # [N s/m]

integrator:
  method: rk4                             # classical 4th-order Runge-Kutta, fixed step
  cycle_time: 0.002                       # [s] rig cycle, 500 Hz
  substeps: 2                             # RK4 steps per cycle (h = 1 ms); stability argued in physics.py

fault_injection:
  # Bounds of the rig's fault-injection service (vsm_sim rig --ros, vsm_sim.fault_requests).
  max_error_frames: 1000                  # error frames one InjectFault request may send (the service answers after them)

sensors:
  seed: 20240611                          # RNG seed of all sensor noise
  # noise_std: white Gaussian noise std; offset: constant bias; quantum: resolution (0 = none);
  # range: [min, max] the reading saturates to (null = unlimited).
  leg_force:                              # 3 VSM leg load cells (Burster 8431), [N]
    noise_std: 0.5
    offset: [0.0, 0.0, 0.0]
    quantum: 0.1
    range: [-2000.0, 2000.0]
  load_unit_force:                        # 2 load-unit leg load cells [N]
    noise_std: 0.5
    offset: [0.0, 0.0]
    quantum: 0.1
    range: [-2000.0, 2000.0]
  angle:                                  # 2 inductive absolute angle sensors [beta, gamma], [rad]
    noise_std: 2.0e-4
    offset: [0.0, 0.0]
    quantum: 1.9175e-4                    # 2*pi / 2^15 (15-bit absolute sensor)
    range: [-0.6, 0.6]
  vsm_drive_position:                     # 3 spindle encoders [m]: 4096 counts/rev, 5 mm lead
    noise_std: 0.0
    offset: [0.0, 0.0, 0.0]
    quantum: 1.2207e-6
    range: null
  load_unit_drive_position:               # 2 load-unit encoders [m]
    noise_std: 0.0
    offset: [0.0, 0.0]
    quantum: 1.2207e-6
    range: null
