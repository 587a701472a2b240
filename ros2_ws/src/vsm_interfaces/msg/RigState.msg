# Rig telemetry published by the driver.
# Pose frame: {b} relative to {s}, [pitch, roll] from the inductive angle sensors (ring = pitch, plate = roll).

uint8 BUS_UNCONFIGURED = 0
uint8 BUS_OK = 1
uint8 BUS_WARNING = 2               # e.g. missed feedback in recent cycles
uint8 BUS_FAULT = 3                 # heartbeat loss, EMCY, error frames, bus-off: drives quick-stopped

# load_unit_mode: what the control unit does now (LoadCommand.MODE_*; after activate and recover it
# holds the ankle: MODE_OFF, until a LoadCommand says otherwise).
uint8 LOAD_UNIT_HOLD = 0            # its legs hold their positions (and with them the end-effector)
uint8 LOAD_UNIT_TORQUE = 1
uint8 LOAD_UNIT_LEG_POSITION = 2
uint8 LOAD_UNIT_LEG_FORCE = 3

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
uint8 load_unit_mode                # LOAD_UNIT_*
bool[5] homed                       # per drive (3 VSM, 2 load unit): its position is referenced (homed, or an absolute encoder)
string command_authority            # the source that holds the actuators' command authority ('' = none)
uint32 commands_rejected            # commands refused since activate (malformed, stale, beyond a limit, not the authority)
string load_unit_authority          # the source that holds the load unit's command authority ('' = none)
uint32 commands_rejected_authority  # of commands_rejected: from a source that does not hold the authority
string[] soft_limit_clamped         # quantities the driver's soft limits hold now ('vsm_leg_2 force', 'vsm_leg_1 pressure', 'load_leg_1 force', 'pose roll'); empty: none
string soft_limit_reason            # the same with the predicted value and the soft limit
uint32 soft_limit_cycles            # cycles in which a soft limit stopped a motion, since the driver started
