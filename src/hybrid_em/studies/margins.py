"""Constraint margins of a flown mission: how close the battery came to its bounds.

One definition for every way of flying (the offline closed loop, a recorded ROS flight): the
energy margin is the smallest distance of a visited battery energy to [E_low, E_up], and the
power margin the smallest distance of the battery power applied over a step to that step's
bounds of (30), taken from the program the planner saw at the start of the step (the measured
mass and energy). Negative means violated; a margin of zero is a bound that is active.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from ..mission import Mission


@dataclass(frozen=True)
class FlownStep:
    """One step as flown: the state at its start and the battery power applied over it."""

    step: int
    mass_kg: float
    """Whole aircraft, at the start of the step (as measured)."""
    energy_mj: float
    """Per system, at the start of the step (as measured)."""
    battery_power_mw: float
    """Battery chemical power applied over the step, per system."""


@dataclass(frozen=True)
class FlightMargins:
    """The smallest margins of a flight (negative: a bound was violated)."""

    min_energy_margin_mj: float
    """Smallest distance of a visited energy to [E_low, E_up] (MJ per system); inf if none."""
    min_power_margin_mw: float
    """Smallest distance of an applied battery power to its step's bounds (MW per system);
    inf if no step was flown."""


def energy_margin_mj(mission: Mission, energy_mj: float) -> float:
    """Distance of one battery energy to the nearer of its bounds (MJ; negative: outside)."""
    lo, up = mission.scenario.battery.energy_bounds_mj
    return min(energy_mj - lo, up - energy_mj)


def power_margin_mw(mission: Mission, flown: FlownStep) -> float:
    """Distance of a step's applied battery power to that step's bounds (MW; negative:
    outside), with the bounds of the program seen from the state at the start of the step
    (each step's bounds are its own: a one-step window of that program gives them)."""
    if not 0 <= flown.step < mission.n_steps:
        raise ValueError(f"step={flown.step}: must be in [0, {mission.n_steps - 1}]")
    low, up = mission.program.step_battery_power_bounds_mw(flown.step, flown.mass_kg,
                                                           flown.energy_mj)
    pb = flown.battery_power_mw
    return min(pb - low, up - pb)


def flight_margins(mission: Mission, energies_mj: Iterable[float],
                   steps: Iterable[FlownStep]) -> FlightMargins:
    """The smallest energy margin over ``energies_mj`` (every state visited, the initial and
    final ones included) and the smallest power margin over ``steps``."""
    e_margin = min((energy_margin_mj(mission, e) for e in energies_mj), default=math.inf)
    p_margin = min((power_margin_mw(mission, s) for s in steps), default=math.inf)
    return FlightMargins(float(e_margin), float(p_margin))
