# ROS parameters of the controller node (ros2 run vsm_control controller --ros-args --params-file ...).
# Units SI. Rig geometry, springs and limits come from config/rig.yaml (parameter rig_params).
# Keyed /** so the file applies to the node under any name or namespace (-r __ns:=/rig1).
/**:
  ros__parameters:
    rig_params: ""              # empty: rig.yaml from $VSM_CONFIG_DIR or the installed config
    objective: auto             # auto | pitch_stiffness | roll_stiffness | weighted_fit | min_energy | min_force
    no_target_objective: min_energy
    command_rate: 100.0         # [Hz] control steps (solve + ActuatorCommand)
    max_pose_rate: 0.5          # [rad/s] setpoint ramp: each command is an equilibrium of the ramped pose
    max_actuator_speed: 0.02    # [m/s] command ramp per leg (the driver enforces its own limit as well)
    rig_state_timeout: 0.5      # [s]
    load_filter_gain: 0.2       # hold-pose load estimate, first-order filter per step
    limit_margin: 0.9           # plan within 90 % of the 500 N / 10 bar limits; the driver enforces 100 %
    setpoint_max_age: 0.5       # [s] setpoints stamped longer ago (or this far in the future), or unstamped, are rejected
    # Preload branch of weighted_fit / min_energy (two local minima, s < 0 and s > 0; controller/branch.py):
    branch_preload_rate: 800.0          # [N/s] preload ramp of a switch (about 12 mm/s of actuator travel: below max_actuator_speed)
    branch_switch_rel_advantage: 0.3    # switch only when the other branch is better by 30 % of our objective ...
    branch_switch_abs_advantage: 1.0e-4 # ... and by at least this [objective units] (noise cannot toggle it)
    # Force-based loop (thesis 5; vsm_control/controller/force_loop.py): closes on RigState's leg forces
    # and pose. Preload: dc/dt = k_s (s* - n.tau_meas), rate- and magnitude-limited; pose (hold-pose mode):
    # do/dt = k_x (x_sp - x_meas). Never pushes a leg measured within limit_band of its force bound.
    force_loop: false
    force_loop_preload_gain: 2.0          # k_s [1/s]
    force_loop_preload_rate_limit: 200.0  # [N/s]
    force_loop_preload_max: 600.0         # [N] (the truth rigs need up to ~500 N: soft springs, dead volume)
    force_loop_pose_gain: 1.0             # k_x [1/s]
    force_loop_pose_rate_limit: 0.02      # [rad/s] per axis
    force_loop_pose_max: 0.03             # [rad] per axis
    force_loop_limit_band: 10.0           # [N]
    force_loop_settle_tolerance: 2.0e-4   # [m] integrate only with the drives this close to the command
    # Live stiffness estimate (vsm_control/estimation.py) on vsm/stiffness_estimate.
    stiffness_estimate_rate: 10.0                 # [Hz]
    stiffness_estimate_forgetting: 0.999          # RLS forgetting per RigState sample
    stiffness_estimate_actuator_tolerance: 5.0e-5 # [m] a larger actuator motion starts a new estimate
    stiffness_estimate_min_excitation: 5.0e-4     # [rad] rms pose excursion for a valid estimate
    stiffness_estimate_min_samples: 30            # block means
    stiffness_estimate_average_samples: 10        # RigStates per block mean (angle sensor noise)
    authority_retry_period: 0.5 # [s] a refused or unanswered claim of the actuators' command authority is retried after this
    release_timeout: 1.0        # [s] on shutdown, wait this long for the driver to confirm the release of the authority
