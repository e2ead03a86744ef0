"""A mission: a scenario turned into its profile, drive-power coefficients and programs (30)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .aircraft import (
    DrivePowerCoefficients,
    angle_of_attack_deg,
    drive_power_coefficients,
)
from .params import Scenario
from .powertrain import QuadraticMap
from .profile import FlightProfile, SampledProfile
from .program import HorizonProgram


@dataclass(frozen=True)
class Mission:
    """The whole flight of a scenario on its grid of decision steps."""

    scenario: Scenario

    @cached_property
    def flight_profile(self) -> FlightProfile:
        return FlightProfile(self.scenario.flight_plan)

    @cached_property
    def profile(self) -> SampledProfile:
        s = self.scenario
        return self.flight_profile.sample(s.sample_interval_s, s.options.horizon_grid)

    @property
    def n_steps(self) -> int:
        return self.profile.n_steps

    @property
    def plan_id(self) -> str:
        return self.scenario.flight_plan.plan_id

    @property
    def plan_revision(self) -> int:
        """The revision of the flight plan this mission flies."""
        return self.scenario.flight_plan.revision

    @property
    def delta(self) -> float:
        return self.scenario.sample_interval_s

    @cached_property
    def drive(self) -> DrivePowerCoefficients:
        s = self.scenario
        return drive_power_coefficients(s.aircraft, s.options, self.profile)

    def angle_of_attack_deg(self, mass_kg: np.ndarray) -> np.ndarray:
        s = self.scenario
        return angle_of_attack_deg(s.aircraft, s.options, self.profile, mass_kg)

    @cached_property
    def program(self) -> HorizonProgram:
        """The program of the whole mission from the initial state (k = 0)."""
        s = self.scenario
        pt = s.powertrain
        n = self.n_steps
        return HorizonProgram(
            architecture=s.architecture,
            n_systems=s.aircraft.n_systems,
            sample_interval_s=s.sample_interval_s,
            initial_mass_kg=s.aircraft.initial_mass_kg,
            initial_energy_mj=s.battery.initial_energy_mj,
            energy_bounds_mj=s.battery.energy_bounds_mj,
            voltage_v=s.battery.open_circuit_voltage_v,
            resistance_ohm=s.battery.resistance_ohm,
            fuel_map=QuadraticMap(pt.fuel_beta0_kg_s, pt.fuel_beta1_kg_mj, pt.fuel_beta2_kg_s_mw2),
            motor_map=QuadraticMap(np.full(n, pt.motor_kappa0_mw), np.full(n, pt.motor_kappa1),
                                   np.full(n, pt.motor_kappa2_per_mw)),
            generator_map=QuadraticMap(pt.generator_nu0_mw, pt.generator_nu1,
                                       pt.generator_nu2_per_mw),
            gas_turbine_power_bounds_mw=pt.gas_turbine_power_bounds_mw,
            motor_power_bounds_mw=pt.motor_power_bounds_mw,
            drive=self.drive,
            windmilling=s.options.windmilling,
            windmilling_efficiency=s.options.windmilling_efficiency,
            battery_upper_bound=s.options.battery_upper_bound,
            series_generator_floor=s.options.series_generator_floor,
        )

    def program_at(self, k: int, mass_kg: float, energy_mj: float) -> HorizonProgram:
        """The shrinking-horizon program at step k from the measured state: N - k steps."""
        if not 0 <= k < self.n_steps:
            raise ValueError(f"step={k}: must be in [0, {self.n_steps - 1}]")
        return self.program.tail(k, mass_kg, energy_mj)
