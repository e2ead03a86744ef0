"""Amendments flown in an offline closed loop.

An amendment arriving at ``at_s`` takes effect at the first step boundary at or after it (the
plant switches guidance there, the planner replans the rest of the flight from the measured
state); its change of the plan starts at that boundary (:mod:`.regret` compares the flight
with the clairvoyant one).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ..amendments import Amendment, AmendmentRefused, apply
from ..mission import Mission
from ..plant import Plant, PlantState
from ..plant.switching import switch_mission
from ..retiming import step_correspondence

#: An amendment arriving this close before a step boundary is taken at it (s).
ARRIVAL_TOL_S = 1e-6


@dataclass(frozen=True)
class RevisionRecord:
    """What became of one amendment in flight."""

    amendment: str
    """The amendment as given (Hold.describe, ...)."""
    at_s: float
    """When it arrived (its ``at_s``)."""
    step: int
    """The step boundary it took effect at (or was refused at)."""
    time_s: float
    accepted: bool
    revision: int
    """The plan's revision from then on (unchanged when refused)."""
    mission_length_s: float
    """The flight time of the plan from then on."""
    n_steps: int
    reason: str = ""
    """Why it was refused ('' when accepted)."""
    refusal: str = ""
    """The kind of refusal: 'past', 'malformed' or 'unflyable' ('' when accepted)."""
    carried_steps: int = 0
    """Steps of the rest of the flight whose plan was carried over (unchanged by it)."""


class Replanner(Protocol):
    def replace_mission(self, mission: Mission, old_steps: Any = None) -> None: ...


class AmendmentQueue:
    """The amendments of a flight in order of arrival (stable for equal times)."""

    def __init__(self, amendments: Iterable[Amendment]) -> None:
        self.pending = sorted(amendments, key=lambda a: a.at_s)

    def due(self, time_s: float) -> list[Amendment]:
        """The amendments arrived by ``time_s`` (a step boundary), removed from the queue."""
        out = []
        while self.pending and self.pending[0].at_s <= time_s + ARRIVAL_TOL_S:
            out.append(self.pending.pop(0))
        return out


def amend_in_flight(mission: Mission, amendment: Amendment, state: PlantState, plant: Plant,
                    planner: Replanner) -> tuple[Mission, RevisionRecord]:
    """Apply ``amendment`` at the step boundary of ``state``: the amended mission (the plant
    and the planner switched to it) and its record; a refused one leaves all as it was."""
    plan = mission.scenario.flight_plan
    anchored = dataclasses.replace(amendment, at_s=max(amendment.at_s, state.time_s))
    try:
        new_plan = apply(plan, anchored, state.time_s, mission.scenario, state.mass_kg,
                         state.energy_mj)
    except AmendmentRefused as exc:
        return mission, RevisionRecord(
            amendment.describe(), amendment.at_s, state.step, state.time_s, False,
            plan.revision, plan.duration_s, mission.n_steps, exc.reason, exc.kind)
    new = Mission(mission.scenario.replace(flight_plan=new_plan))
    old_steps = step_correspondence(mission, new, anchored)
    planner.replace_mission(new, old_steps)
    switch_mission(plant, new)
    carried = int(np.count_nonzero(old_steps[state.step:] >= 0))
    return new, RevisionRecord(amendment.describe(), amendment.at_s, state.step, state.time_s,
                               True, new_plan.revision, new_plan.duration_s, new.n_steps,
                               carried_steps=carried)


__all__ = ["AmendmentQueue", "RevisionRecord", "amend_in_flight"]
