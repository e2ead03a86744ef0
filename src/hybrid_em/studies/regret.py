"""The regret of a flight whose plan was amended in flight: the fuel it burnt above the
clairvoyant flight, the same strategy flown on the final revision of the plan known from
take-off (the prediction model as plant)."""

from __future__ import annotations

from ..mpc import MpcSettings
from .closed_loop import ClosedLoopResult, fly


def clairvoyant(result: ClosedLoopResult,
                settings: MpcSettings | None = None) -> dict[str, float]:
    """The same strategy flown on ``result``'s final plan known from take-off (the prediction
    model as plant): ``clairvoyant_fuel_kg`` and the flight's ``regret_pct`` against it."""
    best = fly(result.scenario, result.strategy, settings)
    return {"clairvoyant_fuel_kg": best.fuel_kg,
            "regret_pct": regret_pct(result.fuel_kg, best.fuel_kg)}


def revision_lines(result: ClosedLoopResult,
                   figures: dict[str, float] | None = None) -> list[str]:
    """The revisions of a flight, one line each, then the clairvoyant's fuel and the regret."""
    lines = []
    for r in result.revisions:
        if r.accepted:
            lines.append(f"revision {r.revision} from step {r.step} ({r.time_s:g} s): "
                         f"{r.amendment}; mission {r.mission_length_s:g} s, {r.n_steps} steps "
                         f"({r.carried_steps} of the rest carried over)")
        else:
            lines.append(f"refused at step {r.step} ({r.time_s:g} s): {r.amendment}: "
                         f"{r.refusal}: {r.reason}")
    if figures:
        lines.append(f"clairvoyant_fuel_kg {figures['clairvoyant_fuel_kg']:.3f} (the same "
                     f"planner on revision {result.scenario.flight_plan.revision} known from "
                     f"take-off); regret_pct {figures['regret_pct']:.4f}")
    return lines


def regret_pct(fuel_kg: float, clairvoyant_fuel_kg: float) -> float:
    """Fuel burnt above the clairvoyant flight's, in percent of it."""
    return 100.0 * (fuel_kg - clairvoyant_fuel_kg) / clairvoyant_fuel_kg


__all__ = ["clairvoyant", "regret_pct", "revision_lines"]
