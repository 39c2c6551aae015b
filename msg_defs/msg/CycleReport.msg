# One completed crawl cycle, published by the gait manager when phase 4 ends.

std_msgs/Header header
uint32 cycle              # 1-based number of the cycle within its goal
float64 elongation        # m, largest elongation reached in the cycle
float64 displacement      # m, front displacement over the cycle
float64 backslip_extension    # m, rear moved backward while inflating and elongated
float64 backslip_contraction  # m, front moved backward while deflating and contracted
float64 peak_pressure     # Pa gauge, highest pressure in the cycle
float64 duration          # s (ROS time), from the start of inflation to the end of phase 4
