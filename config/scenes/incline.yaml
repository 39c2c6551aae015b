name: incline
description: >
  The flat scene on a 5 degree uphill slope: gravity adds to the sliding casing's friction
  in both phases, so more elongation is lost.
gait:
  target_pressure_pa: 3000
effects:
  bellows: {}
  cellular: {}
  pneumatics: {model: dynamic}
  friction: {model: coulomb}
  payload: {front_kg: 0.02, rear_kg: 0.02}
  incline: {angle_deg: 5}
