# 10,000 random designs over what a designer of the next robot varies (the linear L2 model):
# bellows count and compliance, pressure, payload, grip, slope, chamber and vent.
scene: flat
cycles: 10
sample: {designs: 10000, seed: 12}
parameters:
  bellows.count: [4, 6, 8, 10, 12]
  bellows.compliance_m_per_pa: {start: 2.5e-7, stop: 6.0e-7}
  gait.target_pressure_pa: {start: 2000, stop: 8000}
  payload.front_kg: {start: 0.0, stop: 0.06}
  payload.rear_kg: {start: 0.0, stop: 0.06}
  friction.mu_kinetic_casing: {start: 0.05, stop: 0.15}
  incline.angle_deg: {start: -5, stop: 15}
  pneumatics.chamber_volume_m3: {start: 3.0e-5, stop: 1.2e-4}
  pneumatics.orifice_diameter_m: {start: 0.6e-3, stop: 2.0e-3}
