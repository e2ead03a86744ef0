# Power split commanded by the energy manager for the next plant step, with the remaining plan.
# Power and fuel-rate quantities are per propulsion system; mass is the whole aircraft.

uint8 ARCH_PARALLEL=0  # same values as AircraftState
uint8 ARCH_SERIES=1

std_msgs/Header header
uint32 step                     # plant step this setpoint answers (1)
uint8 architecture              # ARCH_* constant (1)
float64 battery_power           # battery chemical power, per system (W)
float64 gas_turbine_power       # gas turbine shaft power, per system (W)
float64 motor_power             # electric motor shaft power, per system (W)
float64 generator_power         # generator electrical power, per system, series only (W)
float64 battery_output_power    # battery terminal (output) power P_c, per system (W)
float64 fuel_rate               # fuel mass flow, per system (kg/s)
float64[] fuel_rate_plan        # planned fuel mass flow over the remaining horizon, per system (kg/s)
float64[] battery_power_plan    # planned battery chemical power over the remaining horizon, per system (W)
float64[] mass_plan             # planned whole aircraft mass over the remaining horizon (kg)
float64[] battery_energy_plan   # planned battery energy over the remaining horizon, per system (J)
float64 sample_interval         # time between plan samples (s)
# What the plant checks this setpoint was planned for: its mission and its flight.
uint32 scenario_fingerprint     # hash of the planner's scenario (hybrid_em.plant.consistency) (1)
uint32 flight_id                # flight_id of the AircraftState answered (1)
string plan_id                  # flight plan it was planned on ('' not given)
uint32 plan_revision            # revision of that flight plan it was planned on (1)
