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
    authority_retry_period: 0.5 # [s] a refused or unanswered claim of the actuators' command authority is retried after this
    release_timeout: 1.0        # [s] on shutdown, wait this long for the driver to confirm the release of the authority
