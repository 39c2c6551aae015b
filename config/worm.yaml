# Parameters of the worm's nodes (ros__parameters layout). SI units throughout (REP 103):
# pressures in Pa gauge, times in s, duty as a fraction in [0, 1].
/**/worm_sim_node:
  ros__parameters:
    scene: flat                 # name under config/scenes/, or a path to a scene YAML
    tier: L2                    # fidelity: L0 kinematic, L1 quasi-static, L2 dynamic, L3 MuJoCo
    step_period_s: 0.005        # s of sim time per published state
    real_time_factor: 1.0       # sim s per wall s
    publish_clock: false        # true: the twin is the /clock source (sim time)
    actuator_timeout_s: 0.5     # s (steady): no /worm/actuator for longer stops the pump, vents

/**/worm_valve_controller:
  ros__parameters:
    backend: sim                # sim (the twin) or serial (the pump-driver board)
    max_pressure_pa: 15000.0    # Pa: above it the pump stops and the chamber vents
    vent_on_overpressure: true  # false: hold the air instead of venting
    command_timeout_s: 1.0      # s (steady): INFLATE/HOLD not renewed within it vents
    inflate_duty: 1.0           # pump duty while inflating
    control_period_s: 0.01      # s (steady) between safety checks
    sim_state_timeout_s: 0.5    # s (steady): a silent twin is a lost link (sim backend)

/**/worm_gait_manager:
  ros__parameters:
    target_pressure_pa: 3000.0  # Pa: default inflation target (a goal's pressure overrides it)
    max_goal_pressure_pa: 12000.0   # Pa: goals asking more are rejected (<= 80 % of max_pressure_pa)
    feedback_timeout_s: 1.0     # s (steady): state, pump status or clock silent for longer aborts
    start_timeout_s: 10.0       # s (steady): a goal waits this long for a fault-free pump status
    command_period_s: 0.1       # s (steady) between renewals of the valve command
    abort_on_shadow_error: false  # true: abort the crawl while /worm/shadow/deviation is ERROR

/**/worm_recorder:
  ros__parameters:
    storage: mcap               # mcap or sqlite3
    output: ""                  # bag folder; empty = runs/<UTC time>/bag

/**/worm_shadow:
  ros__parameters:
    scene: flat                 # the shadow twin's scene; a calibrated overlay goes in
                                # scene_overrides: ['@calib/plant.yaml'] (worm_sim calibrate)
    tier: L2
    command_delay_s: 0.0        # s from a command's stamp to its effect (calibrate fits it)
    reorder_s: 0.1              # s a reading waits for commands stamped before it
    reading_lag_s: 0.003        # s the board's reading filter lags a ramp (worm_sim.sensor)
    window_s: 2.0               # s of readings in the RMS deviation
    warn_rms_pa: 150.0          # Pa: RMS deviation from which /diagnostics says WARN
    error_rms_pa: 300.0         # Pa: ... ERROR
    diagnostics_period_s: 1.0   # s (steady) between /diagnostics statuses
