# Safety limits and timing of the CANopen driver (vsm_control.driver) that are not rig parameters.
# From config/rig.yaml (via vsm_control.model.params) come: the actuator stroke ranges (VSM and
# load unit), the 500 N leg-force limit, the 10 bar chamber pressure limit, the work range.
# SI units: m, m/s, N, N/s, rad, s, Hz.

vsm_drives:
  velocity_limit: 0.05          # [m/s] the setpoint moves toward a commanded target at most this fast
  position_margin: 0.002        # [m] measured position beyond the stroke range by more than this: fault

load_drives:
  velocity_limit: 0.05          # [m/s] leg-length setpoint rate (MODE_LEG_POSITION)
  force_rate_limit: 2000.0      # [N/s] leg-force setpoint rate (MODE_LEG_FORCE / MODE_TORQUE)
  position_margin: 0.002        # [m]

command:
  watchdog_timeout: 0.1         # [s] no fresh ActuatorCommand for this long: hold the setpoint (WARN)
  max_age: 0.5                  # [s] a command whose header stamp is older than this on arrival is rejected

feedback:
  force_margin: 0.0             # [N] added to rig.yaml's max_leg_force before the measured force faults
  pose_margin: 0.05             # [rad] measured pose beyond the work range by more than this: fault
  # Cross-check of the sensors (analytic redundancy): the spring model's force for the measured pose
  # and actuator positions, F(|d_i(x)| - q_a,i), against each measured leg force. A stuck or broken
  # force or angle sensor shows up as a persistent mismatch.
  plausibility_force_tolerance: 30.0   # [N]
  plausibility_cycles: 10              # consecutive cycles beyond tolerance before the fault

enable:
  timeout: 2.0                  # [s] activate/recover: all drives must reach OPERATION ENABLED in this time
  disable_timeout: 1.0          # [s] deactivate: quick stop + disable voltage must finish in this time

ros:
  # [Hz] RigState and joint_states (the one place this rate is set; the driver's rig_state_rate
  # parameter overrides it). 100 Hz matches the controller's command rate, so each control step
  # sees a state at most 10 ms old; published from the cycle-locked thread of driver/publishing.py.
  rig_state_rate: 100.0
  diagnostics_rate: 2.0         # [Hz] /diagnostics
  stale_sensor_age: 0.01        # [s] sensor feedback older than this is reported WARN on /diagnostics
