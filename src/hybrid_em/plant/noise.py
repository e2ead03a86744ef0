"""Sensor noise: the one way a plant's measured state differs from its true state.

:func:`hybrid_em.plant.make_plant` wraps either physics in a :class:`MeasuredPlant` when the
settings ask for noise; the physics themselves are noise-free.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..setpoint import Setpoint
from .state import Plant, PlantState

BLOCK = 256
"""Normals drawn from the generator at a time (SensorNoise)."""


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
        self._block: list[float] = []
        self._next = 0

    def _normals(self, n: int) -> list[float]:
        """The next ``n`` standard normals of the sequence: drawn BLOCK at a time (the
        generator's normals are the same drawn one call or many), handed out in order."""
        if self._next + n > len(self._block):
            rest = self._block[self._next:]
            self._block = rest + self._rng.standard_normal(max(BLOCK, n)).tolist()
            self._next = 0
        out = self._block[self._next:self._next + n]
        self._next += n
        return out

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
            dm, de = self._normals(2)
            dm *= self.mass_std_kg
            de *= self.energy_std_mj
            changes.update(mass_kg=true.mass_kg + dm, fuel_mass_kg=true.fuel_mass_kg + dm,
                           energy_mj=true.energy_mj + de)
        if self._reported:
            df, dd, dg, db = self._normals(4)
            changes.update(
                fuel_rate_kg_s=true.fuel_rate_kg_s + df * self.fuel_rate_std_kg_s,
                drive_power_mw=true.drive_power_mw + dd * self.drive_power_std_mw,
                gas_turbine_power_mw=true.gas_turbine_power_mw + dg * self.drive_power_std_mw,
                battery_power_mw=true.battery_power_mw + db * self.battery_power_std_mw)
        if not changes:
            return true
        # dataclasses.replace without its per-field pass (PlantState has no __post_init__).
        out = object.__new__(PlantState)
        out.__dict__.update(true.__dict__)
        out.__dict__.update(changes)
        return out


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
