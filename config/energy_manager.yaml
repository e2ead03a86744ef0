# ROS parameters of the energy_manager node (hybrid_em_node): --ros-args --params-file this file.
# Units and ranges: see the parameter descriptors (hybrid_em_node/energy_manager.py, PARAMETERS).
# Floating-point parameters need a decimal point here (1e-6, 60.0): ROS parameters are typed.
energy_manager:
  ros__parameters:
    # structural (read-only once the node is up); must match the plant's
    params_set: paper           # 'paper', 'authors-code' or the path of a scenario YAML
    architecture: parallel      # 'parallel' or 'series'
    sample_interval: 60.0       # delta (s)
    # planner (settable at run time; applied from the next step on)
    solver: admm                # 'admm', 'oracle' or 'constant_mass'
    eps_rel: 1.0e-6             # ADMM relative residual tolerance (1)
    max_iterations: 20000       # ADMM iteration limit per solve
    penalty_update_interval: 20 # ADMM iterations between penalty updates; 0 = off
    warm_start: true            # warm-start ADMM from the previous step's iterate
    fallback_solver: oracle     # 'oracle' or 'none'
    energy_reserve: 0.0         # battery energy per system kept above E_low when planning (J)
