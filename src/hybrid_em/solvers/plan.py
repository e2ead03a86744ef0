"""Turning a battery plan into the common result: re-simulate, check, derive the power split."""

from __future__ import annotations

import time
from dataclasses import MISSING, fields
from typing import Any

import numpy as np

from ..program import HorizonProgram, Trajectory
from ..result import USABLE, SolveResult, SolverStatus

FEASIBILITY_TOL_MJ = 1e-6
"""Energy-bound tolerance for a plan to count as feasible (MJ per system)."""
FEASIBILITY_TOL_MW = 1e-6
"""Battery-power-bound tolerance (MW per system)."""
FEASIBILITY_TOL_KG_S = 1e-6
"""Fuel-rate-bound tolerance (kg/s per system)."""


def bound_violations(trajectory: Trajectory) -> str:
    """The bounds a flown plan breaks beyond the feasibility tolerances ('' if none)."""
    return trajectory.violations.beyond(FEASIBILITY_TOL_MJ, FEASIBILITY_TOL_MW,
                                        FEASIBILITY_TOL_KG_S)


def repair_battery_plan(program: HorizonProgram, battery_power_mw: np.ndarray) -> np.ndarray:
    """O(N) repair: clip P_b to its bounds, then lower (raise) it wherever the energy would cross
    E_low (E_up), walking forward so every later state sees the corrected energy (compiled:
    plan_kernel.repair_plan, which the ADMM's checks use too)."""
    from .plan_kernel import repair_plan

    b = program.bounds
    lo, up = program.energy_bounds_mj
    pb = np.empty(program.horizon)
    repair_plan(np.ascontiguousarray(battery_power_mw, dtype=float), b.battery_power_low_mw,
                b.battery_power_up_mw, program.initial_energy_mj, lo, up, program.delta, pb)
    return pb


def make_result(program: HorizonProgram, solver: str, status: SolverStatus, message: str,
                battery_power_mw: np.ndarray, *, iterations: int = 0,
                primal_residual: float = float("nan"), dual_residual: float = float("nan"),
                solve_time_s: float = 0.0, objective_iterate_kg: float = float("nan"),
                trajectory: Trajectory | None = None,
                split: dict[str, Any] | None = None, started: float | None = None,
                **extra: Any) -> SolveResult:
    """A result from a battery plan: re-simulated forward, so E, m, phi and fuel are consistent.

    A plan whose re-simulation breaks a bound by more than the tolerance is reported INFEASIBLE
    (with what it breaks), whatever the solver said. ``started``: a ``time.perf_counter()``
    reading; the result's ``solve_time_s`` is then the time since, up to the result built.
    """
    traj = trajectory if trajectory is not None else program.simulate(battery_power_mw)
    broken = bound_violations(traj) if status in USABLE else ""
    if broken:
        status = SolverStatus.INFEASIBLE
        message = f"plan breaks a bound after re-simulation: {broken}"
    if split is None:
        split = program.power_split(traj.mass_kg, traj.battery_power_mw)
    values = dict(
        solver=solver, status=status, message=message, architecture=program.architecture,
        fuel_kg=traj.fuel_kg, battery_power_mw=traj.battery_power_mw,
        fuel_rate_kg_s=traj.fuel_rate_kg_s, mass_kg=traj.mass_kg, energy_mj=traj.energy_mj,
        iterations=iterations, primal_residual=primal_residual, dual_residual=dual_residual,
        solve_time_s=solve_time_s, objective_iterate_kg=objective_iterate_kg, **split, **extra)
    return new_result(values, started)


_RESULT_FIELDS = tuple(fields(SolveResult))
_RESULT_DEFAULTS = {f.name: f.default for f in _RESULT_FIELDS if f.default is not MISSING}
_RESULT_NAMES = frozenset(f.name for f in _RESULT_FIELDS)
_RESULT_ARRAYS = frozenset(f.name for f in _RESULT_FIELDS if f.default_factory is not MISSING)


def new_result(values: dict[str, Any], started: float | None = None,
               complete: bool = False) -> SolveResult:
    """``SolveResult(**values)``, cheaply when every array field is given: its generated
    ``__init__`` (frozen: one ``object.__setattr__`` per field, a factory per array default)
    costs ~20 us, a tenth of a warm MPC step; the instance's dict is then filled at once, the
    same fields and values. ``started``: see :func:`make_result`. ``complete``: ``values`` is
    a copy of :func:`result_template` with status, message and every array field filled in,
    only names of fields (unchecked: ~2 us of a warm step that costs ~30), and becomes the
    instance's dict itself."""
    result = object.__new__(SolveResult)
    if complete:
        object.__setattr__(result, "__dict__", values)
        state = values
    else:
        names = values.keys()
        if not (_RESULT_ARRAYS <= names <= _RESULT_NAMES and "solver" in names
                and "status" in names and "message" in names):
            if started is not None:
                values = {**values, "solve_time_s": time.perf_counter() - started}
            return SolveResult(**values)
        state = result.__dict__
        state.update(_RESULT_DEFAULTS)
        state.update(values)
    if started is not None:
        state["solve_time_s"] = time.perf_counter() - started
    return result


def result_template(solver: str) -> dict[str, Any]:
    """Every field of SolveResult, its default (None for an array's) and ``solver``: a
    template that new_result(complete=True) takes a filled copy of (its copy has every key
    in place, so filling it in never grows the dict)."""
    return {f.name: _RESULT_DEFAULTS.get(f.name) for f in _RESULT_FIELDS} | {"solver": solver}


def failed_result(program: HorizonProgram, solver: str, status: SolverStatus, message: str,
                  **extra: object) -> SolveResult:
    """A result without a usable plan."""
    return SolveResult(solver=solver, status=status, message=message,
                       architecture=program.architecture, **extra)  # type: ignore[arg-type]


def infeasibility_reason(program: HorizonProgram) -> str | None:
    """Necessary conditions for feasibility of (30); a message if one fails, else None.

    - Spending the least battery power allowed must keep E >= E_low (and spending the most
      must keep E <= E_up).
    """
    code, i = _energy_check(program)
    from .plan_kernel import EnergyCheck

    failed = code in (EnergyCheck.BELOW_LOW, EnergyCheck.ABOVE_UP)
    return energy_check_message(program, code, i) if failed else None


def energy_check_message(program: HorizonProgram, code: int, step: int) -> str:
    """The message of a failed plan_kernel.energy_check (an EnergyCheck:
    BELOW_LOW or ABOVE_UP)."""
    from .plan_kernel import EnergyCheck

    lo, up = program.energy_bounds_mj
    if code == EnergyCheck.BELOW_LOW:
        return (f"energy_bounds_mj: E would fall below E_low={lo:.6g} MJ at step {step} even "
                f"with the battery at its lower power bound")
    return (f"energy_bounds_mj: E would rise above E_up={up:.6g} MJ at step {step} even with "
            f"the battery at its upper power bound")


def _energy_check(program: HorizonProgram) -> tuple[int, int]:
    from .plan_kernel import energy_check

    b = program.bounds
    lo, up = program.energy_bounds_mj
    code, i = energy_check(b.battery_power_low_mw, b.battery_power_up_mw,
                           program.initial_energy_mj, lo, up, program.delta, FEASIBILITY_TOL_MJ)
    return int(code), int(i)
