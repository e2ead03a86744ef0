"""Amendments flown in an offline closed loop.

An amendment arriving at ``at_s`` takes effect at the first step boundary at or after it (the
plant switches guidance there, the planner replans the rest of the flight from the measured
state); its change of the plan starts at that boundary (:mod:`.regret` compares the flight
with the clairvoyant one). :func:`arrival_steps` says which boundary each amendment of a flight
is due at, so that a flight over ROS can take each at the same boundary (``flight --amend``);
:func:`revision_record` is what became of one, offline or in that flight.
"""

from __future__ import annotations

import dataclasses
import math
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


def arrival_step(at_s: float, delta_s: float) -> int:
    """The step boundary an amendment arriving at ``at_s`` is due at: the first at or after it
    (within ARRIVAL_TOL_S), as :meth:`AmendmentQueue.due` takes it."""
    return max(0, math.ceil((at_s - ARRIVAL_TOL_S) / delta_s))


def arrival_steps(amendments: Iterable[Amendment], delta_s: float
                  ) -> list[tuple[int, tuple[Amendment, ...]]]:
    """The amendments of a flight grouped by the step boundary they are due at, in the order
    of :class:`AmendmentQueue` (by arrival, stable for equal times)."""
    out: list[tuple[int, tuple[Amendment, ...]]] = []
    for amendment in AmendmentQueue(amendments).pending:
        k = arrival_step(amendment.at_s, delta_s)
        if out and out[-1][0] == k:
            out[-1] = (k, (*out[-1][1], amendment))
        else:
            out.append((k, (amendment,)))
    return out


def anchored(amendment: Amendment, time_s: float) -> Amendment:
    """``amendment`` started at the step boundary ``time_s`` it is taken at, if later."""
    return dataclasses.replace(amendment, at_s=max(amendment.at_s, time_s))


def revision_record(mission: Mission, amendment: Amendment, step: int,
                    new: Mission | None = None,
                    refused: AmendmentRefused | None = None) -> RevisionRecord:
    """What became of ``amendment`` taken at ``step`` of ``mission``: accepted, ``new`` is the
    amended mission (its steps carried over counted from ``step``); else ``refused`` says why."""
    time_s = step * mission.delta
    if new is None:
        plan = mission.scenario.flight_plan
        reason, kind = (refused.reason, refused.kind) if refused is not None else ("", "")
        return RevisionRecord(amendment.describe(), amendment.at_s, step, time_s, False,
                              plan.revision, plan.duration_s, mission.n_steps, reason, kind)
    old_steps = step_correspondence(mission, new, anchored(amendment, time_s))
    carried = int(np.count_nonzero(old_steps[step:] >= 0))
    plan = new.scenario.flight_plan
    return RevisionRecord(amendment.describe(), amendment.at_s, step, time_s, True,
                          plan.revision, plan.duration_s, new.n_steps, carried_steps=carried)


def amend_in_flight(mission: Mission, amendment: Amendment, state: PlantState, plant: Plant,
                    planner: Replanner) -> tuple[Mission, RevisionRecord]:
    """Apply ``amendment`` at the step boundary of ``state``: the amended mission (the plant
    and the planner switched to it) and its record; a refused one leaves all as it was."""
    plan = mission.scenario.flight_plan
    at = anchored(amendment, state.time_s)
    try:
        new_plan = apply(plan, at, state.time_s, mission.scenario, state.mass_kg,
                         state.energy_mj)
    except AmendmentRefused as exc:
        return mission, revision_record(mission, amendment, state.step, refused=exc)
    new = Mission(mission.scenario.replace(flight_plan=new_plan))
    planner.replace_mission(new, step_correspondence(mission, new, at))
    switch_mission(plant, new)
    return new, revision_record(mission, amendment, state.step, new)


__all__ = ["ARRIVAL_TOL_S", "AmendmentQueue", "RevisionRecord", "amend_in_flight", "anchored",
           "arrival_step", "arrival_steps", "revision_record"]
