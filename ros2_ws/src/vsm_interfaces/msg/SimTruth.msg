# The simulated rig's own true state (vsm_sim rig --ros, topic vsm_sim/true_state), for tests only:
# the driver and the controller never read it (they see the rig through its CAN devices).
# The current values at the stamp, and the extremes over every model step since the previous
# message (so a peak between two messages is not missed). Units SI: m, m/s, N, Pa absolute, rad.
std_msgs/Header header
float64 sim_time                    # [s] simulated time of the model
float64[3] actuator_positions       # VSM spindle positions q_a [m]
float64[3] actuator_velocities      # [m/s]
float64[3] leg_forces               # true VSM spring forces [N] (sign of thesis eq. 3.17)
float64[3] chamber_pressures_max    # higher of the two chamber pressures per spring [Pa]
float64[2] pose                     # [beta, gamma] [rad]
float64[2] load_unit_positions      # [m]
float64[2] load_unit_forces         # [N]
# extremes since the previous message
float64[3] peak_abs_leg_forces      # max |F_i| [N]
float64[3] peak_chamber_pressures   # max chamber pressure [Pa]
float64[3] peak_abs_actuator_speeds # max |dq_a/dt| [m/s]
float64[3] actuator_positions_min   # [m]
float64[3] actuator_positions_max   # [m]
float64[2] pose_min                 # [rad]
float64[2] pose_max                 # [rad]
float64[2] peak_abs_load_unit_forces  # [N]
uint32 samples                      # model steps the extremes cover
