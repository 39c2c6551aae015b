# What the gait asks of the single pump and valve. Only the valve controller acts on it.

uint8 HOLD=0      # pump off, valve closed: the chamber keeps its air
uint8 INFLATE=1   # pump on at the controller's inflate duty, valve closed
uint8 DEFLATE=2   # pump off, valve open to atmosphere

std_msgs/Header header
uint8 action
float64 target_pressure   # Pa gauge, INFLATE only: the pump stops once the pressure read next to
                          # the plant reaches it, and stays off until the next INFLATE (0: none)
