"""Offline closed loop: fly a whole mission with a planner deciding at every step."""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any

from ..amendments import Amendment
from ..estimation import Reported
from ..mission import Mission
from ..mpc import MpcSettings, ShrinkingHorizonMPC
from ..params import Scenario
from ..plant import Plant, PlantState, PredictionModelPlant
from ..result import PlanSource, SolveResult
from ..setpoint import Setpoint
from ..solvers.baselines import cdcs_plan, conventional_plan
from .amended_flight import AmendmentQueue, RevisionRecord, amend_in_flight
from .margins import FlownStep, flight_margins

STRATEGIES = ("admm", "oracle", "constant_mass", "cdcs", "conventional")


@dataclass(frozen=True)
class StepRecord:
    """One step of a closed-loop flight: the state at its start and what was applied."""

    step: int
    time_s: float
    mass_kg: float
    energy_mj: float
    # The powers applied over the step, per system, in the order the power flows.
    drive_power_mw: float
    gas_turbine_power_mw: float
    motor_power_mw: float
    generator_power_mw: float
    battery_output_power_mw: float
    battery_power_mw: float
    fuel_rate_kg_s: float
    solver: str
    status: str
    """The status of the applied plan's solve (a held or idle plan: the failed primary's)."""
    source: str
    """Where the applied plan came from (hybrid_em.result.PlanSource, lower case)."""
    iterations: int
    solve_time_s: float
    predicted_fuel_kg: float
    fallback: bool
    fallback_reason: str


@dataclass(frozen=True)
class ClosedLoopResult:
    scenario: Scenario
    strategy: str
    steps: list[StepRecord]
    final_state: PlantState
    """The plant's true state at the end of the flight."""
    fuel_kg: float
    """Fuel burnt, from the plant's true state (a noisy plant's measured one is what the
    controller saw, in the records)."""
    min_energy_margin_mj: float
    """Smallest distance of the true energy to its bounds over the flight (negative:
    violated)."""
    min_power_margin_mw: float
    """Smallest distance of the applied battery power to its bounds (negative: violated)."""
    max_shortfall_mw: float
    extra: dict[str, Any] = field(default_factory=dict)
    """Figures added to the summary (e.g. the clairvoyant flight's fuel and the regret)."""
    lowest_energy_mj: float = float("nan")
    """The lowest true battery energy of the flight (MJ per system)."""
    revisions: tuple[RevisionRecord, ...] = ()
    """The amendments of the flight plan in flight, accepted or refused, in order."""
    solver_load_s: float = 0.0
    """Loading the strategy's solver before the first step (``load_solver``): outside every
    step's ``solve_time_s``."""
    estimates: list[dict[str, Any]] = field(default_factory=list)
    """With the MPC's estimator on, its estimate at each step (Estimate's fields) beside the
    plant's true mass and energy."""

    def records(self) -> list[dict[str, Any]]:
        # A StepRecord's fields are scalars: a flat dict is asdict's result without its deep
        # copy (a tenth of a short flight's CPU).
        names = _STEP_FIELDS
        return [{name: getattr(s, name) for name in names} for s in self.steps]

    def write_csv(self, path: str | Path) -> None:
        rows = self.records()
        with Path(path).open("w", newline="", encoding="utf-8") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)

    def summary(self) -> dict[str, Any]:
        iters = [s.iterations for s in self.steps]
        times = [s.solve_time_s for s in self.steps]
        return {
            "scenario": self.scenario.name, "architecture": self.scenario.architecture,
            "strategy": self.strategy, "sample_interval_s": self.scenario.sample_interval_s,
            "fuel_burnt_kg": self.fuel_kg, "final_energy_mj": self.final_state.energy_mj,
            "final_mass_kg": self.final_state.mass_kg,
            "min_energy_margin_mj": self.min_energy_margin_mj,
            "min_power_margin_mw": self.min_power_margin_mw,
            "max_demand_shortfall_mw": self.max_shortfall_mw,
            "solver_iterations_total": int(sum(iters)), "solver_iterations_max": int(max(iters)),
            "solve_time_total_s": float(sum(times)), "solve_time_max_s": float(max(times)),
            "fallbacks": int(sum(s.fallback for s in self.steps)),
            "solver_load_s": self.solver_load_s,
            "plan_id": self.scenario.flight_plan.plan_id,
            "plan_revision": self.scenario.flight_plan.revision,
            "mission_length_s": self.scenario.flight_plan.duration_s,
            **({"revisions": [asdict(r) for r in self.revisions]} if self.revisions else {}),
            # The flown plan's amendments, in the order applied: what a report needs to rebuild
            # the plan of an amended flight (the revisions above say when each was accepted).
            **({"plan_changes": [asdict(c) for c in self.scenario.flight_plan.changes]}
               if self.scenario.flight_plan.changes else {}),
            **self.extra,
        }

    def write_json(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps({"summary": self.summary(), "steps": self.records()},
                                         indent=1), encoding="utf-8")


_STEP_FIELDS = tuple(f.name for f in fields(StepRecord))


Planner = Callable[..., tuple[Setpoint, SolveResult, PlanSource, str]]
"""(k, mass, energy, reported=None) -> (setpoint, plan, its source, reason)."""


class StepPlanner:
    """A strategy deciding at every step: called with (k, mass, energy, reported=None), it
    returns (setpoint, plan, its source, reason); :meth:`replace_mission` moves it onto an
    amended mission."""

    def __init__(self, mission: Mission, strategy: str,
                 settings: MpcSettings | None = None) -> None:
        self.mission = mission
        self.mpc: ShrinkingHorizonMPC | None = None
        if strategy in ("admm", "oracle", "constant_mass"):
            import dataclasses

            base = settings or MpcSettings()
            self.mpc = ShrinkingHorizonMPC(mission, dataclasses.replace(base, solver=strategy))
        elif strategy not in ("cdcs", "conventional"):
            raise ValueError(f"strategy={strategy!r}: must be one of {list(STRATEGIES)}")
        self.policy = cdcs_plan if strategy == "cdcs" else conventional_plan

    def __call__(self, k: int, m: float, e: float, reported: Reported | None = None
                 ) -> tuple[Setpoint, SolveResult, PlanSource, str]:
        if self.mpc is not None:
            d = self.mpc.step(k, m, e, reported)
            return d.setpoint, d.result, d.source, d.fallback_reason
        res = self.policy(self.mission.program_at(k, m, e))
        return Setpoint.from_result(res, k), res, PlanSource.SOLVER, ""

    def replace_mission(self, mission: Mission, old_steps: Any = None) -> None:
        """Plan on ``mission`` from the next step (ShrinkingHorizonMPC.replace_mission)."""
        if self.mpc is not None:
            self.mpc.replace_mission(mission, old_steps)
        self.mission = mission


def make_planner(mission: Mission, strategy: str,
                 settings: MpcSettings | None = None) -> StepPlanner:
    """A function (k, mass, energy) -> (setpoint, plan, its source, reason) for a strategy."""
    return StepPlanner(mission, strategy, settings)


_LOADED: set[str] = set()
"""The strategies whose solvers this process has loaded (a later flight loads nothing)."""


def load_solver(strategy: str, settings: MpcSettings | None = None) -> float:
    """Load what the strategy's MPC steps need, before any of them is timed; returns the seconds.

    ADMM (``admm``, ``constant_mass``): the kernel's cached specialisations
    (``compile_kernel``); then, for the MPC strategies, two steps of the same MPC on a 6-step
    mission (CVXPY and Clarabel for ``oracle``; the warm start and its certificate for ADMM).
    Without this the first step's ``solve_time_s`` would include the load (~0.1 s for the
    kernel, ~1 s for CVXPY). Once per process and strategy: later calls return 0.
    """
    if strategy in _LOADED:
        return 0.0
    t0 = time.perf_counter()
    if strategy in ("admm", "constant_mass"):
        from ..solvers.admm import compile_kernel
        compile_kernel()
    if strategy in ("admm", "oracle", "constant_mass"):
        small = Mission(Scenario(sample_interval_s=600.0))
        planner = make_planner(small, strategy, settings)
        p = small.program
        _, plan, _, _ = planner(0, p.initial_mass_kg, p.initial_energy_mj)
        if plan.horizon == p.horizon:
            planner(1, float(plan.mass_kg[1]), float(plan.energy_mj[0]))
    _LOADED.add(strategy)
    return time.perf_counter() - t0


def fly(scenario: Scenario, strategy: str = "admm", settings: MpcSettings | None = None,
        plant: Plant | None = None,
        amendments: Sequence[Amendment] = ()) -> ClosedLoopResult:
    """Fly the mission in closed loop: measure, plan, apply the first setpoint, repeat.

    ``amendments`` change the flight plan in flight, each at the first step boundary at or
    after its time (studies.amended_flight); the result's scenario is the final revision's."""
    # The plant's mission where it flies this scenario (one set of tables for both).
    mission = plant.mission if plant is not None and plant.mission.scenario is scenario \
        else Mission(scenario)
    plant = plant or PredictionModelPlant(mission)
    state = plant.reset()
    planner = make_planner(mission, strategy, settings)
    queue = AmendmentQueue(amendments)
    revisions: list[RevisionRecord] = []
    load_s = load_solver(strategy, settings)
    records: list[StepRecord] = []
    energies = [plant.true_state.energy_mj]
    flown: list[FlownStep] = []
    shortfall = 0.0
    reported = None
    mpc = getattr(planner, "mpc", None)
    estimates: list[dict[str, Any]] = []
    while not state.final:
        for amendment in queue.due(state.time_s):
            mission, revision = amend_in_flight(mission, amendment, state, plant, planner)
            revisions.append(revision)
        state = plant.state
        if state.final:
            break
        k = state.step
        setpoint, plan, source, reason = planner(k, state.mass_kg, state.energy_mj, reported)
        estimator = None if mpc is None else mpc.estimator
        if estimator is not None and estimator.estimate is not None:
            true = plant.true_state
            estimates.append({**_flat(estimator.estimate), "true_mass_kg": true.mass_kg,
                              "true_energy_mj": true.energy_mj})
        nxt = plant.advance(setpoint)
        flown.append(FlownStep(k, state.mass_kg, state.energy_mj, nxt.battery_power_mw))
        records.append(StepRecord(
            step=k, time_s=state.time_s, mass_kg=state.mass_kg, energy_mj=state.energy_mj,
            drive_power_mw=nxt.drive_power_mw, battery_power_mw=nxt.battery_power_mw,
            battery_output_power_mw=nxt.battery_output_power_mw,
            gas_turbine_power_mw=nxt.gas_turbine_power_mw, motor_power_mw=nxt.motor_power_mw,
            generator_power_mw=nxt.generator_power_mw, fuel_rate_kg_s=nxt.fuel_rate_kg_s,
            solver=plan.solver, status=plan.status.label, source=source.label,
            iterations=plan.iterations, solve_time_s=plan.solve_time_s,
            predicted_fuel_kg=plan.fuel_kg, fallback=source is not PlanSource.SOLVER,
            fallback_reason=reason))
        energies.append(plant.true_state.energy_mj)
        shortfall = max(shortfall, nxt.demand_shortfall_mw)
        reported = Reported(nxt.battery_power_mw, nxt.fuel_rate_kg_s, nxt.drive_power_mw,
                            nxt.gas_turbine_power_mw)
        state = nxt
    fuel = scenario.aircraft.initial_mass_kg - plant.true_state.mass_kg
    margins = flight_margins(mission, energies, flown)
    return ClosedLoopResult(mission.scenario, strategy, records, plant.true_state, fuel,
                            margins.min_energy_margin_mj, margins.min_power_margin_mw,
                            float(shortfall), lowest_energy_mj=float(min(energies)),
                            revisions=tuple(revisions), solver_load_s=load_s,
                            estimates=estimates)


def _flat(record: Any) -> dict[str, Any]:
    """A dataclass of scalars and tuples of them as a dict: asdict's result without its deep
    copy (immutable values need none); asdict for one that holds anything else."""
    names = _NAMES.get(type(record))
    if names is None:
        names = _NAMES[type(record)] = tuple(f.name for f in fields(record))
    out = {name: getattr(record, name) for name in names}
    return out if all(_immutable(v) for v in out.values()) else asdict(record)


_NAMES: dict[type, tuple[str, ...]] = {}
"""The field names of each dataclass _flat has seen."""


_SCALARS = frozenset((float, int, str, bool, type(None)))


def _immutable(value: Any) -> bool:
    kind = type(value)
    if kind in _SCALARS:
        return True
    if kind is tuple:
        return all(type(v) in _SCALARS or _immutable(v) for v in value)
    if isinstance(value, tuple):
        return all(_immutable(v) for v in value)
    return isinstance(value, (int, float, str, bool, type(None))) and not is_dataclass(value)
