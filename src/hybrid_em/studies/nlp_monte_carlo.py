"""Section VI-C's Monte Carlo as a library loop: the NLP against a convex solver over random
battery sizes, one instance after the other in this process.

``hybrid-em study monte-carlo`` runs the same instances (the same draws of the battery mass) as a
parallel, resumable campaign (``hybrid_em.studies.nlp_vs_admm``); this loop is its serial reference
and what a script calls directly.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..mission import Mission
from ..params import load_scenario
from ..program import HorizonProgram
from ..result import SolveResult, SolverStatus
from ..solvers.nlp import NlpSettings, load_nlp, solve_nlp
from ..solvers.oracle import solve_oracle


@dataclass(frozen=True)
class MonteCarloResult:
    """NLP against a convex solver over instances with random battery sizes (Section VI-C)."""

    battery_mass_kg: np.ndarray
    """Battery mass per system of each instance."""
    mean_abs_error_mw: np.ndarray
    """Per instance: mean over the horizon of |P_b(NLP) - P_b(solver)|."""
    pointwise_error_mw: np.ndarray
    """All instances' P_b(NLP) - P_b(solver), one row per instance."""
    fuel_nlp_kg: np.ndarray
    fuel_solver_kg: np.ndarray
    nlp_time_s: np.ndarray
    solver_time_s: np.ndarray
    nlp_status: tuple[SolverStatus, ...]
    solver_status: tuple[SolverStatus, ...]
    nlp_load_time_s: float = 0.0
    """Loading CasADi and IPOPT before the first instance (``load_nlp``), outside nlp_time_s."""

    @property
    def error_variance_mw2(self) -> float:
        """Variance of the per-instance mean absolute errors: the paper's figure as written."""
        return float(np.var(self.mean_abs_error_mw))

    @property
    def pointwise_error_variance_mw2(self) -> float:
        """Variance of every pointwise P_b difference pooled: the other reading of the paper."""
        return float(np.var(self.pointwise_error_mw))


def monte_carlo_battery_sizes(n_instances: int = 100, seed: int = 0,
                              architecture: str = "parallel", *, scenario: str = "paper",
                              battery_mass_range_kg: tuple[float, float] = (1000.0, 3000.0),
                              solver: Callable[[HorizonProgram], SolveResult] | None = None,
                              settings: NlpSettings | None = None,
                              sample_interval_s: float | None = None) -> MonteCarloResult:
    """Solve instances whose battery mass per system is uniform in the range, with the NLP and
    with ``solver`` (default: the CVXPY oracle; the ADMM solver plugs in the same way).

    The battery's energy window scales with its mass (same state-of-charge fractions), the rest
    of the scenario is unchanged.
    """
    solve = solver or solve_oracle
    rng = np.random.default_rng(seed)
    lo, up = battery_mass_range_kg
    masses = rng.uniform(lo, up, size=n_instances)
    base = load_scenario(scenario, architecture=architecture)
    if sample_interval_s is not None:
        base = base.replace(sample_interval_s=float(sample_interval_s))
    load_s = load_nlp()
    mae, pointwise, f_nlp, f_sol, t_nlp, t_sol = [], [], [], [], [], []
    st_nlp, st_sol = [], []
    for mass in masses:
        sc = base.replace(battery=dataclasses.replace(base.battery, mass_kg=float(mass)))
        mission = Mission(sc)
        r_nlp = solve_nlp(mission, settings=settings)
        r_sol = solve(mission.program)
        st_nlp.append(r_nlp.status)
        st_sol.append(r_sol.status)
        f_nlp.append(r_nlp.fuel_kg)
        f_sol.append(r_sol.fuel_kg)
        t_nlp.append(r_nlp.solve_time_s)
        t_sol.append(r_sol.solve_time_s)
        if r_nlp.battery_power_mw.size and r_sol.battery_power_mw.size:
            diff = r_nlp.battery_power_mw - r_sol.battery_power_mw
        else:
            diff = np.full(mission.program.horizon, np.nan)
        pointwise.append(diff)
        mae.append(float(np.mean(np.abs(diff))))
    return MonteCarloResult(
        battery_mass_kg=masses, mean_abs_error_mw=np.array(mae),
        pointwise_error_mw=np.array(pointwise), fuel_nlp_kg=np.array(f_nlp),
        fuel_solver_kg=np.array(f_sol), nlp_time_s=np.array(t_nlp),
        solver_time_s=np.array(t_sol), nlp_status=tuple(st_nlp), solver_status=tuple(st_sol),
        nlp_load_time_s=load_s)
