# ROS parameters of the driver on a simulated rig: inside the driver's process (simulate: true, the
# in-process virtual CAN bus), or with overrides on the rig process's bridge
# (vsm_bringup.system.remote_rig_driver_process: simulate false, interface remote, 4 ms cycle).
# Bus layout, scaling and limits: config/can_bus.yaml, config/driver.yaml, config/rig.yaml.
# Keyed /** so the file applies to the node under any name or namespace (-r __ns:=/rig1).
/**:
  ros__parameters:
    interface: virtual
    channel: vsm_sim_rig
    simulate: true            # vsm_sim's simulated CANopen devices on the same bus, in this process
    sim_model: dynamic        # vsm_sim.physics.DynamicRig (quasistatic: the model's forward solve)
    sim_sensor_noise: true    # sensor noise/offset/quantisation of config/sim.yaml
    # The simulated rig shares this machine with the driver, the controller and the demo: on a busy
    # 2-core VM its devices are now and then 100-200 ms late, which would trip the hardware
    # tolerances of config/can_bus.yaml (25 SYNCs, 0.2 s). Simulation only; driver_rig.yaml keeps those.
    feedback_missed_cycles: 100   # SYNCs without a cyclic TPDO before the driver faults (0.4 s at 4 ms)
    heartbeat_timeout: 0.5        # [s] heartbeat consumer time (10 producer periods)
