# State of the worm, from the digital twin. SI units (REP 103); x is the crawl direction.

uint8 ANCHOR_RELEASED=0   # only the casing touches the ground (low friction)
uint8 ANCHOR_ENGAGED=1    # the cellular structure's pad touches the ground (high friction)

std_msgs/Header header

float64 body_length       # m, front_position - rear_position (160.14 mm at rest)
float64 elongation        # m, body_length minus the rest length
float64 pressure          # Pa, gauge pressure in the bellows chamber
float64 front_position    # m, world x of the front edge of the front extreme
float64 rear_position     # m, world x of the rear edge of the rear extreme
uint8 front_anchor        # ANCHOR_* of the front extreme (CS1)
uint8 rear_anchor         # ANCHOR_* of the rear extreme (CS2)
bool front_slipping       # the front extreme slides over the ground
bool rear_slipping        # the rear extreme slides over the ground

string tier               # fidelity tier of the twin ("L0".."L3")
bool stable               # false once the integration went unstable; see unstable_reason
string unstable_reason
bool pump_cut_at_target   # the twin holds its pump off: its pressure reached the INFLATE target
                          # (ActuatorCommand.pump_cutoff_pressure), until a command without it
bool actuator_timeout     # true while no /worm/actuator came within actuator_timeout (also
                          # before the first): the twin holds its pump off and vents
string[] warnings         # validity ranges the run has left (e.g. a pressure the bellows model
                          # was not validated at); empty when every effect is in range
