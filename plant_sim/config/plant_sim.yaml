# ROS parameters of the plant_sim node (package plant_sim), with their defaults:
#   install/plant_sim/lib/plant_sim/plant_sim --ros-args --params-file config/plant_sim.yaml
# Units and ranges are in each parameter's descriptor (plant_sim/plant_sim/node.py, PARAMETERS).
plant_sim:
  ros__parameters:
    # scenario: keep these equal to the energy manager's (config/energy_manager.yaml)
    params_set: paper           # 'paper', 'authors-code' or the path of a scenario YAML
    architecture: parallel      # 'parallel' or 'series'
    sample_interval: 60.0       # plant step = decision interval delta (s)
    mission_source: file        # standalone: 'file' (below); the launcher passes 'profile'
    profile_timeout: 10.0       # 'profile': wall s after which a missing profile is logged
    flight_plan_file: ""        # 'file': waypoint YAML; empty: the parameter set's flight plan

    # stepping
    lockstep: true              # wait for each step's setpoint; false: free-running
    setpoint_timeout: 10.0      # lockstep: wall s to wait for a setpoint, then timeout_policy
    timeout_policy: hold_last   # 'hold_last' (last valid setpoint) or 'battery_idle'
    real_time_factor: 60.0      # free-running: sim s per wall s
    republish_period: 1.0       # lockstep: wall s between re-publications while waiting
    start_delay: 1.0            # wall s before the first state (subscribers can match)
    hold_start: false           # publish no state while true (a launcher clears it when ready)
    wait_for_subscribers: 0     # also wait until N readers of the state are matched (flight: 2)
    recorder_lead: 0            # lockstep: steps ahead of the recorder's progress (flight: 1); 0: none
    pause_at_step: -1           # lockstep: stop at this step until set to another (-1: none)
    min_plan_revision: 0        # lockstep: fly no step before this plan revision is heard
    max_steps: 0                # 0: the whole mission; N > 0 ends it after N steps
    resume: false               # true (resume a flight after a restart) is not supported yet:
                                # a restarted plant starts a new flight (a new flight_id)

    # physics
    physics: prediction_model   # 'prediction_model' (the MPC's own) or 'point_mass'
    integration_step: 1.0       # point mass: fixed sub-step (s)
    atmosphere: scenario        # point mass: 'scenario', 'cruise_reference' or 'isa'
    thrust_term: false          # point mass: T sin(alpha) in the lift balance
    drag_error: 0.0             # point mass: fractional bias on C_D
    fuel_map_error: 0.0         # point mass: fractional bias on the fuel flow
    power_disturbance_std: 0.0  # point mass: relative std of the power-demand disturbance; 0: none
    power_disturbance_time: 120.0 # point mass: its correlation time (s)

    # sensors (the measured state published; the truth is flown)
    mass_noise_std: 0.0         # kg, on mass and fuel mass
    energy_noise_std: 0.0       # J per system, on the battery energy
    # what the plant reports of each step (for the energy manager's estimator)
    fuel_rate_noise_std: 0.0    # kg/s per system, on the reported fuel flow
    drive_power_noise_std: 0.0  # W per system, on the reported drive and gas-turbine powers
    battery_power_noise_std: 0.0 # W per system, on the reported battery power
    seed: 0                     # of the sensor noise and the power-demand disturbance
