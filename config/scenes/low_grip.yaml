name: low_grip
description: >
  Worn pads: their friction is below the casings', so the paper's relations f1 < fa < f2 and
  f4 < fa < f3 fail: the "anchored" end is now the one that slides, back-slip equals the
  stroke in both phases, and the robot crawls backward.
gait:
  target_pressure_pa: 3000
effects:
  bellows: {}
  cellular: {}
  pneumatics: {model: dynamic}
  friction: {model: coulomb, mu_static_pad: 0.12, mu_kinetic_pad: 0.1}
  payload: {front_kg: 0.02, rear_kg: 0.02}
