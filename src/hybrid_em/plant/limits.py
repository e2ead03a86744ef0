"""The two kinds of limit a plant reports, never hides: physical limits that held a request back
(the hardware cannot do more) and excursions beyond the controller's bounds (the hardware could,
but the controller promised not to ask).

Each is a bit set over one step, published in AircraftState (``limits``, ``excursions``) with
the same values as here, and counted per flight in :class:`.state.PlantState`
(``limited_steps``, ``excursion_steps``).
"""

from __future__ import annotations

from typing import Any

from ..mission import Mission
from ..program import ProgramError

LIMIT_CIRCUIT_MAX = 1
"""The battery's output was held at the circuit's maximum U^2/4R."""
LIMIT_BATTERY_EMPTY = 2
"""The battery could not deliver more than it held (the energy would have gone below 0)."""
LIMIT_BATTERY_FULL = 4
"""The battery could not absorb beyond its capacity."""
LIMIT_MOTOR_RATING = 8
"""The motor was held at its rating (either direction)."""
LIMIT_GAS_TURBINE_MAX = 16
"""The gas turbine at its maximum: a charge held back, or drive power not delivered."""
LIMIT_REQUEST_NOT_FINITE = 32
"""The setpoint's battery output power was not a finite number: the battery idled."""

EXCURSION_ENERGY_LOW = 1
"""Battery energy below E_low after the step."""
EXCURSION_ENERGY_HIGH = 2
"""Battery energy above E_up after the step."""
EXCURSION_BATTERY_POWER = 4
"""Battery power outside the controller's bounds of the step [P_b low, P_b up]."""
EXCURSION_GAS_TURBINE = 8
"""The gas turbine asked for more than its maximum (a drive-power shortfall)."""
EXCURSION_MOTOR = 16
"""Motor power outside its bounds [P_em low, P_em up]."""

TOL_MJ = 1e-6
"""Tolerance on the energy bounds (MJ per system): a plan that ends on E_low is not an
excursion."""
TOL_MW = 1e-6
"""Tolerance on the power bounds (MW per system)."""


def excursions(mission: Mission, start_mass_kg: float, step: int, energy_after_mj: float,
               battery_power_mw: float, motor_power_mw: float, shortfall_mw: float,
               compiled: bool = False) -> int:
    """EXCURSION_* bits of a flown step: its energy after, its powers against the controller's
    bounds of that step (at the true start-of-step mass; ``compiled``: by the program's
    compiled bounds, the same numbers)."""
    s = mission.scenario
    lo, up = s.battery.energy_bounds_mj
    bits = 0
    if energy_after_mj < lo - TOL_MJ:
        bits |= EXCURSION_ENERGY_LOW
    if energy_after_mj > up + TOL_MJ:
        bits |= EXCURSION_ENERGY_HIGH
    pb_lo, pb_up = battery_power_bounds_mw(mission, step, start_mass_kg, compiled)
    if not pb_lo - TOL_MW <= battery_power_mw <= pb_up + TOL_MW:
        bits |= EXCURSION_BATTERY_POWER
    if shortfall_mw > TOL_MW:
        bits |= EXCURSION_GAS_TURBINE
    em_lo, em_up = s.powertrain.motor_power_bounds_mw
    if s.options.windmilling:
        em_lo = min(em_lo, -em_up)  # windmilling steps may drive the motor as a generator
    if not em_lo - TOL_MW <= motor_power_mw <= em_up + TOL_MW:
        bits |= EXCURSION_MOTOR
    return bits


def battery_power_bounds_mw(mission: Mission, step: int, mass_kg: float,
                            compiled: bool = False) -> tuple[float, float]:
    """The controller's bounds on P_b at ``step`` from ``mass_kg`` (those of the program it
    solves there: each step's bounds are its own, so a one-step window gives them in O(1) on
    the plant's every step); the whole mission's where that window cannot be built."""
    program = mission.program
    lo_e = mission.scenario.battery.energy_bounds_mj[0]
    try:
        if compiled:
            return program.step_battery_power_bounds_mw(step, mass_kg, lo_e)
        # NumPy: the plant's process does not load numba (its start-up is on make flight's
        # critical path).
        b = program.tail(step, mass_kg, lo_e, stop=step + 1, compiled=False).bounds
        return float(b.battery_power_low_mw[0]), float(b.battery_power_up_mw[0])
    except (ProgramError, ValueError):
        b = program.bounds
        return float(b.battery_power_low_mw[step]), float(b.battery_power_up_mw[step])


def counted(previous: Any, deficit_mw: float, limits: int, excursion: int) -> dict[str, Any]:
    """The limit and excursion fields of a new PlantState: this step's bits and deficit, the
    running counts carried on from the ``previous`` state."""
    return {"battery_deficit_mw": deficit_mw, "limits": limits, "excursions": excursion,
            "limited_steps": previous.limited_steps + (limits != 0),
            "excursion_steps": previous.excursion_steps + (excursion != 0)}
