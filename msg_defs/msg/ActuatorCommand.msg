# What the valve controller commanded the pump and valve to do (the plant's input).

uint8 VALVE_CLOSED=0   # chamber sealed
uint8 VALVE_VENT=1     # chamber open to atmosphere

std_msgs/Header header
float32 pump_duty      # 1, PWM duty of the 370-B pump in [0, 1]
uint8 valve            # VALVE_*
float64 pump_cutoff_pressure  # Pa gauge: the plant stops the pump itself once its own pressure
                              # reaches it, until a command without it (0: none); the INFLATE
                              # target, handed on as a v2 board gets it (docs/protocol.md)
