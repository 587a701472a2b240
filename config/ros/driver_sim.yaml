# ROS parameters of the driver with the simulated rig in its own process (in-process virtual CAN bus).
# Bus layout, scaling and limits: config/can_bus.yaml, config/driver.yaml, config/rig.yaml.
vsm_driver:
  ros__parameters:
    interface: virtual
    channel: vsm_sim_rig
    simulate: true            # vsm_sim's simulated CANopen devices on the same bus, in this process
    sim_model: dynamic        # vsm_sim.physics.DynamicRig (quasistatic: the model's forward solve)
    sim_sensor_noise: true    # sensor noise/offset/quantisation of config/sim.yaml
    rig_state_rate: 100.0     # [Hz]
    diagnostics_rate: 2.0     # [Hz]
