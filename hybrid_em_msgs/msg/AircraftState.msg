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
# What the plant could not deliver and where it left the controller's bounds (never hidden;
# bits as in hybrid_em.plant.limits), and which flight and mission the state belongs to.
uint16 LIMIT_CIRCUIT_MAX=1         # battery output held at U^2/4R
uint16 LIMIT_BATTERY_EMPTY=2       # the battery could not deliver more than it held
uint16 LIMIT_BATTERY_FULL=4        # the battery could not absorb beyond its capacity
uint16 LIMIT_MOTOR_RATING=8        # the motor held at its rating
uint16 LIMIT_GAS_TURBINE_MAX=16    # the gas turbine at its maximum (charge held back or drive power missing)
uint16 LIMIT_REQUEST_NOT_FINITE=32 # a non-finite battery output request: battery idle
uint16 EXCURSION_ENERGY_LOW=1      # energy below E_low after the step
uint16 EXCURSION_ENERGY_HIGH=2     # energy above E_up after the step
uint16 EXCURSION_BATTERY_POWER=4   # battery power outside the controller's bounds
uint16 EXCURSION_GAS_TURBINE=8     # gas turbine asked beyond its maximum
uint16 EXCURSION_MOTOR=16          # motor power outside its bounds
float64 battery_deficit     # battery output power asked for but not delivered over the previous step, per system; < 0: a charge not absorbed (W)
uint16 limits               # LIMIT_* bits: physical limits that acted over the previous step (1)
uint16 excursions           # EXCURSION_* bits: controller's bounds left over the previous step (1)
uint32 limited_steps        # steps flown so far on which a physical limit acted (1)
uint32 excursion_steps      # steps flown so far that left a bound of the controller (1)
float64 demand_shortfall    # drive power the powertrain could not deliver over the previous step, per system (W)
uint32 flight_id            # identifies one flight of the plant: a new value marks a new flight (1)
uint32 scenario_fingerprint # hash of the plant's scenario (hybrid_em.plant.consistency); 0: not given (1)
string plan_id              # flight plan the plant flies ('' not given)
uint32 plan_revision        # revision of that flight plan the plant flies (1)
