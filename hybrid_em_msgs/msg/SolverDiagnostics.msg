# Outcome of one energy-management step: the solver's status (the values mirror the core
# library's hybrid_em.result.SolverStatus) and where the applied plan came from (source, the
# values mirror hybrid_em.result.PlanSource).

uint8 STATUS_OPTIMAL=0          # converged (ADMM's certified gap or residual rule, Clarabel optimal)
uint8 STATUS_TRIVIAL=1          # battery at its upper power bound throughout is feasible: optimal without iterating
uint8 STATUS_MAX_ITERATIONS=2   # iteration limit reached before convergence
uint8 STATUS_INFEASIBLE=3       # no feasible plan, or the plan breaks a bound once re-simulated
uint8 STATUS_ERROR=4            # the solve failed, or was not made: the measured state was refused
uint8 STATUS_INACCURATE=5       # the solver's own reduced-accuracy stop (Clarabel inaccurate, ADMM stall)
uint8 STATUS_TIME_LIMIT=6       # the wall-clock limit (time_budget) came first: best feasible plan by then

uint8 SOURCE_SOLVER=0           # the applied plan is this step's solve
uint8 SOURCE_HELD=1             # the last valid plan, shifted to this step
uint8 SOURCE_FALLBACK=2         # the fallback solver's plan (the oracle)
uint8 SOURCE_IDLE=3             # the safe default: battery idle, gas turbine alone
uint8 SOURCE_NONE=4             # no plan: no setpoint sent for this step

std_msgs/Header header
uint32 step                 # plant step the solve was made for (1)
string solver               # the primary solver's name; empty if no solve was made
uint8 status                # STATUS_* constant (1)
uint8 source                # SOURCE_* constant (1)
string message              # solver's status message, or why the measured state was refused
uint32 iterations           # iterations used (1)
float64 primal_residual     # final primal residual (problem units)
float64 dual_residual       # final dual residual (problem units)
float64 solve_time          # wall-clock solve time (s)
uint32 horizon_length       # number of samples in the applied plan's horizon (1)
float64 predicted_fuel      # fuel predicted to be burnt over the horizon, whole aircraft (kg)
float64 lower_bound         # certified lower bound on the horizon's optimal fuel (kg); 0 if none
float64 duality_gap         # plan's distance to optimal at most, predicted_fuel - lower_bound (kg)
bool fallback               # true if source is not SOURCE_SOLVER
string fallback_reason      # why the plan is not this step's solve; empty when fallback is false
# The state estimate the plan started from (hybrid_em.estimation: Kalman filter on energy and
# mass, drag and fuel-map factors adapted online); NaN when the energy manager runs no estimator
# or made no solve.
float64 estimated_battery_energy      # estimated battery energy, per system (J)
float64 estimated_battery_energy_std  # standard deviation of estimated_battery_energy (J)
float64 estimated_mass                # estimated whole aircraft mass (kg)
float64 estimated_mass_std            # standard deviation of estimated_mass (kg)
float64 drag_factor                   # estimated drag factor: real drag / the model's (1)
float64 drag_factor_std               # standard deviation of drag_factor (1)
float64 fuel_map_factor               # estimated fuel-map factor: real fuel flow / the map's (1)
float64 fuel_map_factor_std           # standard deviation of fuel_map_factor (1)
uint32 flight_id                      # flight_id of the AircraftState answered: the flight it is of (1)
