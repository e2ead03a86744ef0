"""ADMM for the convex program (30), as Section V intends, with the corrections of its errata.

The modules, by idea (see docs/core.md):

- :mod:`.model`: the model terms (a program's coefficient tables, f_phi, the drive power);
- :mod:`.iteration`: one iteration's stages, the adaptive penalty rule and the compiled solve;
- :mod:`.repair`: the feasibility checks, the start, plan repair and a flown plan's figures;
- :mod:`.certificate`: the Lagrangian lower bound, the weight fit, the level plan;
- :mod:`.warm`: the start of a solve: the warm start's certificate and the dual's search
  (the cold solver the iterations fall back from);
- :mod:`.layout`: the names of the rows and entries of the arrays they pass around;
- :mod:`.driver`: settings, state, the wall-clock deadline and the result (the public API,
  re-exported here).
"""

from .driver import (
    DEFAULT_SETTINGS,
    DEFAULT_WEIGHTS,
    FEASIBILITY_TOL_KG_S,
    NAME,
    SPLIT_NAMES,
    AdmmOutcome,
    AdmmSettings,
    AdmmState,
    compile_kernel,
    dual_passes_of,
    solve_admm,
    solve_admm_with_state,
)

__all__ = ["DEFAULT_SETTINGS", "DEFAULT_WEIGHTS", "FEASIBILITY_TOL_KG_S", "NAME", "SPLIT_NAMES",
           "AdmmOutcome", "AdmmSettings", "AdmmState", "compile_kernel", "dual_passes_of",
           "solve_admm",
           "solve_admm_with_state"]
