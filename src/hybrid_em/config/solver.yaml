# Solver settings of the shrinking-horizon MPC (hybrid_em.mpc.MpcSettings) and its ADMM
# (hybrid_em.solvers.admm.AdmmSettings). Load with hybrid_em.mpc.load_mpc_settings("config/solver.yaml").
# The energy_manager node reads this file (its parameter solver_config); its ROS parameters override keys.
# Unknown keys and out-of-range values are errors naming the key.
solver: admm                  # admm | oracle | constant_mass
warm_start: true              # start each step from the previous solution shifted by one
fallback_solver: oracle       # oracle | none: tried when the primary solve is unusable
accept_max_iterations: true   # use an iteration-limited plan if its repaired version is feasible
energy_reserve_mj: 0.0        # plan against E_low + reserve (noise, model mismatch), per system
time_budget_s: null           # wall time per step's solve (s): then the best feasible plan so far; null: none
admm:
  dual_passes: 8              # cold solves (and failed warm certificates): passes of the dual search first; 0: iterations alone
  eps_abs: 0.0
  eps_gap: 1.0e-5             # certified stop: (fuel - Lagrangian bound) / bound; 0 switches it off
  gap_interval: 40            # iterations between evaluations of the bound (and at every check once the fuel settles)
  eps_rel: 1.0e-6             # residual rule (fall-back); the paper used 5e-6 with its own normalisers
  max_iterations: 20000
  time_limit_s: .inf           # wall-clock limit per solve (s); the MPC's time_budget_s sets it per step
  check_interval: 10          # residuals every 10 iterations
  penalty_update_interval: 10 # F_sigma; 0 switches the adaptive rule off (the authors' code: 20)
  tau_max: 4.0                # largest factor of one update (the authors' code: 2)
  mu: 3.0                     # residual ratio that triggers an update (the authors' code: 5)
  penalty_rule: rows          # rows: each row against its own dual residual; shared: Section V's
  sigma_range: 1000.0         # adapted penalties stay within [1/1000, 1000] x their start
  penalty_weights: null       # per architecture (hybrid_em.solvers.admm.DEFAULT_WEIGHTS); or five numbers
  newton_steps: 2             # per z sub-problem and iteration; one stalls near 1e-4 (errata)
  over_relaxation: 1.8
  stall_window: 2000
  stall_tolerance: 1.0e-9
