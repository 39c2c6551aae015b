# The shadow twin's comparison of the measured chamber pressure with the twin's prediction under
# the same /worm/actuator commands (worm_shadow, worm_sim.shadow). One per /worm/pump_status.

uint8 OK=0      # the levels of diagnostic_msgs/DiagnosticStatus
uint8 WARN=1    # rms_deviation at or above the warn threshold
uint8 ERROR=2   # rms_deviation at or above the error threshold, or the shadow twin unstable

std_msgs/Header header
float64 measured_pressure    # Pa, gauge, from /worm/pump_status
float64 predicted_pressure   # Pa, gauge, the shadow twin's
float64 deviation            # Pa, measured_pressure - predicted_pressure
float64 rms_deviation        # Pa, RMS of deviation over the last window
float64 window               # s, the RMS window
float64 horizon              # s, how long the shadow has predicted open loop (since its first command)
uint8 level                  # OK, WARN or ERROR
