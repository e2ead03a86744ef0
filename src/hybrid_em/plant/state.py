"""What a plant is: the state it reports at the start of a step, and the interface every plant
(either physics, with or without sensor noise) offers."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from ..mission import Mission
from ..setpoint import Setpoint


@dataclass(frozen=True)
class PlantState:
    """State at the start of a step (per system for powers/energy; aircraft for mass)."""

    step: int
    time_s: float
    mass_kg: float
    fuel_mass_kg: float
    energy_mj: float
    airspeed_m_s: float
    flight_path_angle_rad: float
    altitude_m: float
    drive_power_mw: float = 0.0
    """The powers applied over the previous step (zeros at the start)."""
    gas_turbine_power_mw: float = 0.0
    motor_power_mw: float = 0.0
    generator_power_mw: float = 0.0
    battery_power_mw: float = 0.0
    battery_output_power_mw: float = 0.0
    fuel_rate_kg_s: float = 0.0
    final: bool = False
    demand_shortfall_mw: float = 0.0
    """Drive power the gas turbine could not supply over the previous step (saturation)."""
    battery_deficit_mw: float = 0.0
    """Battery output power asked for over the previous step but not delivered, the physical
    limits holding it back (< 0: a charge not absorbed); see :mod:`.limits`."""
    limits: int = 0
    """LIMIT_* bits (:mod:`.limits`): the physical limits that acted over the previous step."""
    excursions: int = 0
    """EXCURSION_* bits (:mod:`.limits`): the controller's bounds left over the previous step."""
    limited_steps: int = 0
    """Steps flown so far on which a physical limit acted."""
    excursion_steps: int = 0
    """Steps flown so far that left a bound of the controller."""

    @classmethod
    def at_take_off(cls, mission: Mission, airspeed_m_s: float, flight_path_angle_rad: float,
                    altitude_m: float) -> PlantState:
        """Step 0 of a mission: take-off mass, full fuel, initial battery energy."""
        s = mission.scenario
        return cls(step=0, time_s=0.0, mass_kg=s.aircraft.initial_mass_kg,
                   fuel_mass_kg=s.aircraft.fuel_mass_kg, energy_mj=s.battery.initial_energy_mj,
                   airspeed_m_s=airspeed_m_s, flight_path_angle_rad=flight_path_angle_rad,
                   altitude_m=altitude_m, final=mission.n_steps == 0)


class Plant(Protocol):
    """What every plant offers: the measured and the true state, a reset, one step per setpoint.

    ``state`` is what the sensors report (what a controller sees); ``true_state`` is what was
    flown. They are the same object for a noise-free plant.
    """

    mission: Mission
    state: PlantState

    @property
    def true_state(self) -> PlantState: ...

    def reset(self) -> PlantState:
        """Back to take-off (the sensor noise restarts its sequence); the measured state."""
        ...

    def advance(self, setpoint: Setpoint | None) -> PlantState:
        """Fly one step holding ``setpoint`` (None: no battery power); the measured state."""
        ...

    def with_state(self, state: PlantState) -> Plant:
        """Continue from a given true state (e.g. to fly the second half of a mission)."""
        ...


class NoiseFree:
    """For a plant without sensor noise: what it measures is its true state."""

    state: PlantState

    @property
    def true_state(self) -> PlantState:
        return self.state
