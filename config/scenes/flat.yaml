name: flat
description: >
  The paper's test: a flat grid board, 3 kPa, weights on both extremes. Pneumatics dynamic
  (370-B pump, vent orifice), Coulomb stick-slip friction, cellular anchoring.
gait:
  target_pressure_pa: 3000
effects:
  bellows: {}
  cellular: {}
  pneumatics: {model: dynamic}
  friction: {model: coulomb}
  payload: {front_kg: 0.02, rear_kg: 0.02}
