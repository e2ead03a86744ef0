"""The regret of a flight whose plan was amended in flight: the fuel it burnt above the
clairvoyant flight, the same strategy flown on the final revision of the plan known from
take-off (the prediction model as plant)."""

from __future__ import annotations

from collections.abc import Sequence

from ..mpc import MpcSettings
from ..params import Scenario
from .amended_flight import RevisionRecord
from .closed_loop import ClosedLoopResult, fly


def clairvoyant(result: ClosedLoopResult,
                settings: MpcSettings | None = None) -> dict[str, float]:
    """The same strategy flown on ``result``'s final plan known from take-off (the prediction
    model as plant): ``clairvoyant_fuel_kg`` and the flight's ``regret_pct`` against it."""
    return clairvoyant_of(result.scenario, result.strategy, result.fuel_kg, settings)


def clairvoyant_of(scenario: Scenario, strategy: str, fuel_kg: float,
                   settings: MpcSettings | None = None) -> dict[str, float]:
    """A flight that burnt ``fuel_kg`` against ``strategy`` flown on ``scenario`` (its final
    plan) known from take-off: ``clairvoyant_fuel_kg`` and ``regret_pct``."""
    best = fly(scenario, strategy, settings)
    return {"clairvoyant_fuel_kg": best.fuel_kg, "regret_pct": regret_pct(fuel_kg, best.fuel_kg)}


def revision_lines(result: ClosedLoopResult,
                   figures: dict[str, float] | None = None) -> list[str]:
    """The revisions of a flight, one line each, then the clairvoyant's fuel and the regret."""
    return format_revisions(result.revisions, figures, result.scenario.flight_plan.revision)


def format_revisions(revisions: Sequence[RevisionRecord], figures: dict[str, float] | None,
                     final_revision: int) -> list[str]:
    """One line per revision (accepted or refused), then the clairvoyant's fuel and the regret
    against it (``figures``, when given) on revision ``final_revision``."""
    lines = []
    for r in revisions:
        if r.accepted:
            lines.append(f"revision {r.revision} from step {r.step} ({r.time_s:g} s): "
                         f"{r.amendment}; mission {r.mission_length_s:g} s, {r.n_steps} steps "
                         f"({r.carried_steps} of the rest carried over)")
        else:
            lines.append(f"refused at step {r.step} ({r.time_s:g} s): {r.amendment}: "
                         f"{r.refusal}: {r.reason}")
    if figures:
        lines.append(f"clairvoyant_fuel_kg {figures['clairvoyant_fuel_kg']:.3f} (the same "
                     f"planner on revision {final_revision} known from "
                     f"take-off); regret_pct {figures['regret_pct']:.4f}")
    return lines


def regret_pct(fuel_kg: float, clairvoyant_fuel_kg: float) -> float:
    """Fuel burnt above the clairvoyant flight's, in percent of it."""
    return 100.0 * (fuel_kg - clairvoyant_fuel_kg) / clairvoyant_fuel_kg


__all__ = ["clairvoyant", "clairvoyant_of", "format_revisions", "regret_pct", "revision_lines"]
