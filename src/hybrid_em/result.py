"""Solver status and the one result type every solver returns."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np


class SolverStatus(IntEnum):
    """Outcome of a solve, as the solver itself ended it (never where an applied plan came from:
    that is :class:`PlanSource`); mirrored by hybrid_em_msgs/SolverDiagnostics."""

    OPTIMAL = 0
    """Converged: ADMM's certified gap or residual rule, Clarabel's optimal."""
    TRIVIAL = 1
    """Section V's shortcut: the battery at its upper power bound throughout keeps the energy
    within its bounds, so that plan is optimal without iterating."""
    MAX_ITERATIONS = 2
    """The iteration limit came first."""
    INFEASIBLE = 3
    """The program has no feasible plan, or the solver's plan breaks a bound once re-simulated."""
    ERROR = 4
    """The solve failed (an exception, a non-finite iterate), or was not made because its input
    (the measured state) was refused."""
    INACCURATE = 5
    """The solver's own reduced-accuracy stop with a feasible plan: Clarabel's
    optimal_inaccurate, ADMM's stall rule (best plan unchanged over its window)."""
    TIME_LIMIT = 6
    """The wall-clock limit came first (a deadline per MPC step): the plan is the best feasible
    one found by then, and the duality gap says how far from optimal it may be."""

    @property
    def label(self) -> str:
        return self.name.lower()


class PlanSource(IntEnum):
    """Where an applied plan came from; mirrored by hybrid_em_msgs/SolverDiagnostics.source."""

    SOLVER = 0
    """This step's solve (the configured solver)."""
    HELD = 1
    """The last valid plan, shifted to this step (this step's solve unusable, or its measured
    state refused)."""
    FALLBACK = 2
    """The fallback solver's plan (the oracle), the primary's being unusable."""
    IDLE = 3
    """The safe default: battery idle, gas turbine alone."""
    NONE = 4
    """No plan at all: nothing is applied (a refused state and no plan to hold)."""

    @property
    def label(self) -> str:
        return self.name.lower()


USABLE = (SolverStatus.OPTIMAL, SolverStatus.TRIVIAL, SolverStatus.INACCURATE)


def _empty() -> np.ndarray:
    return np.zeros(0)


@dataclass(frozen=True)
class SolveResult:
    """A plan over the horizon (per system, MW / kg/s / MJ; mass of the aircraft in kg).

    Plans are the repaired, re-simulated ones: ``energy_mj`` and ``mass_kg`` follow from
    ``battery_power_mw`` through the dynamics, and ``fuel_kg`` is that plan's fuel.
    ``energy_mj[i]`` is the energy after step i; ``mass_kg[i]`` the mass at the start of step i.
    """

    solver: str
    status: SolverStatus
    message: str
    architecture: str = "parallel"
    fuel_kg: float = float("nan")
    battery_power_mw: np.ndarray = field(default_factory=_empty)
    fuel_rate_kg_s: np.ndarray = field(default_factory=_empty)
    mass_kg: np.ndarray = field(default_factory=_empty)
    energy_mj: np.ndarray = field(default_factory=_empty)
    drive_power_mw: np.ndarray = field(default_factory=_empty)
    battery_output_power_mw: np.ndarray = field(default_factory=_empty)
    """P_c, the battery's electrical output."""
    gas_turbine_power_mw: np.ndarray = field(default_factory=_empty)
    motor_power_mw: np.ndarray = field(default_factory=_empty)
    """Parallel: the electric motor's shaft power P_em. Series: the drive motor's P_drv."""
    generator_power_mw: np.ndarray = field(default_factory=_empty)
    """Series: P_gen (zeros in parallel)."""
    electrical_power_mw: np.ndarray = field(default_factory=_empty)
    """Series: P_el = h(P_drv) (zeros in parallel)."""
    iterations: int = 0
    primal_residual: float = float("nan")
    dual_residual: float = float("nan")
    solve_time_s: float = 0.0
    objective_iterate_kg: float = float("nan")
    """The solver's own objective at its last iterate (not the repaired plan's fuel)."""
    lower_bound_kg: float = float("nan")
    """A certified lower bound on the optimal fuel of the program (ADMM's Lagrangian bound)."""
    duality_gap_kg: float = float("nan")
    """fuel_kg - lower_bound_kg: the plan is within this of the optimum."""
    backend_time_s: float = float("nan")
    """The backend's own solve time where it reports one (Clarabel's, without CVXPY's build)."""
    setup_time_s: float = float("nan")
    """The part of ``solve_time_s`` before the first iteration where the solver reports it
    (ADMM: tables, checks, penalties and a warm start's certificate)."""
    penalty_updates: int = 0
    """Adaptive penalty changes (ADMM)."""
    best_iteration: int = 0
    """The iteration whose plan is returned (ADMM's best feasible repaired plan; 0: before
    any iteration, as a certified warm start or a trivial plan)."""

    @property
    def info(self) -> SolveInfo:
        """The solver's figures of this solve in one record (as OSQP's ``info``)."""
        return SolveInfo(self.status, self.iterations, self.primal_residual, self.dual_residual,
                         self.penalty_updates, self.setup_time_s, self.solve_time_s,
                         self.lower_bound_kg, self.duality_gap_kg, self.best_iteration)

    @property
    def success(self) -> bool:
        return self.status in USABLE

    @property
    def horizon(self) -> int:
        return len(self.battery_power_mw)


@dataclass(frozen=True)
class SolveInfo:
    """What a solve reports of itself besides its plan (``SolveResult.info``)."""

    status: SolverStatus
    iterations: int
    primal_residual: float
    dual_residual: float
    penalty_updates: int
    setup_time_s: float
    solve_time_s: float
    lower_bound_kg: float
    duality_gap_kg: float
    best_iteration: int
