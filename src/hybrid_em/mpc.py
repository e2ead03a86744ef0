"""Shrinking-horizon MPC: at step k, solve (30) over the remaining N - k steps from the measured
(m, E) and apply the first element of the plan.

Defined behaviour when the solve does not give a usable plan: the previous plan, shifted by one
step and re-simulated from the measured state, is held (when it is still feasible); otherwise a
fallback solver (the oracle) is tried; otherwise the battery is left idle and the gas turbine
carries the demand. Each decision says where its plan came from (:class:`PlanSource`) and why;
its statuses stay the solvers' own. A plan that hit the iteration limit or the step's time
budget is used only when its repaired plan, re-simulated, keeps every bound.

State estimation (``estimator.enabled``, :mod:`hybrid_em.estimation`): each step's measured
mass and energy and what the plant reports of the step just flown go through a Kalman filter,
the plan starts from its estimate, the energy kept above E_low is k sigma_E of the estimate
at the last step whose battery power is free (besides ``energy_reserve_mj``), the battery
bound of every step after the first is ``estimator.bound_slack_mw`` lower
(:func:`bound_slack`), and with ``estimator.adapt`` the program's drag and fuel-map factors
are the filter's. A state below the planning floor (E_low + reserve) is planned, not refused
(:func:`recovery_floor`): where the first step can recharge the battery (a series generator
with power to spare), the floor is the state raised by RECOVERY_SHARE of that step's largest
recharge, so the plan climbs back towards the floor step by step, the rest of it least fuel;
where it cannot (a parallel motor that does not generate), the floor is the state itself, so
the plan spends no battery energy below it. Should the climbing plan not
solve, the state's own floor is solved; only a failing solve leaves the battery idle.

Output guard (:func:`output_problem`): the plan applied must be finite throughout and its first
step within the program's bounds (battery power, fuel rate); otherwise the safe default (battery
idle) replaces it, and should that break them too the decision is ``withheld``: nothing may be
published for it.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import battery
from .estimation import Estimate, EstimatorSettings, ModelBasis, Reported, StateEstimator
from .mission import Mission
from .params import ConfigError, from_mapping, load_yaml
from .planners import PLANNERS
from .program import HorizonProgram, ProgramError
from .result import PlanSource, SolveResult, SolverStatus
from .setpoint import Setpoint
from .solvers.admm import AdmmSettings, AdmmState, solve_admm_with_state
from .solvers.plan import (
    FEASIBILITY_TOL_KG_S,
    FEASIBILITY_TOL_MJ,
    FEASIBILITY_TOL_MW,
    bound_violations,
    make_result,
    repair_battery_plan,
)


@dataclass(frozen=True)
class MpcSettings:
    """How each step is planned."""

    solver: str = "admm"
    """'admm', 'oracle', or 'constant_mass' (ADMM on the program with the measured mass held
    constant over the horizon: the paper's constant-mass strategy)."""
    admm: AdmmSettings = field(default_factory=AdmmSettings)
    warm_start: bool = True
    fallback_solver: str = "oracle"
    """Tried when the primary solve is unusable; 'none' disables it."""
    accept_max_iterations: bool = True
    """Use a plan that hit the iteration limit when its repaired version is feasible."""
    energy_reserve_mj: float = 0.0
    """Plan against E_low + reserve (per system): a margin for measurement noise and model
    mismatch, so that the true energy stays above E_low when the measured one is off."""
    time_budget_s: float | None = None
    """Wall time per step (s, from the measured state to the decision) for the ADMM solve: when
    it runs out, the best feasible plan so far is applied (status time_limit, its gap
    reported), else the held plan, else the safe default (the fallback solver is not tried:
    the time is spent). None: no deadline. The oracle planner gets it as Clarabel's
    time_limit, which returns no plan: then the held plan or the safe default."""
    motor_bound_within_step: bool = False
    """The programs' propulsor bound (``battery_upper_bound: propulsor``) at the drive power's
    minimum over each step, its end taken as the next step's start (an aircraft whose drive
    power moves within a step, as the point-mass plant's does: P_c held above the end value
    would be spent for nothing); False: the drive power held over the step, as the program's
    own dynamics have it."""
    model_factors: tuple[float, float] = (1.0, 1.0)
    """The drag and fuel-map factors the programs are built with (:class:`ModelBasis`), unless
    the estimator adapts them: (1, 1) is the nominal model; a plant's true factors
    (1 + drag_error, 1 + fuel_map_error) plan with the true model."""
    estimator: EstimatorSettings = field(default_factory=EstimatorSettings)
    """State estimation and model adaptation (off by default: plan from the measurement)."""

    def __post_init__(self) -> None:
        if self.time_budget_s is not None and not (math.isfinite(self.time_budget_s)
                                                   and self.time_budget_s > 0):
            raise ValueError(f"mpc.time_budget_s={self.time_budget_s!r}: must be a finite "
                             "number > 0 (or null: no deadline)")
        factors = tuple(float(v) for v in self.model_factors)
        if len(factors) != 2 or not all(math.isfinite(v) and v > 0 for v in factors):
            raise ValueError(f"mpc.model_factors={self.model_factors!r}: must be two finite "
                             "numbers > 0 (drag, fuel map)")
        object.__setattr__(self, "model_factors", factors)
        if isinstance(self.estimator, Mapping):
            object.__setattr__(self, "estimator", EstimatorSettings(**self.estimator))
        if not (math.isfinite(self.energy_reserve_mj) and self.energy_reserve_mj >= 0):
            raise ValueError(f"mpc.energy_reserve_mj={self.energy_reserve_mj!r}: must be a "
                             "finite number >= 0")
        if self.solver not in PLANNERS:
            raise ValueError(f"mpc.solver={self.solver!r}: must be one of {list(PLANNERS)}")
        if self.fallback_solver not in ("oracle", "none"):
            raise ValueError(
                f"mpc.fallback_solver={self.fallback_solver!r}: must be 'oracle' or 'none'")


@dataclass(frozen=True)
class MpcDecision:
    """What the controller decided at one step."""

    step: int
    setpoint: Setpoint
    result: SolveResult
    """The plan over the remaining horizon (the one applied, after any fallback). A held or
    idle plan is no solver's: it carries the primary's status (why it is applied)."""
    primary: SolveResult
    """What the primary solver returned."""
    source: PlanSource = PlanSource.SOLVER
    """Where ``result`` came from."""
    fallback_reason: str = ""
    """Why the plan is not the primary solve's ('' when it is)."""
    wall_time_s: float = 0.0
    guard: str = ""
    """Why the output guard replaced the chosen plan by the safe default ('' if it did not)."""
    withheld: bool = False
    """The safe default breaks the guard too: no setpoint may be published for this step."""
    estimate: Estimate | None = None
    """The state estimate planned from (None: the measurement, no estimator)."""
    energy_floor_mj: float = float("nan")
    """The energy the plan kept above (E_low + reserve, or the state when below it)."""

    @property
    def fallback(self) -> bool:
        """Whether the applied plan is not this step's primary solve."""
        return self.source is not PlanSource.SOLVER


_PLAN_FIELDS = tuple(f.name for f in dataclasses.fields(SolveResult))


def output_problem(program: HorizonProgram, plan: SolveResult) -> str | None:
    """Why a plan may not be applied (the field and the rule), or None: every figure of it
    finite, and its first step's battery power and fuel rate within the program's bounds."""
    if plan.horizon != program.horizon:
        return f"horizon={plan.horizon}: must be the program's ({program.horizon})"
    values = [getattr(plan, name) for name in _PLAN_FIELDS]
    arrays = [v if v.ndim == 1 else v.reshape(-1) for v in values
              if isinstance(v, np.ndarray) and v.size]
    # One pass over every array at once; the field and entry named only when one fails.
    if arrays and not np.isfinite(np.concatenate(arrays)).all():
        for name, value in zip(_PLAN_FIELDS, values, strict=True):
            if isinstance(value, np.ndarray) and value.size and not np.isfinite(value).all():
                i = int(np.flatnonzero(~np.isfinite(value))[0])
                return f"{name}[{i}]={float(value.reshape(-1)[i])!r}: must be finite"
    b = program.bounds
    for name, value, lo, up, tol in (
            ("battery_power_mw", plan.battery_power_mw[0], b.battery_power_low_mw[0],
             b.battery_power_up_mw[0], FEASIBILITY_TOL_MW),
            ("fuel_rate_kg_s", plan.fuel_rate_kg_s[0], b.fuel_rate_low_kg_s[0],
             b.fuel_rate_up_kg_s[0], FEASIBILITY_TOL_KG_S)):
        if not float(lo) - tol <= float(value) <= float(up) + tol:
            return (f"{name}={float(value)!r}: must lie within the program's bounds "
                    f"[{float(lo):.6g}, {float(up):.6g}] at step {program.step_offset}")
    return None


def check_settings(mission: Mission, settings: MpcSettings) -> None:
    """The rules of settings that depend on the mission (ConfigError naming the key)."""
    lo, up = mission.scenario.battery.energy_bounds_mj
    if settings.energy_reserve_mj > up - lo:
        raise ConfigError(f"mpc.energy_reserve_mj={settings.energy_reserve_mj!r}: must not "
                          f"exceed the usable energy E_up - E_low ({up - lo:.6g} MJ)")


def constant_mass_program(program: HorizonProgram) -> HorizonProgram:
    """The program with the drive power frozen at the current mass (no mass dependence), its
    bounds the program's own (the propulsor bound's reachable masses are the real ones)."""
    from .aircraft import DrivePowerCoefficients

    n = program.horizon
    frozen = DrivePowerCoefficients(np.zeros(n), np.zeros(n), program.prior_drive_power_mw.copy())
    out = dataclasses.replace(program, drive=frozen, step_end_drive=None)
    return _sharing(out, bounds=program.bounds, bounds_rows=program.bounds_rows)


def load_mpc_settings(path: str | Path,
                      overrides: Mapping[str, Any] | None = None) -> MpcSettings:
    """MPC and ADMM settings from YAML (see config/solver.yaml), with ``overrides`` on top: keys
    as in the YAML, ``admm.<key>`` for the ADMM's; errors name the key."""
    data = load_yaml(path)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: must be a mapping of settings")
    for key, value in (overrides or {}).items():
        section, _, name = key.rpartition(".")
        target = data
        if section:
            sub = data.get(section)
            target = data[section] = dict(sub) if isinstance(sub, dict) else {}
        target[name] = value
    try:
        return from_mapping(MpcSettings, data, "mpc")
    except ConfigError:
        raise
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


class ShrinkingHorizonMPC:
    """The energy manager's control law (ROS-free)."""

    def __init__(self, mission: Mission, settings: MpcSettings | None = None) -> None:
        self.mission = mission
        self.settings = settings or MpcSettings()
        check_settings(mission, self.settings)
        self._basis: ModelBasis | None = None
        self._estimator: StateEstimator | None = None
        self.reset()
        self._prepare_tables()

    def _prepare_tables(self) -> None:
        """The mission's ADMM coefficient table, built once per mission (every step's program
        on the nominal model takes a cut of it): otherwise the first step's solve builds it
        (~40 us of Python) inside its solve_time_s."""
        nominal = self.settings.model_factors == (1.0, 1.0) \
            and not self.settings.motor_bound_within_step
        if self.settings.solver == "admm" and nominal:
            from .solvers.admm.model import model_of

            model_of(self.mission.program)

    @property
    def basis(self) -> ModelBasis:
        """The mission's programs for any model factors (built on first use)."""
        if self._basis is None:
            self._basis = ModelBasis(self.mission)
        return self._basis

    @property
    def estimator(self) -> StateEstimator | None:
        """The state estimator the settings ask for (None: plan from the measurement)."""
        cfg = self.settings.estimator
        if not cfg.enabled:
            return None
        if self._estimator is None or self._estimator.settings != cfg:
            self._estimator = StateEstimator(self.mission, cfg, self.basis)
        return self._estimator

    def reset(self) -> None:
        """Forget the last solve and plan (a new flight)."""
        if self._estimator is not None:
            self._estimator.reset()
        self._state: AdmmState | None = None
        self._last_plan: SolveResult | None = None
        """The last valid plan (None after an idle one): what is held."""
        self._last_plan_step: int | None = None
        self._last_step: int | None = None
        self._commanded: tuple[int, float] | None = None
        """The step and battery power of the last setpoint (the estimator's prediction)."""

    @property
    def has_warm_state(self) -> bool:
        """Whether the next ADMM solve can start from the last one's state."""
        return self._state is not None

    @property
    def n_steps(self) -> int:
        return self.mission.n_steps

    def step(self, k: int, mass_kg: float, energy_mj: float,
             reported: Reported | None = None) -> MpcDecision:
        """Plan from the measured state at step k and return the first setpoint.

        ``reported``: what the plant reports of step k - 1 (the estimator's prediction; None:
        not known)."""
        t0 = time.perf_counter()
        if not (math.isfinite(mass_kg) and math.isfinite(energy_mj)):
            raise ValueError(f"measured state (mass_kg={mass_kg}, energy_mj={energy_mj}): "
                             "must be finite")
        reserve = self.settings.energy_reserve_mj
        drag, fuel = self.settings.model_factors
        estimate = None
        estimator = self.estimator
        if estimator is not None:
            commanded = self._commanded[1] if self._commanded is not None \
                and self._commanded[0] == k - 1 else None
            estimate = estimator.update(k, mass_kg, energy_mj, reported, commanded)
            mass_kg = estimate.mass_kg
            energy_mj = min(max(estimate.energy_mj, 0.0),
                            self.mission.scenario.battery.capacity_mj)
            if estimator.settings.adapt:
                drag = round(max(estimate.drag_factor - estimator.settings.drag_factor_offset,
                                 0.5), 4)
                fuel = round(estimate.fuel_factor, 4)
        within = self.settings.motor_bound_within_step
        if (drag, fuel, within) == (1.0, 1.0, False):
            program = self.mission.program_at(k, mass_kg, energy_mj)
        else:
            program = self.basis.program_at(k, mass_kg, energy_mj, drag, fuel, within)
        if estimator is not None:
            reserve += estimator.reserve_mj(last_spending_step(program))
            slack = estimator.settings.bound_slack_mw
            if slack > 0.0 and program.horizon > 1:
                program = bound_slack(program, slack)
        lo, up = program.energy_bounds_mj
        floor = min(lo + reserve, up)
        below = energy_mj < floor
        if below:
            floor = recovery_floor(program, energy_mj, floor)
        unfloored = program
        if floor != lo:
            program = _sharing(program, energy_bounds_mj=(floor, up))
        planned = constant_mass_program(program) if self.settings.solver == "constant_mass" \
            else program
        budget = self.settings.time_budget_s
        primary = self._solve(planned, k, None if budget is None else t0 + budget)
        if below and floor > energy_mj and not primary.success:
            # No plan climbs back this fast: the state's own floor.
            floor = energy_mj
            program = _sharing(unfloored, energy_bounds_mj=(floor, up))
            planned = constant_mass_program(program) if self.settings.solver == \
                "constant_mass" else program
            primary = self._solve(planned, k, None if budget is None else t0 + budget)
        if planned is not program and primary.success:
            # The constant-mass plan's battery powers, flown on the true (variable-mass) model.
            primary = make_result(program, primary.solver, primary.status, primary.message,
                                  primary.battery_power_mw, iterations=primary.iterations,
                                  primal_residual=primary.primal_residual,
                                  dual_residual=primary.dual_residual,
                                  solve_time_s=primary.solve_time_s)
        chosen, source, reason = self._choose(program, primary, k)
        guard = output_problem(program, chosen)
        withheld = False
        if guard is not None:
            if source is not PlanSource.IDLE:
                chosen = battery_idle_result(program, f"output guard: {guard}", primary.status)
                source = PlanSource.IDLE
                reason = (f"{reason}; " if reason else "") + \
                    f"output guard: {guard}; battery idle, gas turbine alone"
            again = output_problem(program, chosen)
            if again is not None:
                withheld = True
                reason += f"; not published: the safe default breaks the guard too ({again})"
        # Valid to hold later: anything _choose returned but the safe default (a solver's plan
        # is usable, or limited and checked feasible; a held one was re-checked).
        valid = guard is None and source is not PlanSource.IDLE
        self._last_plan, self._last_plan_step = (chosen, k) if valid else (None, None)
        self._last_step = k
        setpoint = Setpoint.from_result(chosen, k)
        self._commanded = None if withheld else (k, float(setpoint.battery_power_mw))
        return MpcDecision(k, setpoint, chosen, primary, source=source, fallback_reason=reason,
                           wall_time_s=time.perf_counter() - t0, guard=guard or "",
                           withheld=withheld, estimate=estimate, energy_floor_mj=floor)

    def plan_for(self, k: int) -> SolveResult | None:
        """The last valid plan as seen from step k (its first ``k - step`` steps dropped), or
        None if there is none or it does not reach step k; not re-simulated."""
        plan, at = self._last_plan, self._last_plan_step
        if plan is None or at is None or not 0 <= k - at < plan.horizon:
            return None
        return plan_tail(plan, k - at)

    def replace_mission(self, mission: Mission, old_steps: np.ndarray | None = None) -> None:
        """Plan the rest of the flight on an amended mission (a new revision of the flight
        plan, longer or shorter) from the next step on, same sample interval.

        ``old_steps``: for each step of ``mission``, the step of the current one flown the same
        way, or -1 (:func:`hybrid_em.retiming.step_correspondence`); the warm start is carried
        over onto the new steps by it (:func:`hybrid_em.retiming.carry_state`), or dropped when
        None. The held plan is dropped: it was planned on the old revision."""
        from .retiming import carry_state

        if mission.delta != self.mission.delta:
            raise ValueError(f"sample_interval_s={mission.delta!r}: must stay "
                             f"{self.mission.delta!r} through an amendment")
        check_settings(mission, self.settings)
        if old_steps is not None and len(old_steps) != mission.n_steps:
            raise ValueError(f"old_steps: {len(old_steps)} entries, must be one per step of "
                             f"the new mission ({mission.n_steps})")
        if (self._state is not None and self._last_step is not None and old_steps is not None
                and self._last_step < mission.n_steps):
            self._state = carry_state(self._state, self._last_step, old_steps)
        else:
            self._state = None
        self._last_plan, self._last_plan_step = None, None
        self.mission = mission
        self._prepare_tables()

    # ------------------------------------------------------------------ internals

    def _solve(self, program: HorizonProgram, k: int, deadline: float | None) -> SolveResult:
        if self.settings.solver == "oracle":
            from .solvers.oracle import solve_oracle

            if deadline is None:
                return solve_oracle(program)
            # Clarabel's own limit (it returns no plan when it hits it).
            return solve_oracle(program, "CLARABEL",
                                time_limit=max(deadline - time.perf_counter(), 1e-6))
        warm = None
        if self.settings.warm_start and self._state is not None and self._last_step is not None:
            shift = k - self._last_step
            if shift >= 1 and len(self._state.pb) - shift == program.horizon:
                warm = self._state.shifted(shift)
        outcome = solve_admm_with_state(program, self.settings.admm, warm, deadline)
        self._state = outcome.state
        return outcome.result

    def _choose(self, program: HorizonProgram, primary: SolveResult,
                k: int) -> tuple[SolveResult, PlanSource, str]:
        if primary.success:
            return primary, PlanSource.SOLVER, ""
        why = f"{primary.solver} {primary.status.label}: {primary.message}"
        limited = primary.status == SolverStatus.TIME_LIMIT or (
            primary.status == SolverStatus.MAX_ITERATIONS and self.settings.accept_max_iterations)
        if limited and primary.horizon == program.horizon:
            broken = self._iteration_limited_problem(program, primary)
            if broken is None:
                return primary, PlanSource.SOLVER, ""
            why += f"; its repaired plan is not applied ({broken})"
        held = self._held_plan(program, k, primary.status)
        if held is not None:
            return held, PlanSource.HELD, f"{why}; holding the previous plan"
        if (self.settings.fallback_solver == "oracle" and not primary.solver.startswith("oracle")
                and primary.status != SolverStatus.TIME_LIMIT):
            from .solvers.fallback import solve_fallback  # the oracle's program, no CVXPY

            alt = solve_fallback(program)
            if alt.success:
                return alt, PlanSource.FALLBACK, f"{why}; fell back to {alt.solver}"
        idle = battery_idle_result(program, why, primary.status)
        return idle, PlanSource.IDLE, f"{why}; battery idle, gas turbine alone"

    @staticmethod
    def _iteration_limited_problem(program: HorizonProgram, plan: SolveResult) -> str | None:
        """Why an iteration- or time-limited plan may not be applied (None: it may): its own
        figures, which every solver's result re-simulates from its battery plan, must be finite
        and within every bound. O(N) NumPy: re-simulating here again cost ~10 ms a step."""
        b = program.bounds
        lo, up = program.energy_bounds_mj
        for name, what, value, low, high, tol in (
                ("battery_power_mw", "battery power", plan.battery_power_mw,
                 b.battery_power_low_mw, b.battery_power_up_mw, FEASIBILITY_TOL_MW),
                ("fuel_rate_kg_s", "fuel rate", plan.fuel_rate_kg_s, b.fuel_rate_low_kg_s,
                 b.fuel_rate_up_kg_s, FEASIBILITY_TOL_KG_S),
                ("energy_mj", "energy", plan.energy_mj, lo, up, FEASIBILITY_TOL_MJ),
                ("mass_kg", "mass", plan.mass_kg, 0.0, np.inf, 0.0)):
            if value.shape != (program.horizon,) or not np.all(np.isfinite(value)):
                return f"{name}: not finite, or not one per step"
            below, above = low - tol - value, value - high - tol
            excess = np.maximum(below, above)
            if np.any(excess > 0):
                i = int(np.argmax(excess))
                side = "below" if below[i] > 0 else "above"
                return (f"breaks a bound after re-simulation: {what} {side} its bound by "
                        f"{float(excess[i]):.3g} ({name}[{i}]={float(value[i])!r})")
        return None

    def _held_plan(self, program: HorizonProgram, k: int,
                   status: SolverStatus) -> SolveResult | None:
        """The last valid plan from step k, repaired and re-simulated from the measured state;
        None unless it covers exactly the remaining horizon and stays within every bound."""
        tail, at = self.plan_for(k), self._last_plan_step
        if tail is None or at is None or k == at or tail.horizon != program.horizon:
            return None
        traj = program.simulate(repair_battery_plan(program, tail.battery_power_mw))
        if bound_violations(traj):
            return None
        return make_result(program, "held-plan", status, f"previous plan shifted by {k - at}",
                           traj.battery_power_mw, trajectory=traj)


RECOVERY_SHARE = 0.5
"""The share of the first step's largest recharge a state below the planning floor is asked to
climb by (the rest is room for the fuel-rate bound and the later steps)."""


def recovery_floor(program: HorizonProgram, energy_mj: float, floor_mj: float) -> float:
    """The energy floor to plan a state below ``floor_mj`` with: the state raised by
    RECOVERY_SHARE of the largest recharge its first step allows (series: the generator at its
    maximum against the motor's demand at the prior drive power; a fixed windmilling step: its
    fixed power), at most ``floor_mj``; the state itself where the step cannot recharge."""
    b = program.bounds
    pb_min = float(b.battery_power_low_mw[0])
    if program.architecture == "series" and not bool(b.fixed[0]):
        u, r = program.voltage_v, program.resistance_ohm
        motor = program.motor_map
        drive = max(float(program.prior_drive_power_mw[0]), 0.0)
        c0, c1, c2 = (float(np.asarray(c)[0]) for c in (motor.c0, motor.c1, motor.c2))
        demand = c0 + (c1 + c2 * drive) * drive
        gen_up = float(program.generator_map.inverse(program.gas_turbine_power_bounds_mw[1]))
        pb_min = max(pb_min, float(battery.chemical_power_mw(demand - gen_up, u, r)))
    if pb_min >= 0.0:
        return energy_mj
    return min(floor_mj, energy_mj - RECOVERY_SHARE * program.delta * pb_min)


SPENDING_TOL_MW = 1e-6
"""A battery power range narrower than this (MW) is taken as fixed."""


def last_spending_step(program: HorizonProgram) -> int:
    """The last step of the program (counted from its first) whose battery power is free (its
    upper bound above its lower one): the last decision that can still spend energy; 0 when
    there is none."""
    b = program.bounds
    free = np.flatnonzero(b.battery_power_up_mw > b.battery_power_low_mw + SPENDING_TOL_MW)
    return int(free[-1]) if free.size else 0


def bound_slack(program: HorizonProgram, slack_mw: float) -> HorizonProgram:
    """The program with the battery power's upper bound of every step but the first
    ``slack_mw`` lower (never below its lower bound): a plan that spends at the bound over the
    steps to come leaves room in them for energy the estimate reveals later, which the next
    decisions, given the full bound of their own step, can still spend."""
    b = program.bounds
    up = b.battery_power_up_mw.copy()
    up[1:] = np.maximum(up[1:] - slack_mw, b.battery_power_low_mw[1:])
    rows = np.array(program.bounds_rows, dtype=float)
    rows[3] = up
    return _sharing(program, bounds=dataclasses.replace(b, battery_power_up_mw=up),
                    bounds_rows=rows)


def _sharing(program: HorizonProgram, **values: Any) -> HorizonProgram:
    """The program with ``values`` replaced (fields or caches that the rest do not depend
    on: the energy bounds, the battery-power bounds), every other cache shared (the tail's
    origin and the ADMM's tables, which a dataclasses.replace would rebuild)."""
    out = object.__new__(HorizonProgram)
    out.__dict__.update(program.__dict__)
    out.__dict__.update(values)
    return out


def plan_tail(plan: SolveResult, shift: int) -> SolveResult:
    """A plan with its first ``shift`` steps dropped (as seen ``shift`` steps later); its fuel
    is then unknown (NaN), the dropped steps' fuel being part of it."""
    if shift == 0:
        return plan
    cut = {f.name: getattr(plan, f.name)[shift:] for f in dataclasses.fields(plan)
           if isinstance(getattr(plan, f.name), np.ndarray)
           and len(getattr(plan, f.name)) == plan.horizon}
    return dataclasses.replace(plan, fuel_kg=float("nan"), **cut)


def battery_idle_result(program: HorizonProgram, why: str,
                        status: SolverStatus = SolverStatus.ERROR) -> SolveResult:
    """The safe default: the battery at its lowest allowed power, the gas turbine the rest.
    It is no solver's plan: ``status`` is that of the failed solve it replaces."""
    pb = np.clip(np.zeros(program.horizon), program.bounds.battery_power_low_mw,
                 program.bounds.battery_power_up_mw)
    return make_result(program, "battery-idle", status, f"safe default ({why})", pb)


__all__ = ["MpcSettings", "MpcDecision", "ShrinkingHorizonMPC", "check_settings",
           "constant_mass_program", "output_problem", "recovery_floor", "RECOVERY_SHARE",
           "bound_slack", "last_spending_step", "SPENDING_TOL_MW",
           "battery_idle_result", "plan_tail", "load_mpc_settings", "PlanSource", "ProgramError"]
