"""Seeded random problem instances around the reference scenario (tests, benchmarks, studies).

:func:`random_program` draws from the set the solver's settings were tuned on;
:func:`held_out_program` from a wider one outside it (other sample intervals, a saturating gas
turbine, windmilling), redrawing infeasible draws.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import cast

import numpy as np

from ..mission import Mission
from ..params import AircraftParams, BatteryParams, PowertrainParams, Scenario
from ..program import Architecture, HorizonProgram, ProgramError

SAMPLE_INTERVALS_S = (10.0, 30.0, 60.0, 120.0)


def random_scenario(rng: np.random.Generator, base: Scenario | None = None,
                    architecture: str | None = None) -> Scenario:
    """A scenario with battery mass, initial mass, beta1, R and delta drawn at random."""
    base = base or Scenario()
    arch, battery, aircraft, powertrain = _draw(rng, base, architecture, (300.0, 3000.0),
                                                (0.01, 0.08), (36000.0, 46000.0), (0.05, 0.12))
    return dataclasses.replace(
        base, name="random", architecture=arch, battery=battery, aircraft=aircraft,
        powertrain=powertrain, sample_interval_s=float(rng.choice(SAMPLE_INTERVALS_S)))


def _draw(rng: np.random.Generator, base: Scenario, architecture: str | None,
          battery_kg: tuple[float, float], resistance_ohm: tuple[float, float],
          mass_kg: tuple[float, float], beta1_kg_mj: tuple[float, float]
          ) -> tuple[Architecture, BatteryParams, AircraftParams, PowertrainParams]:
    """The architecture and the battery, aircraft and powertrain drawn uniformly in ranges."""
    arch = cast(Architecture, architecture or str(rng.choice(["parallel", "series"])))
    battery = dataclasses.replace(base.battery, mass_kg=float(rng.uniform(*battery_kg)),
                                  resistance_ohm=float(rng.uniform(*resistance_ohm)))
    aircraft = dataclasses.replace(base.aircraft, initial_mass_kg=float(rng.uniform(*mass_kg)))
    powertrain = dataclasses.replace(base.powertrain,
                                     fuel_beta1_kg_mj=float(rng.uniform(*beta1_kg_mj)))
    return arch, battery, aircraft, powertrain


def random_program(rng: np.random.Generator, base: Scenario | None = None,
                   architecture: str | None = None) -> HorizonProgram:
    """The full-mission program (k = 0) of a random scenario."""
    return Mission(random_scenario(rng, base, architecture)).program




# --------------------------------------------------------------------------- held-out instances

HELD_OUT_SAMPLE_INTERVALS_S = (15.0, 20.0, 45.0, 90.0)
"""None of them in SAMPLE_INTERVALS_S, where the solver's settings were tuned."""
HELD_OUT_WINDMILLING_PROBABILITY = 0.3
HELD_OUT_MAX_TRIES = 50


def held_out_scenario(rng: np.random.Generator, base: Scenario | None = None,
                      architecture: str | None = None) -> Scenario:
    """A scenario outside the tuning set of :func:`random_scenario`.

    delta in {15, 20, 45, 90} s, the gas turbine's upper limit in 3-5 MW (it saturates in the
    climb), battery mass 200-4000 kg, initial mass 34000-48000 kg, beta1 0.04-0.14 kg/MJ,
    R 0.005-0.12 ohm, and windmilling on with probability 0.3. The draw may be infeasible:
    :func:`held_out_program` redraws such scenarios.
    """
    base = base or Scenario()
    arch, battery, aircraft, drawn = _draw(rng, base, architecture, (200.0, 4000.0),
                                           (0.005, 0.12), (34000.0, 48000.0), (0.04, 0.14))
    gt_low = base.powertrain.gas_turbine_power_bounds_mw[0]
    powertrain = dataclasses.replace(
        drawn, gas_turbine_power_bounds_mw=(gt_low, float(rng.uniform(3.0, 5.0))))
    options = dataclasses.replace(
        base.options, windmilling=bool(rng.random() < HELD_OUT_WINDMILLING_PROBABILITY))
    return dataclasses.replace(
        base, name="held-out", architecture=arch, battery=battery, aircraft=aircraft,
        powertrain=powertrain, options=options,
        sample_interval_s=float(rng.choice(HELD_OUT_SAMPLE_INTERVALS_S)))


def oracle_feasible(program: HorizonProgram) -> bool:
    """False when the interior-point oracle (default tolerances) finds the program infeasible
    (its necessary conditions included); any other outcome counts as feasible."""
    from ..result import SolverStatus
    from ..solvers.oracle import solve_oracle

    return solve_oracle(program).status != SolverStatus.INFEASIBLE


def held_out_program(rng: np.random.Generator, architecture: str | None = None, *,
                     base: Scenario | None = None, max_tries: int = HELD_OUT_MAX_TRIES,
                     feasible: Callable[[HorizonProgram], bool] | None = oracle_feasible,
                     ) -> HorizonProgram:
    """The full-mission program (k = 0) of a feasible :func:`held_out_scenario`.

    A draw is rejected and redrawn from the same generator when the program cannot be built
    (:class:`ProgramError`: e.g. the climb's demand exceeds what a saturated gas turbine and the
    motor can deliver) or when ``feasible`` rejects it (by default: the oracle reports it
    INFEASIBLE, e.g. a small battery that runs flat before the top of the climb). ``feasible``
    may be a caller's own check (one that keeps the oracle's solve, say) or None (construction
    only). After ``max_tries`` rejected draws a :class:`ProgramError` is raised. The result is
    reproducible for a given generator state, but the number of draws it consumes varies.
    """
    if max_tries < 1:
        raise ValueError(f"max_tries={max_tries!r}: must be >= 1")
    last = "no draw"
    for _ in range(max_tries):
        scenario = held_out_scenario(rng, base, architecture)
        try:
            program = Mission(scenario).program
        except ProgramError as exc:
            last = str(exc)
            continue
        if feasible is None or feasible(program):
            return program
        last = "infeasible by the feasibility check"
    raise ProgramError(f"held_out_program: no feasible draw in {max_tries} tries (last: {last})")
