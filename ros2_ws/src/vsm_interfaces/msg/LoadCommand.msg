# What the testbed's control unit (the rigid 2-leg load mechanism under the end-effector) applies.

uint8 MODE_OFF = 0                 # load drives hold their current position
uint8 MODE_TORQUE = 1              # apply end-effector torque `torque`; the driver maps it to leg forces
uint8 MODE_LEG_POSITION = 2        # drive the 2 load legs to `leg_targets` [m]
uint8 MODE_LEG_FORCE = 3           # apply leg forces `leg_targets` [N] (positive = leg pushes)

std_msgs/Header header
uint8 mode                         # MODE_*
float64[2] torque                  # [f_pitch, f_roll] on the end-effector [Nm], frame {b} (MODE_TORQUE)
float64[2] leg_targets             # [m] (MODE_LEG_POSITION) or [N] (MODE_LEG_FORCE)
