# A pose and stiffness setpoint for the VSM ankle, consumed by the controller.
# Frame: end-effector pose x = [pitch, roll] of frame {b} relative to the base frame {s};
# rotation convention from the rig parameters (thesis default: intrinsic R = Rx(roll) * Ry(pitch)).

uint8 MODE_COMPLIANT = 0   # solve at the setpoint pose under the feed-forward load; external loads deflect the ankle by K^-1
uint8 MODE_HOLD_POSE = 1   # estimate the external load from leg forces (f = J_dagger^T tau) and re-solve to hold the pose

uint8 OBJECTIVE_DEFAULT = 0        # the controller's configured objective
uint8 OBJECTIVE_PITCH_STIFFNESS = 1
uint8 OBJECTIVE_ROLL_STIFFNESS = 2
uint8 OBJECTIVE_WEIGHTED_FIT = 3   # weighted least-squares fit of both targets
uint8 OBJECTIVE_MIN_ENERGY = 4     # minimum stored spring energy
uint8 OBJECTIVE_MIN_FORCE = 5      # minimum actuator (leg) force

# stamp = when the setpoint was issued. The controller rejects a setpoint whose stamp is zero,
# older than its setpoint_max_age parameter (0.5 s) or more than that in the future (clock skew),
# as the driver treats ActuatorCommand and LoadCommand. From the CLI: `ros2 topic pub ... "{header: auto, ...}"`.
std_msgs/Header header
float64 pitch                      # beta [rad], about y of {b}
float64 roll                       # gamma [rad], about x of {b}
float64 pitch_stiffness            # target k_pitch [Nm/rad]; NaN = no preference
float64 roll_stiffness             # target k_roll [Nm/rad]; NaN = no preference
# Expected ankle load f = [f_pitch, f_roll] [Nm], frame {b}, in the thesis's sense (eq. 3.12): the
# torque the VSM legs carry at equilibrium, f = J_dagger^T tau (the environment, e.g. the control
# unit, acts on the end-effector with -f). For a gait: the ankle moment, > 0 plantarflexing.
float64[2] feedforward_torque
uint8 mode                         # MODE_*
uint8 objective                    # OBJECTIVE_*
