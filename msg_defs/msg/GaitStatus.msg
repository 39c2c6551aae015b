# Where the gait manager is in the four-phase crawl (the paper's phases 1 to 4).

uint8 IDLE=0
uint8 INFLATING=1     # phase 1: the rear anchors, the body and the front move forward
uint8 ELONGATED=2     # phase 2: largest elongation
uint8 DEFLATING=3     # phase 3: the front anchors, the rear moves forward
uint8 CONTRACTED=4    # phase 4: back at rest length, one cycle done

std_msgs/Header header
uint8 phase
uint32 cycle          # completed cycles of the current goal
uint32 cycles_goal    # cycles asked for by the current goal (0 when idle)
float64 distance      # m, front displacement since the gait started
float64 target_pressure   # Pa, gauge pressure the inflation phase aims for
