name: ideal
description: >
  The paper's idealisation: a regulated supply (3.1 kPa through a 50 ms lag; the gait stops
  at 3 kPa) and anchors that never slip. Every tier then predicts the free elongation at the
  peak pressure per cycle (9.5504 mm at 3 kPa).
gait:
  target_pressure_pa: 3000
effects:
  bellows: {}
  cellular: {}
  pneumatics: {model: ideal, ideal_pressure_pa: 3100, ideal_time_constant_s: 0.05}
  friction: {model: ideal}
