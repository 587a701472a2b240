# Rig telemetry published by the driver.
# Pose frame: {b} relative to {s}, [pitch, roll] from the inductive angle sensors (ring = pitch, plate = roll).

uint8 BUS_UNCONFIGURED = 0
uint8 BUS_OK = 1
uint8 BUS_WARNING = 2               # e.g. missed feedback in recent cycles
uint8 BUS_FAULT = 3                 # heartbeat loss, EMCY, error frames, bus-off: drives quick-stopped

std_msgs/Header header
float64[3] actuator_positions       # VSM spindle positions q_a [m]
float64[3] actuator_velocities      # [m/s]
float64[3] leg_forces               # measured VSM leg forces [N] (sign of thesis eq. 3.17: positive = leg pushes)
float64[3] spring_deflections       # q_f estimated from the leg forces by the spring model [m]
float64[3] chamber_pressures_max    # higher of the two chamber pressures per spring, from the spring model [Pa]
float64 pitch                       # measured beta [rad]
float64 roll                        # measured gamma [rad]
float64[2] load_unit_positions      # control-unit leg lengths [m]
float64[2] load_unit_forces         # control-unit leg forces [N]
DriveState[] drives                 # the 3 VSM drives, then the 2 load-unit drives
uint8 bus_state                     # BUS_*
string fault_reason                 # empty unless bus_state == BUS_FAULT
bool enabled                        # drives in OPERATION ENABLED and following commands
bool holding                        # true when the command watchdog holds the last position
uint64 cycle_counter                # SYNC cycles since activate
float64 cycle_complete_fraction     # fraction of recent cycles with complete feedback [0..1]
