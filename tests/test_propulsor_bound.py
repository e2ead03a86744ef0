"""The battery's bound from the propulsor (``battery_upper_bound: propulsor``, the default).

- It loses no open-loop optimality: on held-out instances (outside the tuning set), wherever
  the optimum of the paper's literal motor-rating program is realizable (its plan never asks
  the motor for more than the drive power it can use over a step, at the plan's own mass), the
  default program's optimum (the tight oracle) agrees with it within 1e-6, and ADMM at its
  default settings is certified against it (its lower bound below it, its gap within 1e-5,
  its error within its gap).
- It never lets the motor exceed what a step's drive power can take at any reachable mass:
  the bound is the drive power's minimum over the step at the best reachable mass, by brute
  force over the reachable masses.
- The compiled tail equals the NumPy program bit for bit with a step-end drive power given
  (``step_end_drive``, the MPC's ``motor_bound_within_step``).

Run with -s to see the worst figures.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hybrid_em.mission import Mission
from hybrid_em.params import load_scenario
from hybrid_em.program import HorizonProgram, next_step_drive
from hybrid_em.result import SolverStatus
from hybrid_em.solvers.admm import solve_admm
from hybrid_em.solvers.oracle import solve_oracle
from hybrid_em.studies.bench import TIGHT
from hybrid_em.studies.instances import held_out_program

AGREE_RTOL = 1e-6
SEEDS = range(30)
REALIZABLE_TOL_MW = 1e-7
"""How far a plan's battery power may exceed the bound at its own mass and still count as
realizable (the oracle's own tolerance)."""


def _own_mass_bound(program: HorizonProgram, mass_kg: np.ndarray) -> np.ndarray:
    """Per step, the propulsor bound on P_b at the plan's own mass: the one-step window from
    that step at that mass (its reachable masses are that mass alone)."""
    return np.array([float(program.tail(i, float(mass_kg[i]), program.initial_energy_mj,
                                        stop=i + 1, compiled=False).bounds
                           .battery_power_up_mw[0]) for i in range(program.horizon)])


def test_agrees_with_the_motor_rating_optimum_where_it_is_realizable() -> None:
    compared = unrealizable = 0
    worst_opt = worst_default = 0.0
    failures = []
    for seed in SEEDS:
        arch = ("parallel", "series")[seed % 2]
        program = held_out_program(np.random.default_rng(seed), arch)
        assert program.battery_upper_bound == "propulsor"
        rating = dataclasses.replace(program, battery_upper_bound="motor_rating")
        ref = solve_oracle(rating, **TIGHT)
        label = f"seed {seed} ({arch}, delta {program.delta:g} s)"
        assert ref.status == SolverStatus.OPTIMAL, f"{label}: oracle {ref.message}"
        own = _own_mass_bound(program, ref.mass_kg)
        if np.any(ref.battery_power_mw > own + REALIZABLE_TOL_MW):
            unrealizable += 1
            continue
        # Realizable at its own mass, so within the propulsor program's bounds, which hold at
        # every reachable mass.
        assert np.all(ref.battery_power_mw <= program.bounds.battery_power_up_mw
                      + REALIZABLE_TOL_MW), label
        # The optimum of the default program (the tight oracle) is the motor-rating one.
        own_opt = solve_oracle(program, **TIGHT)
        opt_err = (own_opt.fuel_kg - ref.fuel_kg) / ref.fuel_kg
        # ADMM on the default program, its default settings: certified against the
        # motor-rating optimum, its error within its gap.
        res = solve_admm(program)
        worst_opt = max(worst_opt, abs(opt_err))
        worst_default = max(worst_default, abs(res.fuel_kg - ref.fuel_kg) / ref.fuel_kg)
        compared += 1
        if own_opt.status != SolverStatus.OPTIMAL or not abs(opt_err) <= AGREE_RTOL:
            failures.append(f"{label}: optimum {own_opt.fuel_kg!r} ({own_opt.status.label}) "
                            f"against the motor-rating optimum {ref.fuel_kg!r} ({opt_err:+.3e})")
        if res.status != SolverStatus.OPTIMAL:
            failures.append(f"{label}: ADMM {res.status.label} ({res.message})")
        elif not res.lower_bound_kg <= ref.fuel_kg * (1 + 1e-9):
            failures.append(f"{label}: ADMM certificate {res.lower_bound_kg!r} above the "
                            "motor-rating optimum")
        elif not abs(res.fuel_kg - ref.fuel_kg) <= res.duality_gap_kg + 1e-9 * ref.fuel_kg:
            failures.append(f"{label}: ADMM error exceeds its certified gap")
        elif not res.duality_gap_kg <= 1e-5 * res.lower_bound_kg:
            failures.append(f"{label}: ADMM not certified ({res.message})")
    print(f"\npropulsor bound: {compared} held-out instances compared, {unrealizable} whose "
          f"motor-rating optimum is not realizable; worst |error| against it: the optimum "
          f"{worst_opt:.3e}, ADMM (within its certified gap) {worst_default:.3e}")
    assert compared >= 20
    assert not failures, "\n".join(failures)


def _brute_usable(program: HorizonProgram, i: int, masses: int = 2001) -> float:
    """max over a fine grid of reachable masses of min(drive at the step's start, at its end),
    floored at 0."""
    d, e = program.drive, program.end_drive
    step = program.n_systems * program.delta
    phi_lo = float(program.bounds.fuel_rate_low_kg_s[0])
    phi_up = float(program.bounds.fuel_rate_up_kg_s[0])
    m0 = program.initial_mass_kg
    m = np.linspace(m0 - i * step * phi_up, m0 - i * step * phi_lo, masses)
    start = (d.eta2_mw_per_kg2[i] * m + d.eta1_mw_per_kg[i]) * m + d.eta0_mw[i]
    end = (e.eta2_mw_per_kg2[i] * m + e.eta1_mw_per_kg[i]) * m + e.eta0_mw[i]
    return max(float(np.max(np.minimum(start, end))), 0.0)


@pytest.mark.parametrize("architecture", ["parallel", "series"])
def test_bound_is_the_drive_power_usable_at_the_best_reachable_mass(architecture: str) -> None:
    """The drive power the bound is built on is, step by step, the largest over the reachable
    masses of the drive power's minimum over the step (against a brute force over a grid of
    masses, from below to its resolution); the bound the drive-power prior's at the first step
    (where the current mass is the only reachable one); the within-step bound (the next step's
    start as each step's end) never above the held one, and below it somewhere."""
    s = load_scenario("paper", architecture=architecture)
    base = Mission(s).program
    within = dataclasses.replace(base, step_end_drive=next_step_drive(base.drive))
    prior = dataclasses.replace(base, battery_upper_bound="drive_power_prior")
    for program in (base, within):
        usable = program.usable_drive_power_mw
        for i in range(program.horizon):
            brute = _brute_usable(program, i)
            assert brute <= usable[i] + 1e-12, i
            assert brute >= usable[i] - 1e-6, i
    up = base.bounds.battery_power_up_mw
    # The first step's reachable mass is the current one, later steps' lie below it.
    assert up[0] == prior.bounds.battery_power_up_mw[0]
    assert np.all(within.bounds.battery_power_up_mw <= up + 1e-12)
    assert np.any(within.bounds.battery_power_up_mw < up - 1e-6)


def test_compiled_tail_with_a_step_end_drive_is_the_numpy_program() -> None:
    """With ``step_end_drive`` (the MPC's within-step bound), tail's compiled bounds are the
    NumPy program's bit for bit, and a one-step window has the step's own bounds."""
    for architecture in ("parallel", "series"):
        base = Mission(load_scenario("paper", architecture=architecture)).program
        program = dataclasses.replace(base, step_end_drive=next_step_drive(base.drive))
        rng = np.random.default_rng(3)
        for _ in range(20):
            k = int(rng.integers(0, program.horizon))
            mass, energy = float(rng.uniform(38_000, 42_000)), float(rng.uniform(400, 1400))
            fast = program.tail(k, mass, energy)
            slow = program.tail(k, mass, energy, compiled=False)
            assert slow.step_end_drive is not None
            for row in ("battery_power_low_mw", "battery_power_up_mw", "fuel_rate_low_kg_s",
                        "fuel_rate_up_kg_s"):
                assert np.array_equal(getattr(fast.bounds, row), getattr(slow.bounds, row)), row
            window = program.tail(k, mass, energy, stop=k + 1)
            assert window.bounds.battery_power_up_mw[0] == fast.bounds.battery_power_up_mw[0]
