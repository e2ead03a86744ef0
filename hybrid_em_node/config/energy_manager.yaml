# ROS parameters of the energy_manager node (hybrid_em_node): --ros-args --params-file this file.
# Units and ranges: see the parameter descriptors (hybrid_em_node/energy_manager.py, PARAMETERS).
# Floating-point parameters need a decimal point here (1e-6, 60.0): ROS parameters are typed.
energy_manager:
  ros__parameters:
    # structural (read-only once the node is up); must match the plant's
    params_set: paper           # 'paper', 'authors-code' or the path of a scenario YAML
    architecture: parallel      # 'parallel' or 'series'
    sample_interval: 60.0       # delta (s)
    solver_config: ""           # MPC/ADMM settings file; empty: the package's solver.yaml
    autostart: false            # true: configure and activate at start-up (no lifecycle transitions)
    mission_source: file        # standalone: 'file' (below); the launcher passes 'profile'
    profile_timeout: 10.0       # 'profile': wall s that configure waits for the served profile
    flight_plan_file: ""        # 'file': waypoint YAML; empty: the parameter set's flight plan
    # Planner settings come from solver_config (config/solver.yaml). A parameter given here,
    # with -p or set at run time overrides that file's key; one left out does not, e.g.
    #   solver: admm                # 'admm', 'oracle' or 'constant_mass'  (solver)
    #   eps_rel: 1.0e-6             # ADMM relative residual tolerance     (admm.eps_rel)
    #   max_iterations: 20000       # ADMM iteration limit per solve       (admm.max_iterations)
    #   penalty_update_interval: 10 # 0 = off                 (admm.penalty_update_interval)
    #   warm_start: true            #                                      (warm_start)
    #   fallback_solver: oracle     # 'oracle' or 'none'                   (fallback_solver)
    #   energy_reserve: 0.0         # per system, J                        (energy_reserve_mj, MJ)
