# State of one CiA 402 drive as the driver sees it.

uint8 STATE_UNKNOWN = 0
uint8 STATE_NOT_READY_TO_SWITCH_ON = 1
uint8 STATE_SWITCH_ON_DISABLED = 2
uint8 STATE_READY_TO_SWITCH_ON = 3
uint8 STATE_SWITCHED_ON = 4
uint8 STATE_OPERATION_ENABLED = 5
uint8 STATE_QUICK_STOP_ACTIVE = 6
uint8 STATE_FAULT_REACTION_ACTIVE = 7
uint8 STATE_FAULT = 8

string name                        # e.g. "vsm_leg_1", "load_leg_1"
uint8 node_id                      # CANopen node id
uint8 state                        # STATE_* (CiA 402 state machine)
uint16 statusword                  # raw 0x6041
uint16 last_emcy_code              # last EMCY error code (0 = none)
float64 position                   # measured position [m]
float64 velocity                   # measured velocity [m/s]
float64 target                     # the target sent in the last cycle [m] (or [N] in force mode)
