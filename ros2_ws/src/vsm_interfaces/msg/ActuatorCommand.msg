# Target positions of the 3 VSM spindle drives, consumed by the driver.
# The driver rate-limits toward these targets and rejects (never clips) invalid commands.

# header.stamp must be set: a zero stamp is rejected as malformed (from the command line:
# ros2 topic pub ... "{header: auto, actuator_lengths: [...]}" stamps each message with the current time).
std_msgs/Header header             # stamp = when the command was issued (command watchdog)
float64[3] actuator_lengths        # target actuator coordinate q_a per leg [m] (thesis legs 1..3; leg 3 = front, on x)
float64 velocity_limit             # max actuator speed toward the targets [m/s]; 0 or NaN = the driver's configured limit
