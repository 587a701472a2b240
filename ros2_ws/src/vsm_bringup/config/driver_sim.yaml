# ROS parameters of the driver on a simulated rig: vsm_sim's rig as its own process behind
# python-can-remote's websocket bridge on loopback (`vsm_sim rig --serve 127.0.0.1:54701`), the
# driver on it with interface remote (sim_rig.launch.py and vsm_bringup.system override the port;
# vsm_bringup's rig_with_driver overrides interface and channel: the in-process virtual bus).
# The cycle: 10 ms on the bridge (vsm_bringup.system.BRIDGE_CYCLE_PERIOD says why).
# Bus layout, scaling and limits: config/can_bus.yaml, config/driver.yaml, config/rig.yaml.
# Keyed /** so the file applies to the node under any name or namespace (-r __ns:=/rig1).
/**:
  ros__parameters:
    interface: remote
    channel: ws://127.0.0.1:54701/
    cycle_period: 0.010           # [s] 100 Hz on the bridge (vsm_bringup.system.BRIDGE_CYCLE_PERIOD) (the rig's own bus: 2 ms, config/can_bus.yaml)
    # The simulated rig shares this machine with the driver, the controller and the demo: on a busy
    # 2-core VM its devices are now and then 100-200 ms late, which would trip the hardware
    # tolerances of config/can_bus.yaml (25 SYNCs, 0.2 s). Simulation only; driver_rig.yaml keeps those.
    feedback_missed_cycles: 100   # SYNCs without a cyclic TPDO before the driver faults (1 s at 10 ms)
    heartbeat_timeout: 0.5        # [s] heartbeat consumer time (10 producer periods)
