"""Switching a plant's guidance to an amended mission at a step boundary.

The amended mission (a new revision of the flight plan, same aircraft, sample interval and
physics) agrees with the old one up to the current step: the plant keeps its state and flies
the new guidance from the next step on; whether the flight is over is judged by the new
mission's length.
"""

from __future__ import annotations

from dataclasses import replace

from ..mission import Mission
from .noise import MeasuredPlant
from .point_mass import GuidanceReference, PointMassPlant
from .state import Plant


def switch_mission(plant: Plant, mission: Mission) -> None:
    """From the current step boundary on, ``plant`` flies ``mission`` (ValueError when its
    sample interval differs or the plant is already past its end)."""
    if mission.delta != plant.mission.delta:
        raise ValueError(f"sample_interval_s={mission.delta!r}: must be the plant's "
                         f"({plant.mission.delta!r})")
    step = plant.true_state.step
    if step > mission.n_steps:
        raise ValueError(f"n_steps={mission.n_steps}: the plant is at step {step} already")
    physics = plant.plant if isinstance(plant, MeasuredPlant) else plant
    physics.mission = mission
    if isinstance(physics, PointMassPlant):
        physics.guidance = GuidanceReference(mission.flight_profile)
    physics.state = replace(physics.state, final=physics.state.step >= mission.n_steps)
    if physics is not plant:
        plant.mission = mission
        plant.state = replace(plant.state, final=physics.state.final)


__all__ = ["switch_mission"]
