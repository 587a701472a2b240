# Stiffness experiment: `./vsm experiment stiffness --out DIR` (vsm_bringup.experiment, issue #15).
# Read by vsm_bringup.experiment.settings. SI units (rad, N, Nm, m, s).
#
# At every grid point (every pitch with every roll and every preload) the actuators are driven to the
# model's solution for that pose and internal preload at zero load (vsm_control.model.quasistatic,
# objective 'preload') and held there; the control unit (LoadCommand MODE_TORQUE) then applies the
# torque steps of `steps.pattern`, and K is identified from the settled poses by least squares
# (vsm_bringup.experiment.identification). K = -df/dx at fixed actuator lengths.
grid:
  pitch: [-0.20, 0.0, 0.20]    # [rad] within rig.yaml limits.pitch_range
  roll: [-0.08, 0.08]          # [rad] within rig.yaml limits.roll_range
  preload: [0.0, 300.0]        # [N] internal preload s along the kernel direction (model.quasistatic 'preload')

steps:
  # Step size: the thesis applied 0.1 Nm (in a noise-free simulation). On the rig 0.1 Nm deflects a
  # K ~ 800 Nm/rad ankle by 1.3e-4 rad: less than one quantum of the 15-bit angle sensors
  # (1.92e-4 rad, noise 2e-4 rad std). Each step is instead sized to deflect the ankle by
  # `deflection` (~26 quanta) at the model's K of that axis, within [min_torque, max_torque]: a hold's
  # mean of ~120 readings then resolves the pose to ~2e-5 rad (0.3 % of K), and the measured torque
  # (control-unit load cells, 0.5 N noise: ~0.004 Nm per hold mean) to ~0.5 % of a 0.36 Nm step
  # (K ~ 70 Nm/rad, no preload), while the deflection stays small enough (O(dx^2) ~ 1e-4 relative)
  # for K(x) to be linear over it.
  deflection: 0.005            # [rad]
  min_torque: 0.1              # [Nm]
  max_torque: 5.0              # [Nm] (leg forces of the control unit stay far below its 500 N)
  # Holds: multipliers of the pitch and roll torque step [-, -]. Symmetric steps about zero (the
  # secant through +-t equals the tangent K up to O(dx^2)) and one unloaded hold.
  pattern: [[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]]

timing:
  move_speed: 0.01             # [m/s] actuator speed between grid points
  settle_time: 3.0             # [s] after each torque step before averaging: at K ~ 70 Nm/rad the ankle
                               # rings at ~11 Hz with damping ratio ~0.02 (decay time ~0.6 s); the seal
                               # friction's creep (F/v_eps over the spring rate) ~0.2 s
  average_time: 2.0            # [s] readings averaged per hold (RigState at ~83-100 Hz)
  arrival_tolerance: 2.0e-5    # [m] every actuator this close to its target before the steps start
  sdo_response_timeout: 5.0    # [s] the simulated rig's SDO answers on a shared, loaded host (can_bus.yaml: 0.3 s
                               # for real drives); homing at activation fails on a late answer otherwise
  startup_attempts: 8          # fresh rig and driver processes when the driver does not come up (configure or
                               # activate failed: nothing has moved); the last failure is final (exit 1)

report:
  model_tolerance: 0.02        # [-] ideal rig: identified vs model K, relative to the entry's axis stiffness
  truth_tolerance: 0.03        # [-] truth rig: identified vs true K
