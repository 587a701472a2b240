# Safety limits and timing of the CANopen driver (vsm_control.driver) that are not rig parameters.
# From config/rig.yaml (via vsm_control.model.params) come: the actuator stroke ranges (VSM and
# load unit), the 500 N leg-force limit, the 10 bar chamber pressure limit, the work range.
# SI units: m, m/s, N, N/s, rad, s, Hz.

vsm_drives:
  velocity_limit: 0.05          # [m/s] the setpoint moves toward a commanded target at most this fast
  position_margin: 0.002        # [m] measured position beyond the stroke range by more than this: fault

load_drives:
  velocity_limit: 0.05          # [m/s] leg-length setpoint rate (MODE_LEG_POSITION)
  # [N/s] leg-force setpoint rate (MODE_LEG_FORCE / MODE_TORQUE). The free ankle is lightly damped:
  # ramped at 2000 N/s to 150/-150 N its legs peaked 35 % above the static equilibrium the soft
  # limits check (200 vs 148 N, vsm_sim DynamicRig), at 250 N/s 4 % (tests/test_free_ankle_overshoot.py).
  force_rate_limit: 250.0
  position_margin: 0.002        # [m]

command:
  watchdog_timeout: 0.1         # [s] no fresh ActuatorCommand for this long: hold the setpoint (WARN)
  max_age: 0.5                  # [s] a command whose header stamp is older than this on arrival is rejected

authority:
  # Command authority (vsm_control.driver.authority, srv vsm/command_authority): a claim lapses when its
  # holder sends nothing for command.watchdog_timeout; a fresh claim has this long to send its first command.
  claim_grace: 10.0             # [s] (a `ros2 topic pub` takes seconds to start on a loaded host)

feedback:
  force_margin: 0.0             # [N] added to rig.yaml's max_leg_force before the measured force faults
  pose_margin: 0.05             # [rad] measured pose beyond the work range by more than this: fault
  # Cross-check of the sensors (analytic redundancy, vsm_control.driver.plausibility): each leg's spring
  # model force for the measured pose and actuator positions, F_i(|d_i(x)| - q_a,i), against its measured
  # (calibrated) leg force. A stuck, disconnected or broken force or angle sensor, or a rig file that does
  # not describe the rig, shows up as a persistent mismatch. Admissible band, in proportion to what
  # calibration leaves: floor + relative * |F_model| + the leg's calibrated seal friction (rig file
  # calibration.seal_friction: the piston's Coulomb friction adds +-F to the gas force).
  plausibility_force_tolerance: 10.0   # [N] floor: noise (0.5 N), quantisation and sampling skew of the readings
  plausibility_relative_tolerance: 0.05  # [-] of |F_model|: residual gain, spring-law and geometry errors
  plausibility_cycles: 10              # consecutive cycles beyond the band before the fault
  # Without fresh feedback the soft limits cannot predict a step (they start from the measurement,
  # and one the rig has left says nothing about the next): after this many consecutive SYNCs with a
  # cyclic TPDO missing the setpoints are held until every TPDO arrives again (the fault comes after
  # can_bus.yaml feedback_missed_cycles). 2: a single late TPDO on a loaded bus does not stop motion.
  hold_missed_cycles: 2

enable:
  timeout: 2.0                  # [s] activate/recover: all drives must reach OPERATION ENABLED in this time
  disable_timeout: 1.0          # [s] deactivate: quick stop + disable voltage must finish in this time

homing:
  # Homing (vsm_control.driver.homing; method, speeds, search distance: config/can_bus.yaml homing).
  max_force: 250.0              # [N] any measured leg force (VSM or control unit) beyond this aborts homing (fault)

tare:
  # The Tare service vsm/tare (vsm_control.driver.tare): raw readings averaged in the tare state.
  samples: 200                  # readings per channel when a request asks for 0
  max_samples: 20000            # a larger request is refused
  max_force_std: 5.0            # [N] a force channel noisier than this: the rig is not at rest, refused
  max_angle_std: 0.002          # [rad]

ros:
  # [Hz] RigState and joint_states (the one place this rate is set; the driver's rig_state_rate
  # parameter overrides it). 100 Hz matches the controller's command rate, so each control step
  # sees a state at most 10 ms old; published from the cycle-locked thread of driver/publishing.py.
  rig_state_rate: 100.0
  diagnostics_rate: 2.0         # [Hz] /diagnostics
  stale_sensor_age: 0.01        # [s] sensor feedback older than this is reported WARN on /diagnostics

soft_limits:
  # Motion that would take a quantity beyond its soft limit further is not made (driver.soft_limits);
  # motion back toward the admissible side always is. The hard faults above stay for what this margin
  # cannot stop (dynamics between cycles, model error). Fractions of the rig.yaml limits, in (0, 1].
  force_fraction: 0.9           # [-] of the 500 N VSM leg-force limit
  pressure_fraction: 0.9        # [-] of the 10 bar (absolute) chamber pressure limit
  load_force_fraction: 0.9      # [-] of the load unit's leg-force limit
  pose_margin: 0.01             # [rad] kept inside the work range (load-unit targets)
  recovery_velocity: 0.0004     # [m/s] setpoint rate for start_time after every enable and while recovering
  start_time: 1.0               # [s] slow start after activate / recover (<= 0.4 mm in the first second)
  slow_fraction: 0.75           # [-] of the force limits: beyond it a step that raises a force is slow
  slow_velocity: 0.001          # [m/s] setpoint rate there (spring ~0.1-0.3 N/um near the limit: a late cycle adds little)
