# State of the aircraft and of its hybrid-electric propulsion at one plant step.
# "Per system" quantities refer to one of the n_systems identical propulsion systems;
# the aircraft totals are n_systems times as large.

uint8 ARCH_PARALLEL=0  # gas turbine and electric motor on one shaft
uint8 ARCH_SERIES=1    # gas turbine drives a generator; the motor alone drives the propulsor

std_msgs/Header header
uint32 step                 # plant step index (1)
float64 time                # mission time (s)
float64 mass                # whole aircraft mass (kg)
float64 fuel_mass           # fuel remaining, whole aircraft (kg)
float64 battery_energy      # battery energy remaining, per system (J)
float64 airspeed            # true airspeed (m/s)
float64 flight_path_angle   # flight path angle (rad)
float64 altitude            # altitude (m)
float64 drive_power         # propulsor shaft power demanded, per system (W)
float64 gas_turbine_power   # gas turbine shaft power applied, per system (W)
# motor_power: parallel, the electric motor shaft power on the shared shaft;
# series, 0 or the motor power.
float64 motor_power         # electric motor shaft power applied, per system (W)
float64 generator_power     # generator electrical power, per system, series only (W)
float64 battery_power       # battery chemical power, per system (W)
float64 fuel_rate           # fuel mass flow, per system (kg/s)
uint8 architecture          # ARCH_* constant (1)
uint8 n_systems             # number of identical propulsion systems (1)
bool final                  # true on the last state of the mission
