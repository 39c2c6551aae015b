# The paper's design study in the twin: its 13 unit-cell interior angles (120 to 240 deg,
# Fig. 2(b)) as the rear cellular structure CS2's angle, at its 4 bellows pressures (3, 6, 9
# and 12 kPa, Fig. 7). 13 x 4 = 52 designs. Each angle is a distinct design of
# config/robot.yaml: 'fea reduce' solves it once (the 2x2 structure at that angle, its
# outputs scaled by the paper-calibrated gains) and caches it by its inputs; its CS2 output
# at the 3 mm stop decides whether the rear pad reaches the ground (2 mm gap). The front
# CS1 stays at the paper's 220 deg (vary design.cellular.cs1_angle_deg for the front).
scene: flat
cycles: 5
parameters:
  design.cellular.cs2_angle_deg: {start: 120, stop: 240, num: 13}
  gait.target_pressure_pa: [3000, 6000, 9000, 12000]
