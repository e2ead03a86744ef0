"""Sensor noise: the one way a plant's measured state differs from its true state.

:func:`hybrid_em.plant.make_plant` wraps either physics in a :class:`MeasuredPlant` when the
settings ask for noise; the physics themselves are noise-free.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from ..setpoint import Setpoint
from .state import Plant, PlantState


class SensorNoise:
    """Seeded Gaussian noise on what a real aircraft measures: the mass (also fuel mass), the
    battery energy, and the step's reported fuel flow, shaft powers (drive and gas turbine)
    and battery power."""

    def __init__(self, mass_std_kg: float, energy_std_mj: float, seed: int,
                 fuel_rate_std_kg_s: float = 0.0, drive_power_std_mw: float = 0.0,
                 battery_power_std_mw: float = 0.0) -> None:
        self.mass_std_kg = float(mass_std_kg)
        self.energy_std_mj = float(energy_std_mj)
        self.fuel_rate_std_kg_s = float(fuel_rate_std_kg_s)
        self.drive_power_std_mw = float(drive_power_std_mw)
        self.battery_power_std_mw = float(battery_power_std_mw)
        self.seed = int(seed)
        self.reset()

    def reset(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    @property
    def _reported(self) -> bool:
        return (self.fuel_rate_std_kg_s > 0.0 or self.drive_power_std_mw > 0.0
                or self.battery_power_std_mw > 0.0)

    def measure(self, true: PlantState) -> PlantState:
        """The state as measured: the fuel gauge's error shows in both mass and fuel mass.

        Each measurement draws two normals (mass, then energy), none when both deviations are
        0; then, when a reported flow or power is noisy, four more (fuel flow, drive power,
        gas-turbine power, battery power).
        """
        changes: dict[str, Any] = {}
        if self.mass_std_kg > 0.0 or self.energy_std_mj > 0.0:
            dm, de = self._rng.standard_normal(2).tolist()
            dm *= self.mass_std_kg
            de *= self.energy_std_mj
            changes.update(mass_kg=true.mass_kg + dm, fuel_mass_kg=true.fuel_mass_kg + dm,
                           energy_mj=true.energy_mj + de)
        if self._reported:
            df, dd, dg, db = self._rng.standard_normal(4).tolist()
            changes.update(
                fuel_rate_kg_s=true.fuel_rate_kg_s + df * self.fuel_rate_std_kg_s,
                drive_power_mw=true.drive_power_mw + dd * self.drive_power_std_mw,
                gas_turbine_power_mw=true.gas_turbine_power_mw + dg * self.drive_power_std_mw,
                battery_power_mw=true.battery_power_mw + db * self.battery_power_std_mw)
        return replace(true, **changes) if changes else true


class MeasuredPlant:
    """Any plant seen through noisy sensors: ``state`` is measured, ``true_state`` is not.

    One measurement per state reported: at reset, after every step and on with_state.
    """

    def __init__(self, plant: Plant, noise: SensorNoise) -> None:
        self.plant = plant
        """The physics flown (noise-free)."""
        self.mission = plant.mission
        self.noise = noise
        self.reset()

    @property
    def true_state(self) -> PlantState:
        return self.plant.true_state

    def reset(self) -> PlantState:
        self.noise.reset()
        self.state = self.noise.measure(self.plant.reset())
        return self.state

    def advance(self, setpoint: Setpoint | None) -> PlantState:
        self.state = self.noise.measure(self.plant.advance(setpoint))
        return self.state

    def with_state(self, state: PlantState) -> MeasuredPlant:
        self.plant.with_state(state)
        self.state = self.noise.measure(self.plant.true_state)
        return self
