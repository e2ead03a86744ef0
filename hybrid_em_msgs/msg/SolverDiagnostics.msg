# Outcome of one energy-management solve. Status values mirror the core library's status enum.

uint8 STATUS_OPTIMAL=0          # solved to the requested tolerance
uint8 STATUS_TRIVIAL=1          # nothing to optimise (e.g. empty or fixed horizon)
uint8 STATUS_MAX_ITERATIONS=2   # iteration limit reached before convergence
uint8 STATUS_INFEASIBLE=3       # problem found infeasible
uint8 STATUS_ERROR=4            # solver failed
uint8 STATUS_INACCURATE=5       # solved, but only to a reduced accuracy

std_msgs/Header header
uint32 step                 # plant step the solve was made for (1)
string solver               # solver name
uint8 status                # STATUS_* constant (1)
string message              # solver's status message
uint32 iterations           # iterations used (1)
float64 primal_residual     # final primal residual (problem units)
float64 dual_residual       # final dual residual (problem units)
float64 solve_time          # wall-clock solve time (s)
uint32 horizon_length       # number of samples in the horizon (1)
float64 predicted_fuel      # fuel predicted to be burnt over the horizon, whole aircraft (kg)
float64 lower_bound         # certified lower bound on the horizon's optimal fuel (kg); 0 if none
float64 duality_gap         # plan's distance to optimal at most, predicted_fuel - lower_bound (kg)
bool fallback               # true if the setpoint came from a fallback rule, not this solve
string fallback_reason      # why the fallback was used; empty when fallback is false
