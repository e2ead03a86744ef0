"""Seeded random problem instances around the reference scenario (tests, benchmarks, studies)."""

from __future__ import annotations

import dataclasses
from typing import cast

import numpy as np

from .mission import Mission
from .params import Scenario
from .program import Architecture, HorizonProgram

SAMPLE_INTERVALS_S = (10.0, 30.0, 60.0, 120.0)


def random_scenario(rng: np.random.Generator, base: Scenario | None = None,
                    architecture: str | None = None) -> Scenario:
    """A scenario with battery mass, initial mass, beta1, R and delta drawn at random."""
    base = base or Scenario()
    arch = cast(Architecture, architecture or str(rng.choice(["parallel", "series"])))
    battery = dataclasses.replace(
        base.battery, mass_kg=float(rng.uniform(300.0, 3000.0)),
        resistance_ohm=float(rng.uniform(0.01, 0.08)))
    aircraft = dataclasses.replace(base.aircraft,
                                   initial_mass_kg=float(rng.uniform(36000.0, 46000.0)))
    powertrain = dataclasses.replace(base.powertrain,
                                     fuel_beta1_kg_mj=float(rng.uniform(0.05, 0.12)))
    return dataclasses.replace(
        base, name="random", architecture=arch, battery=battery, aircraft=aircraft,
        powertrain=powertrain, sample_interval_s=float(rng.choice(SAMPLE_INTERVALS_S)))


def random_program(rng: np.random.Generator, base: Scenario | None = None,
                   architecture: str | None = None) -> HorizonProgram:
    """The full-mission program (k = 0) of a random scenario."""
    return Mission(random_scenario(rng, base, architecture)).program


