"""Offline closed loop: fly a whole mission with a planner deciding at every step."""

from __future__ import annotations

import csv
import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from ..estimation import Reported
from ..mission import Mission
from ..mpc import MpcSettings, ShrinkingHorizonMPC
from ..params import Scenario
from ..plant import Plant, PlantState, PredictionModelPlant
from ..result import PlanSource, SolveResult
from ..setpoint import Setpoint
from ..solvers.baselines import cdcs_plan, conventional_plan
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
    """``estimates``: with the MPC's estimator on, its estimate at each step (Estimate's
    fields) beside the plant's true mass and energy."""
    lowest_energy_mj: float = float("nan")
    """The lowest true battery energy of the flight (MJ per system)."""

    def records(self) -> list[dict[str, Any]]:
        return [asdict(s) for s in self.steps]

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
        }

    def write_json(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps({"summary": self.summary(), "steps": self.records()},
                                         indent=1), encoding="utf-8")


Planner = Callable[..., tuple[Setpoint, SolveResult, PlanSource, str]]
"""(k, mass, energy, reported=None) -> (setpoint, plan, its source, reason)."""


def make_planner(mission: Mission, strategy: str, settings: MpcSettings | None = None) -> Planner:
    """A function (k, mass, energy) -> (setpoint, plan, its source, reason) for a strategy."""
    if strategy in ("admm", "oracle", "constant_mass"):
        base = settings or MpcSettings()
        import dataclasses

        mpc = ShrinkingHorizonMPC(mission, dataclasses.replace(base, solver=strategy))

        def plan_mpc(k: int, m: float, e: float, reported: Reported | None = None
                     ) -> tuple[Setpoint, SolveResult, PlanSource, str]:
            d = mpc.step(k, m, e, reported)
            return d.setpoint, d.result, d.source, d.fallback_reason

        plan_mpc.mpc = mpc  # type: ignore[attr-defined]

        return plan_mpc
    if strategy in ("cdcs", "conventional"):
        policy = cdcs_plan if strategy == "cdcs" else conventional_plan

        def plan_policy(k: int, m: float, e: float, reported: Reported | None = None
                        ) -> tuple[Setpoint, SolveResult, PlanSource, str]:
            res = policy(mission.program_at(k, m, e))
            return Setpoint.from_result(res, k), res, PlanSource.SOLVER, ""

        return plan_policy
    raise ValueError(f"strategy={strategy!r}: must be one of {list(STRATEGIES)}")


def fly(scenario: Scenario, strategy: str = "admm", settings: MpcSettings | None = None,
        plant: Plant | None = None) -> ClosedLoopResult:
    """Fly the mission in closed loop: measure, plan, apply the first setpoint, repeat."""
    mission = Mission(scenario)
    plant = plant or PredictionModelPlant(mission)
    state = plant.reset()
    planner = make_planner(mission, strategy, settings)
    records: list[StepRecord] = []
    energies = [plant.true_state.energy_mj]
    flown: list[FlownStep] = []
    shortfall = 0.0
    reported = None
    mpc = getattr(planner, "mpc", None)
    estimates: list[dict[str, Any]] = []
    while not state.final:
        k = state.step
        setpoint, plan, source, reason = planner(k, state.mass_kg, state.energy_mj, reported)
        estimator = None if mpc is None else mpc.estimator
        if estimator is not None and estimator.estimate is not None:
            true = plant.true_state
            estimates.append({**asdict(estimator.estimate), "true_mass_kg": true.mass_kg,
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
    extra = {"estimates": estimates} if estimates else {}
    return ClosedLoopResult(scenario, strategy, records, plant.true_state, fuel,
                            margins.min_energy_margin_mj, margins.min_power_margin_mw,
                            float(shortfall), extra=extra, lowest_energy_mj=float(min(energies)))
