# CANopen bus of the VSM test rig (thesis section 5, Fig. 5.1-5.3). Source of truth for the driver
# (vsm_control.canbus / vsm_control.driver) and the simulated devices (vsm_sim.devices).
#
# On the bus: 3 VSM spindle drives (one per leg), 2 drives of the testbed's control unit (the rigid
# 2-leg load mechanism under the end-effector), all CiA 402; one CiA 404-style measuring module with
# the 5 leg force sensors (one per leg) and the 2 inductive angle sensors (ring = pitch, plate = roll).
# Leg names follow the thesis (legs 1..3; leg 3 = front leg on the x axis); code indices are 0..2.
#
# Units: SI in the driver (m, N, rad, s). `scaling` gives the SI value of one device count.
# PDO mapping entries are [index, subindex, bits] of the device's object dictionary (EDS in eds/).

bus:
  interface: virtual          # python-can interface: virtual | socketcan | pcan | kvaser | remote
  channel: vsm_rig            # virtual: any name; socketcan: can0/vcan0; remote: ws://127.0.0.1:54701/
  bitrate: 1000000            # [bit/s] classic CAN, 11-bit identifiers
  cycle_period: 0.002         # [s] SYNC period (500 Hz)
  sync_cob_id: 0x080
  # Refuse a configuration whose worst-case cycle (bit stuffing bound, event PDOs and the heartbeat
  # share included) needs more than this fraction of the cycle's bit time.
  max_load_fraction: 0.95

heartbeat:
  producer_period: 0.05       # [s] written to 0x1017 of every device at configure
  consumer_timeout: 0.2       # [s] silence after which the driver declares a node lost (4 periods)
  first_heartbeat_timeout: 2.0  # [s] configure waits this long for each node's first heartbeat

sdo:
  response_timeout: 1.0       # [s] per SDO request (configure, homing, recover; never in the cycle). A drive answers
                              # in ms; 1 s leaves room for the simulated rig behind the loopback bridge on a loaded host

cycle:
  # A device whose cyclic TPDO is missing after this many consecutive SYNCs is lost: fault. Counted in
  # SYNCs sent, so a stall of the driver's own process (no SYNC sent) is not mistaken for a silent device.
  feedback_missed_cycles: 25  # 50 ms at 500 Hz
  # A cycle starting later than this after the previous one means the driver itself stalled; the
  # wall-clock checks (heartbeat age) then wait this long for the receive thread to catch up.
  stall_grace: 0.05           # [s]
  state_change_timeout: 0.5   # [s] CiA 402 transitions driven through the cyclic RPDO must finish in this time
  quick_stop_hold: 0.05       # [s] time in QUICK STOP ACTIVE before the fault reaction disables voltage
  timer_slack_ns: 1000        # PR_SET_TIMERSLACK of the cycle thread (Linux; default 50 us)
  # Real-time settings of the cycle thread (vsm_control.driver.realtime); one the OS refuses (e.g. SCHED_FIFO
  # without CAP_SYS_NICE) is logged with the reason and the thread runs without it.
  sched_fifo_priority: 0      # SCHED_FIFO priority 1..99 of the cycle thread; 0 = leave the default policy
  cpu_affinity: []            # CPUs the cycle thread is pinned to (e.g. [1]); empty = leave as inherited
  mlockall: false             # lock the driver process's memory (MCL_CURRENT|MCL_FUTURE): no page faults in the cycle; needs memlock limits
  gil_switch_interval: 0.0005 # [s] sys.setswitchinterval while the cycle runs (default 5 ms delays the cycle thread)
  # Waiting for the SYNC deadline (vsm_control.driver.timing): sleep until `margin` before it, then
  # spin (releasing the GIL, except for the last `hold`). The margin follows the measured wake-up
  # lateness (OS wake latency plus the wait for the GIL): the `quantile` over the last `window`
  # wake-ups plus `guard`, at least margin_min; back to margin_min when margin_max would not cover
  # it. Spinning costs CPU (margin / period of one core), so margin_max bounds it.
  wake:
    margin_min: 0.0003        # [s] covers the typical wake-up here (and the fallback when margin_max cannot cover the lateness)
    margin_max: 0.0008        # [s] at most 40 % of a core at 500 Hz spent spinning
    max_spin_share: 0.4       # both margins are capped at this share of the cycle period (a 1 kHz cycle: 0.4 ms)
    quantile: 0.995
    guard: 0.00005            # [s]
    window: 1000              # wake-ups (2 s at 500 Hz)
    update_every: 100         # wake-ups between margin updates
    hold: 0.0001              # [s] the end of the spin, GIL held: no other thread starts work just before the SYNC
    spin_switch_interval: 0.005  # [s] GIL switch interval while spinning: no thread can take the GIL before the SYNC
  gc_freeze: true             # gc.freeze() at cycle start: the long-lived objects (object dictionaries...) leave the GC scans
  complete_window: 500        # cycles over which cycle_complete_fraction is reported
  error_frames_fault: 5       # error frames within error_window that raise a bus fault (bus-off: at once)
  error_window: 1.0           # [s]

homing:
  # CiA 402 homing (mode 6) of the drives with incremental encoders (vsm_control.driver.homing): a drive
  # counts from wherever its spindle stands at power-up, so the driver homes it before it is enabled (at
  # activate, only the drives not yet homed; `vsm/home` re-homes every incremental drive). One drive at a
  # time, everything else braked: a VSM leg with the ankle held by the braked control unit (its spring
  # deflects by exactly the homing travel), then the control-unit legs with the VSM spindles braked.
  # A drive stays homed until it loses power. Each device gives its home switch: `homing: {switch_position}`.
  position_sensing: incremental   # incremental | absolute (absolute encoders: no homing); a device may override it
  method: 19                      # 0x6098: home switch active on the positive side of its edge, no index pulse
  speed_switch: 0.01              # [m/s] 0x6099:1 search for the switch edge
  speed_zero: 0.002               # [m/s] 0x6099:2 back to the edge after passing it
  acceleration: 0.1               # [m/s^2] 0x609A
  # [m] largest travel of one drive's search (true travel: the counter's power-up offset does not move
  # the spindle); beyond it the driver aborts (fault). Covers the distance from where a spindle rests at
  # power-up (near the zero pose) to its switch. With the ankle held it is also the largest spring
  # deflection homing causes: the driver refuses a search distance whose spring force (rig.yaml
  # springs, from zero deflection) exceeds driver.yaml homing.max_force.
  search_distance: 0.008
  timeout: 5.0                    # [s] per drive, enable to homing attained
  on_activate: true               # false: activate refuses to enable un-homed drives (home with vsm/home)

pdo_profiles:
  # Spindle drive of a VSM leg: cyclic synchronous position (CSP, 0x6060 = 8).
  vsm_drive:
    modes_of_operation: 8
    rpdo:
      - {number: 1, cob_base: 0x200, trans_type: 1, map: [[0x6040, 0, 16], [0x607A, 0, 32]]}   # controlword, target position
    tpdo:
      - {number: 1, cob_base: 0x180, trans_type: 1, map: [[0x6041, 0, 16], [0x6064, 0, 32]]}   # statusword, position actual
  # Load-unit drive: CSP (leg position) or CST (leg force, 0x6060 = 10); the mode changes through the
  # event-driven RPDO2 and is confirmed by the event-driven TPDO2 (modes of operation display).
  load_drive:
    modes_of_operation: 8
    rpdo:
      - {number: 1, cob_base: 0x200, trans_type: 1, map: [[0x6040, 0, 16], [0x607A, 0, 32], [0x6071, 0, 16]]}  # cw, target position, target torque
      - {number: 2, cob_base: 0x300, trans_type: 255, event: true, map: [[0x6060, 0, 8]]}                       # modes of operation
    tpdo:
      - {number: 1, cob_base: 0x180, trans_type: 1, map: [[0x6041, 0, 16], [0x6064, 0, 32], [0x6077, 0, 16]]}  # sw, position actual, torque actual
      - {number: 2, cob_base: 0x280, trans_type: 255, event: true, map: [[0x6061, 0, 8]]}                       # modes of operation display
  # Measuring module: analogue input process values (0x7130, INTEGER16) sampled and sent on SYNC.
  measuring_module:
    tpdo:
      - {number: 1, cob_base: 0x180, trans_type: 1, map: [[0x7130, 1, 16], [0x7130, 2, 16], [0x7130, 3, 16], [0x7130, 4, 16]]}
      - {number: 2, cob_base: 0x280, trans_type: 1, map: [[0x7130, 5, 16], [0x7130, 6, 16], [0x7130, 7, 16]]}

devices:
  - name: vsm_leg_1
    role: vsm_drive
    leg: 0
    node_id: 1
    eds: eds/vsm_cia402_drive.eds
    pdo: vsm_drive
    identity: {vendor_id: 0x00000A5E, product_code: 0x00000402}
    scaling: {position: 1.0e-6}           # [m/count] 1 um per increment
    homing: {switch_position: 0.301}   # [m] actuator coordinate of the home switch edge (to be measured on the rig)
  - name: vsm_leg_2
    role: vsm_drive
    leg: 1
    node_id: 2
    eds: eds/vsm_cia402_drive.eds
    pdo: vsm_drive
    identity: {vendor_id: 0x00000A5E, product_code: 0x00000402}
    scaling: {position: 1.0e-6}
    homing: {switch_position: 0.301}
  - name: vsm_leg_3
    role: vsm_drive
    leg: 2
    node_id: 3
    eds: eds/vsm_cia402_drive.eds
    pdo: vsm_drive
    identity: {vendor_id: 0x00000A5E, product_code: 0x00000402}
    scaling: {position: 1.0e-6}
    homing: {switch_position: 0.301}
  - name: load_leg_1
    role: load_drive
    leg: 0
    node_id: 4
    eds: eds/vsm_cia402_drive.eds
    pdo: load_drive
    identity: {vendor_id: 0x00000A5E, product_code: 0x00000402}
    # Torque objects (0x6071/0x6077) of this linear drive are leg force in per mille of the rated force,
    # which the driver writes to 0x6076 (in mN) at configure.
    scaling: {position: 1.0e-6, rated_force: 1200.0}   # [m/count], [N]
    homing: {switch_position: 0.281}   # [m] leg length at the home switch edge (zero-pose length 0.28 m)
  - name: load_leg_2
    role: load_drive
    leg: 1
    node_id: 5
    eds: eds/vsm_cia402_drive.eds
    pdo: load_drive
    identity: {vendor_id: 0x00000A5E, product_code: 0x00000402}
    scaling: {position: 1.0e-6, rated_force: 1200.0}
    homing: {switch_position: 0.281}
  - name: sensor_module
    role: measuring_module
    node_id: 10
    eds: eds/vsm_cia404_measuring_module.eds
    pdo: measuring_module
    identity: {vendor_id: 0x00000A5E, product_code: 0x00000404}
    # One entry per analogue input (0x7130 sub 1..7). `decimal_digits` must match the device's 0x6132
    # (checked at configure): SI value = count * 10^-decimal_digits.
    channels:
      - {subindex: 1, name: leg_force_1, quantity: vsm_leg_force, leg: 0, decimal_digits: 1}       # [N]
      - {subindex: 2, name: leg_force_2, quantity: vsm_leg_force, leg: 1, decimal_digits: 1}
      - {subindex: 3, name: leg_force_3, quantity: vsm_leg_force, leg: 2, decimal_digits: 1}
      - {subindex: 4, name: load_leg_force_1, quantity: load_leg_force, leg: 0, decimal_digits: 1}
      - {subindex: 5, name: load_leg_force_2, quantity: load_leg_force, leg: 1, decimal_digits: 1}
      - {subindex: 6, name: pitch_angle, quantity: pitch, decimal_digits: 4}                        # [rad] ring
      - {subindex: 7, name: roll_angle, quantity: roll, decimal_digits: 4}                          # [rad] plate
