name: flat3d
description: >
  The flat scene with MuJoCo 3D contact of casings and pads (for tier L3).
gait:
  target_pressure_pa: 3000
effects:
  bellows: {}
  cellular: {}
  pneumatics: {model: dynamic}
  friction: {model: coulomb}
  payload: {front_kg: 0.02, rear_kg: 0.02}
  contact3d: {}
