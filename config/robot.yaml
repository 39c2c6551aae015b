# Design inputs of the robot's deformable parts, read by
#   python -m worm_sim fea reduce --design config/robot.yaml --out PATH
# SI units throughout; every key names its unit. Values come from the paper (see
# docs/fea.md) unless marked "chosen" (the paper does not state them).
schema: worm_sim.design/1

bellow:
  count: 8                       # normal middle bellows that make the elongation
  large_hoop_diameter_m: 0.033   # mid-surface diameter of the large hoop (paper: 33 mm)
  small_hoop_diameter_m: 0.027   # mid-surface diameter of the small hoop (paper: 27 mm)
  pitch_m: 0.0060266667          # 72.32 mm / 12 bellow units (derived)
  wall_m: 0.001
  youngs_modulus_pa: 40.0e+6     # TPU (BCN3D)
  poisson_ratio: 0.34
  torus_radius_m: null           # chosen: null = min(depth, pitch/2)/2 (semicircular crests)
  mesh_element_m: 5.0e-5         # meridian element length (0.05 mm: < 0.1 % from converged)
  pressures_pa: [0, 1500, 3000, 4500, 6000, 7500, 9000, 10500, 12000]
  calibration:
    # none                : the thin-shell FE as computed (E = youngs_modulus_pa)
    # effective_modulus   : FE with effective_modulus_pa; null = fitted once so that the
    #                       paper's geometry gives reference_elongation_m at reference_pressure_pa
    # measured_compliance : use measured_compliance_m_per_pa (a bench test of one bellow)
    mode: effective_modulus
    effective_modulus_pa: null
    reference_elongation_m: 1.19e-3   # paper, one bellow at 3 kPa
    reference_pressure_pa: 3000
    measured_compliance_m_per_pa: null

cellular:
  cell_width_m: 0.020            # unit cell 20 mm x 20 mm
  cell_height_m: 0.020
  strut_thickness_m: 0.0015      # chosen (in-plane strut thickness)
  depth_m: 0.012                 # 12 mm thick (out of plane)
  youngs_modulus_pa: 12.0e+6     # TPU NinjaFlex
  poisson_ratio: 0.34
  shear: true                    # Timoshenko struts
  elements_per_strut: 8          # < 1 % from the converged Poisson's ratio
  cs1_angle_deg: 220             # re-entrant, front
  cs2_angle_deg: 149             # normal, rear
  input_max_m: 0.003             # casing limits the CS input to 3 mm
  input_steps: 6
  study_angles_deg: [120, 130, 140, 150, 160, 170, 180, 190, 200, 210, 220, 230, 240]
  study_strain: 0.15
  calibration:
    # none         : the FE curves as computed (a hexagonal cell gives ~7x less than the paper)
    # paper_output : FE curves times per-pad gains fitted once on the paper's cells (the
    #                reference angles, this file's other inputs) to the paper's outputs at the
    #                reference input; a changed angle then moves the outputs through the FE model
    mode: paper_output
    reference_input_m: 0.003
    reference_cs2_angle_deg: 149
    reference_cs2_output_m: 5.236e-3          # toward the ground
    reference_cs1_angle_deg: 220
    reference_cs1_outputs_m: [3.498e-3, 6.05e-3]  # pad lifts
