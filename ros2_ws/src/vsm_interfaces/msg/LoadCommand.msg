# What the testbed's control unit (the rigid 2-leg load mechanism under the end-effector) applies.

uint8 MODE_OFF = 0                 # load drives hold their current position (and with them the end-effector)
uint8 MODE_TORQUE = 1              # apply torque `torque` on the end-effector (zero: the ankle moves freely); mapped to the 2 leg forces
uint8 MODE_LEG_POSITION = 2        # drive the 2 load legs to `leg_targets` [m]
uint8 MODE_LEG_FORCE = 3           # apply leg forces `leg_targets` [N] (positive = leg pushes)

# header.stamp = when the command was issued; it must be set: a zero, stale or future stamp is rejected
# (vsm_control.stamps; from the command line `stamp: now`).
# header.frame_id = the sender's client id, the one it claimed the command authority with
# (srv CommandAuthority on vsm/command_authority); a command from a source that does not hold the
# authority is rejected and counted. From the CLI: "{header: {stamp: now, frame_id: cli}, ...}".
std_msgs/Header header
uint8 mode                         # MODE_*
# Torque the control unit applies ON the end-effector [t_pitch, t_roll] [Nm], frame {b} (MODE_TORQUE):
# J_lu^T F_lu = torque. The VSM legs then carry the load f = -torque (StiffnessSetpoint's sense).
float64[2] torque
float64[2] leg_targets             # [m] (MODE_LEG_POSITION) or [N] (MODE_LEG_FORCE)
