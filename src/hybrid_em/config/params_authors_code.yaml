# Parameter set "authors-code": the figures of the authors' public MATLAB implementation (parallel
# architecture, open loop), which differ from Table I in places (SCENARIO.md). Every figure not
# listed as different below is Table I's. Keys map onto hybrid_em.params.Scenario.
# The flight plan comes from flight_plan.yaml.
name: authors-code
architecture: parallel          # the code implements the parallel architecture only
sample_interval_s: 60.0         # delta = 60 s

aircraft:
  initial_mass_kg: 42000.0      # Table I
  gravity_m_s2: 9.81            # Table I
  wing_area_m2: 77.3            # Table I
  lift_b0: 0.11                 # code: lift coefficients swapped w.r.t. Table I
  lift_b1_per_deg: 0.43         # code: cruise then needs alpha ~ 2.1 deg (paper footnote: < 2 deg)
  drag_a0: 0.0282               # code
  drag_a1_per_deg: 0.0042       # code
  drag_a2_per_deg2: 5.3613e-4   # code
  alpha_range_deg: [-3.9, 10.0] # Table I
  n_systems: 4                  # Table I
  fuel_mass_kg: 4000.0          # Table I

battery:                        # per propulsion system; Table I
  mass_kg: 2000.0
  energy_density_mj_per_kg: 0.875
  soc_bounds: [0.2, 0.85]
  initial_soc: 0.85             # the code starts full
  open_circuit_voltage_v: 1500.0
  resistance_ohm: 0.035

powertrain:                     # per propulsion system; Table I, constant along the flight (code)
  fuel_beta0_kg_s: 0.0327
  fuel_beta1_kg_mj: 0.0821
  fuel_beta2_kg_s_mw2: 0.0
  generator_nu0_mw: 0.08
  generator_nu1: 1.0
  generator_nu2_per_mw: 0.0
  motor_kappa0_mw: 0.0          # code: identity motor map
  motor_kappa1: 1.0
  motor_kappa2_per_mw: 0.0
  gas_turbine_power_bounds_mw: [0.0, 5.0]
  motor_power_bounds_mw: [0.0, 5.0]

options:
  kinetic_term: v_delta_v       # code: v*Delta(v) in place of 1/2 Delta(v^2)
  atmosphere: cruise_reference  # code: tropospheric ISA formula once at 12750 m (~0.2893 kg/m^3)
  reference_altitude_m: 12750.0
  horizon_grid: paper           # our default; the code's T/delta + 1 grid is the option 'code'
  windmilling: false
  windmilling_efficiency: 0.5   # code's recovery efficiency when windmilling is on
  battery_upper_bound: propulsor
  series_generator_floor: monotonicity
