# Target positions of the 3 VSM spindle drives, consumed by the driver.
# The driver rate-limits toward these targets and rejects (never clips) invalid commands.

# header.stamp must be set: a zero stamp, one older than the driver's command max_age or that far in
# the future is rejected (vsm_control.stamps; from the command line `stamp: now` stamps each message).
# header.frame_id = the sender's client id, the one it claimed the command authority with
# (srv CommandAuthority on vsm/command_authority); a command from a source that does not hold the
# authority is rejected and counted. From the CLI: "{header: {stamp: now, frame_id: cli}, ...}".
std_msgs/Header header             # stamp = when the command was issued (command watchdog)
float64[3] actuator_lengths        # target actuator coordinate q_a per leg [m] (thesis legs 1..3; leg 3 = front, on x)
float64 velocity_limit             # max actuator speed toward the targets [m/s]; 0 or NaN = the driver's configured limit
