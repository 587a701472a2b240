# What the controller acts on and the inverse quasi-static solution it commands.

uint8 STATUS_OK = 0
uint8 STATUS_IDLE = 1                # no valid setpoint yet
uint8 STATUS_INVALID_SETPOINT = 2    # NaN, outside the work range, malformed
uint8 STATUS_UNREACHABLE = 3         # stiffness target outside the reachable range at this pose (see reachable_*)
uint8 STATUS_LIMIT = 4               # the solution would violate a limit (stroke, force, pressure, spring stroke)
uint8 STATUS_SOLVER_FAILED = 5
uint8 STATUS_NO_RIG_STATE = 6        # hold-pose mode without fresh RigState
uint8 STATUS_RIG_FAULT = 7           # the driver reports a fault; commands are not sent

# Published every control step (status = the state now) and once at once for each rejected
# setpoint (status = why it was rejected). `setpoint` is always the setpoint in force: a rejected
# one never replaces it; its reason stays in last_rejection.

std_msgs/Header header
StiffnessSetpoint setpoint           # the setpoint in force (the last valid one; pose NaN before the first)
uint8 status                         # STATUS_*
string status_text                   # human-readable reason
string last_rejection                # reason of the most recent rejected setpoint ('' = none so far)
uint32 setpoints_rejected            # rejected setpoints since the controller started
float64[2] external_torque           # load the solution balances [f_pitch, f_roll] [Nm] (feed-forward or estimated)
float64[3] actuator_lengths          # q_a [m]
float64[3] spring_deflections        # q_f [m]
float64[3] leg_forces                # tau [N] (sign of eq. 3.17)
float64[4] stiffness_matrix          # K = -df/dx, row-major [k_pp, k_pr, k_rp, k_rr] [Nm/rad]
float64[2] stiffness_eigenvalues     # ascending [Nm/rad]
float64[2] reachable_pitch_stiffness # [min, max] k_pitch reachable at this pose and load [Nm/rad]
float64[2] reachable_roll_stiffness  # [min, max] k_roll reachable at this pose and load [Nm/rad]
float64[2] measured_pose             # [pitch, roll] from the last RigState [rad] (NaN if none)
float64 solve_time                   # [s]
uint32 iterations
float64 residual                     # max equilibrium/kinematic residual of the solution [Nm or m]

# Preload branch of the multi-minimum objectives (weighted_fit, min_energy; vsm_control/controller/branch.py):
# a switch to the other branch is a rate-limited preload ramp, each step an equilibrium within the limits.
int8 preload_branch                  # sign of the preload of the minimum followed (+1 / -1; 0: none yet)
bool branch_transition               # True while the commanded preload ramps toward that minimum
float64 branch_progress              # [0, 1] of the present transition (1: none)
float64 preload_command              # internal preload commanded this step [N] (NaN: none)
float64 preload_goal                 # preload of the minimum followed [N] (NaN: none)
uint32 branch_switches               # branch switches started since the controller started
# Force-based loop (thesis 5; vsm_control/controller/force_loop.py): preload along the kernel
# direction n of the solution and, in hold-pose mode, the pose, integrated from RigState.
bool force_loop_enabled              # parameter force_loop
float64 preload_target               # s* of the solution [N] (NaN with the loop off)
float64 preload_measured             # n . tau_measured [N] (NaN with the loop off)
float64 preload_correction           # c added along n to the solution's leg forces [N]
float64[2] pose_error                # setpoint - measured pose [rad] (NaN with the loop off)
float64[2] pose_correction           # offset added to the solved pose (hold-pose mode) [rad]
bool force_loop_saturated            # a clamp or a limit guard held the loop this step
