# The valve controller's view of the pump: what it commands, what it measures, what is wrong.

uint8 FAULT_NONE=0
uint8 FAULT_OVERPRESSURE=1    # pressure above max_pressure: pump stopped
uint8 FAULT_WATCHDOG=2        # no valve command within command_timeout: vented
uint8 FAULT_ESTOP=4           # emergency stop latched until /worm/reset
uint8 FAULT_LINK=8            # no fresh reading from the backend (lost link or stale twin)
uint8 FAULT_SENSOR=16         # implausible pressure reading
uint8 FAULT_PUMP_ON_TIME=32   # the pump ran longer than its on-time limit
uint8 FAULT_BOARD=64          # the pump-driver board reports a fault of its own (see fault_text)
uint8 FAULT_COMMANDER=128     # a node other than the commander writes /worm/valve_command: vented

std_msgs/Header header
float64 pressure       # Pa, gauge, measured (serial) or simulated (sim)
float32 pump_duty      # 1, duty in [0, 1] currently applied
uint8 valve            # worm_msgs/ActuatorCommand VALVE_*
uint8 action           # worm_msgs/ValveCommand action in force after the safety checks
string backend         # "sim" or "serial"
bool link_ok           # the backend delivers fresh readings
uint8 fault            # FAULT_* bit flags, 0 = none
string fault_text      # human-readable description of the active faults
float64 max_pressure   # Pa, gauge: the controller's over-pressure limit in force
bool active            # lifecycle state active: valve commands are obeyed (else vented, ignored)
float64 target_pressure   # Pa gauge: the INFLATE target in force, 0 if none
bool target_reached       # the pressure reached target_pressure: the pump is off until the next
                          # INFLATE (the action in force reads HOLD)
bool plant_cuts_at_target # the plant itself cuts the pump at the target (the twin, a protocol 2
                          # board); else only the controller does, at its readings
