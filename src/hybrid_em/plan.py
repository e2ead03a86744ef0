"""Turning a battery plan into the common result: re-simulate, check, derive the power split."""

from __future__ import annotations

from typing import Any

import numpy as np

from .program import HorizonProgram, Trajectory
from .result import SolveResult, SolverStatus

FEASIBILITY_TOL_MJ = 1e-6
"""Energy-bound tolerance for a plan to count as feasible (MJ per system)."""


def repair_battery_plan(program: HorizonProgram, battery_power_mw: np.ndarray) -> np.ndarray:
    """O(N) repair: clip P_b to its bounds, then lower (raise) it wherever the energy would cross
    E_low (E_up), walking forward so every later state sees the corrected energy."""
    b = program.bounds
    pb = np.clip(np.asarray(battery_power_mw, dtype=float),
                 b.battery_power_low_mw, b.battery_power_up_mw)
    lo, up = program.energy_bounds_mj
    delta = program.delta
    energy = program.initial_energy_mj
    for i in range(program.horizon):
        nxt = energy - delta * pb[i]
        if nxt < lo:
            pb[i] = max((energy - lo) / delta, b.battery_power_low_mw[i])
        elif nxt > up:
            pb[i] = min((energy - up) / delta, b.battery_power_up_mw[i])
        energy -= delta * pb[i]
    return pb


def make_result(program: HorizonProgram, solver: str, status: SolverStatus, message: str,
                battery_power_mw: np.ndarray, *, iterations: int = 0,
                primal_residual: float = float("nan"), dual_residual: float = float("nan"),
                solve_time_s: float = 0.0, objective_iterate_kg: float = float("nan"),
                trajectory: Trajectory | None = None) -> SolveResult:
    """A result from a battery plan: re-simulated forward, so E, m, phi and fuel are consistent.

    A plan whose re-simulation breaks a bound by more than the tolerance is reported INFEASIBLE
    (with what it breaks), whatever the solver said.
    """
    traj = trajectory if trajectory is not None else program.simulate(battery_power_mw)
    if status in (SolverStatus.OPTIMAL, SolverStatus.TRIVIAL, SolverStatus.INACCURATE) and (
            traj.max_violation > FEASIBILITY_TOL_MJ):
        status = SolverStatus.INFEASIBLE
        message = f"plan breaks a bound after re-simulation: {traj.violation_message}"
    split: dict[str, Any] = program.power_split(traj.mass_kg, traj.battery_power_mw)
    return SolveResult(
        solver=solver, status=status, message=message, architecture=program.architecture,
        fuel_kg=traj.fuel_kg, battery_power_mw=traj.battery_power_mw,
        fuel_rate_kg_s=traj.fuel_rate_kg_s, mass_kg=traj.mass_kg, energy_mj=traj.energy_mj,
        iterations=iterations, primal_residual=primal_residual, dual_residual=dual_residual,
        solve_time_s=solve_time_s, objective_iterate_kg=objective_iterate_kg, **split)


def failed_result(program: HorizonProgram, solver: str, status: SolverStatus, message: str,
                  **extra: object) -> SolveResult:
    """A result without a usable plan."""
    return SolveResult(solver=solver, status=status, message=message,
                       architecture=program.architecture, **extra)  # type: ignore[arg-type]


def trivial_plan(program: HorizonProgram) -> np.ndarray | None:
    """Section V's shortcut: P_b at its upper bound throughout if the energy stays in bounds."""
    pb = program.bounds.battery_power_up_mw
    energy = program.energy_trajectory(pb)
    lo, up = program.energy_bounds_mj
    if np.all(energy >= lo - 1e-12) and np.all(energy <= up + 1e-12):
        return pb.copy()
    return None


def infeasibility_reason(program: HorizonProgram) -> str | None:
    """Necessary conditions for feasibility of (30); a message if one fails, else None.

    - Spending the least battery power allowed must keep E >= E_low (and spending the most
      must keep E <= E_up).
    """
    b = program.bounds
    lo, up = program.energy_bounds_mj
    e_min_use = program.energy_trajectory(b.battery_power_low_mw)
    e_max_use = program.energy_trajectory(b.battery_power_up_mw)
    if np.any(e_min_use < lo - FEASIBILITY_TOL_MJ):
        i = int(np.argmax(e_min_use < lo - FEASIBILITY_TOL_MJ))
        return (f"energy_bounds_mj: E would fall below E_low={lo:.6g} MJ at step {i} even with "
                f"the battery at its lower power bound")
    if np.any(e_max_use > up + FEASIBILITY_TOL_MJ):
        i = int(np.argmax(e_max_use > up + FEASIBILITY_TOL_MJ))
        return (f"energy_bounds_mj: E would rise above E_up={up:.6g} MJ at step {i} even with "
                f"the battery at its upper power bound")
    return None
