# Parameter set "paper": Table I of the paper (BAe 146 with four hybrid-electric propulsion systems).
# Where the paper is silent (air density, motor loss map) the choice is stated on the line.
# Keys map onto hybrid_em.params.Scenario; unknown keys and wrong types are errors.
# The flight plan comes from flight_plan.yaml.
name: paper
architecture: parallel          # Sec. VI: both architectures are studied; override per run
sample_interval_s: 60.0         # delta = 60 s (Sec. VI-B, Table II)

aircraft:
  initial_mass_kg: 42000.0      # MTOW (Table I)
  gravity_m_s2: 9.81            # Table I
  wing_area_m2: 77.3            # S (Table I)
  lift_b0: 0.43                 # C_L = b0 + b1*alpha (Table I)
  lift_b1_per_deg: 0.11         # Table I, per degree
  drag_a0: 0.029                # C_D = a0 + a1*alpha + a2*alpha^2 (Table I)
  drag_a1_per_deg: 0.004        # Table I
  drag_a2_per_deg2: 5.3e-4      # Table I
  alpha_range_deg: [-3.9, 10.0] # Table I, checked a posteriori (Sec. IV-B)
  n_systems: 4                  # Table I
  fuel_mass_kg: 4000.0          # 1000 kg per system (Table I)

battery:                        # per propulsion system
  mass_kg: 2000.0               # Table I: 2000 x n kg in total
  energy_density_mj_per_kg: 0.875   # Table I -> 1750 MJ capacity
  soc_bounds: [0.2, 0.85]       # [350, 1487.5] MJ of 1750 MJ (Table I)
  initial_soc: 0.85             # the flight starts with a full battery (SCENARIO.md)
  open_circuit_voltage_v: 1500.0    # U (Table I)
  resistance_ohm: 0.035         # R (Table I)

powertrain:                     # per propulsion system
  fuel_beta0_kg_s: 0.0327       # Table I
  fuel_beta1_kg_mj: 0.0821      # Table I
  fuel_beta2_kg_s_mw2: 0.0      # "approximately linear" (Sec. VI-A)
  generator_nu0_mw: 0.08        # Table I (series only)
  generator_nu1: 1.0            # Table I
  generator_nu2_per_mw: 0.0     # "approximately linear" (Sec. VI-A)
  motor_kappa0_mw: 0.0          # the paper's maps are proprietary look-up tables: identity map,
  motor_kappa1: 1.0             # as in the authors' code
  motor_kappa2_per_mw: 0.0
  gas_turbine_power_bounds_mw: [0.0, 5.0]   # Table I
  motor_power_bounds_mw: [0.0, 5.0]         # Table I

options:
  kinetic_term: half_delta_v2   # eq. (12): 1/2 m Delta(v^2)
  atmosphere: cruise_reference  # the paper gives no density model; one value at cruise altitude
  reference_altitude_m: 12750.0 # cruise altitude (Fig. 4)
  horizon_grid: paper           # N = ceil(T/delta) - k (Sec. III)
  windmilling: false            # Sec. VI-B extension, off in Table II
  windmilling_efficiency: 0.5   # value of the authors' code, used when windmilling is on
  battery_upper_bound: propulsor
  series_generator_floor: monotonicity
