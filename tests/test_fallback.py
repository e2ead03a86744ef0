"""The MPC's fallback (program (30) on Clarabel's own interface) against the CVXPY oracle."""

from __future__ import annotations

import dataclasses
import functools
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hybrid_em.mission import Mission
from hybrid_em.mpc import MpcSettings, ShrinkingHorizonMPC
from hybrid_em.params import PowertrainParams, Scenario, load_scenario
from hybrid_em.program import HorizonProgram
from hybrid_em.result import PlanSource, SolverStatus
from hybrid_em.solvers.admm import AdmmSettings
from hybrid_em.solvers.fallback import NAME, solve_fallback
from hybrid_em.solvers.oracle import solve_oracle
from hybrid_em.studies.instances import held_out_program, random_program

FUEL_RTOL = 1e-6
"""The two interior-point solves of the same program agree on the optimal fuel within this."""
SEED = 20261220
ARCHS = ("parallel", "series")


def _quadratic(program: HorizonProgram, rng: np.random.Generator) -> HorizonProgram:
    """The program with curved maps drawn at random (convex, increasing where flown)."""
    pt = dataclasses.replace(
        PowertrainParams(), fuel_beta2_kg_s_mw2=float(rng.uniform(0.001, 0.01)),
        generator_nu2_per_mw=float(rng.uniform(0.0005, 0.003)),
        motor_kappa0_mw=float(rng.uniform(0.0, 0.02)),
        motor_kappa2_per_mw=float(rng.uniform(0.001, 0.02)))
    scenario = load_scenario("paper", architecture=program.architecture,
                             sample_interval_s=float(rng.choice([30.0, 60.0, 120.0])))
    return Mission(dataclasses.replace(scenario, powertrain=pt)).program


@functools.cache
def _instances() -> tuple[tuple[str, HorizonProgram], ...]:
    """Tuning-set and held-out draws (windmilling, a saturating gas turbine), curved maps,
    and shrinking-horizon tails, both architectures."""
    rng = np.random.default_rng(SEED)
    out: list[tuple[str, HorizonProgram]] = []
    for i in range(20):
        out.append((f"random {i}", random_program(rng, architecture=ARCHS[i % 2])))
    for i in range(8):
        out.append((f"held-out {i}", held_out_program(rng, ARCHS[i % 2])))
    for i in range(10):
        base = random_program(rng, architecture=ARCHS[i % 2])
        out.append((f"curved {i}", _quadratic(base, rng)))
    for arch in ARCHS:
        mission = Mission(load_scenario("paper", architecture=arch, sample_interval_s=60.0))
        plan = solve_oracle(mission.program)
        for k in (1, 20, 45, mission.n_steps - 2):
            program = mission.program_at(k, float(plan.mass_kg[k]), float(plan.energy_mj[k - 1]))
            out.append((f"{arch} tail k={k}", program))
    return tuple(out)


def test_fallback_matches_the_cvxpy_oracle_on_many_instances() -> None:
    """Where CVXPY's Clarabel ends optimal, the two agree on the fuel within FUEL_RTOL; where it
    ends inaccurate (curved series maps: its cone entries grow with the map's far vertex), the
    direct formulation solves to optimal and burns no more."""
    worst, agreed = 0.0, 0
    for label, program in _instances():
        oracle = solve_oracle(program)
        direct = solve_fallback(program)
        where = f"{label}: {direct.message} / {oracle.message}"
        assert direct.solver == NAME
        if oracle.status == SolverStatus.INFEASIBLE:
            assert direct.status == SolverStatus.INFEASIBLE, where
            continue
        assert direct.status == SolverStatus.OPTIMAL, where
        assert direct.horizon == program.horizon and direct.iterations > 0, where
        assert direct.backend_time_s > 0, where
        if oracle.status != SolverStatus.OPTIMAL:
            assert not oracle.success or direct.fuel_kg <= oracle.fuel_kg * (1 + FUEL_RTOL), where
            continue
        rel = abs(direct.fuel_kg - oracle.fuel_kg) / oracle.fuel_kg
        worst = max(worst, rel)
        assert rel <= FUEL_RTOL, where
        assert direct.objective_iterate_kg == pytest.approx(oracle.objective_iterate_kg,
                                                            rel=FUEL_RTOL), where
        agreed += 1
    assert agreed >= 40
    print(f"worst relative fuel difference direct Clarabel vs CVXPY over {agreed} instances "
          f"CVXPY solved to optimal: {worst:.2e}")


def test_fallback_reports_an_infeasible_program_like_the_oracle() -> None:
    # A 2 MW gas turbine cannot carry the 3.5 MW climb; the battery runs out before the top.
    pt = PowertrainParams(gas_turbine_power_bounds_mw=(0.0, 2.0))
    sc = Scenario(powertrain=pt, battery=dataclasses.replace(Scenario().battery, mass_kg=800.0))
    program = Mission(sc).program
    assert solve_oracle(program).status == SolverStatus.INFEASIBLE
    res = solve_fallback(program)
    assert res.status == SolverStatus.INFEASIBLE and not res.success
    # The necessary conditions come first, with the bound that fails named.
    tight = dataclasses.replace(Mission(Scenario()).program, energy_bounds_mj=(350.0, 400.0))
    res = solve_fallback(tight)
    assert res.status == SolverStatus.INFEASIBLE and "E_up" in res.message


def test_fallback_time_limit_returns_no_plan() -> None:
    program = Mission(Scenario(sample_interval_s=10.0)).program
    res = solve_fallback(program, time_limit_s=1e-6)
    assert res.status == SolverStatus.TIME_LIMIT and not res.success
    assert res.battery_power_mw.size == 0


def test_mpc_fallback_uses_the_direct_solver_without_importing_cvxpy() -> None:
    """A failed ADMM step falls back to the direct solver's plan in a process that never
    imports CVXPY (the energy manager's start-up does not load it)."""
    code = (
        "import sys\n"
        "from hybrid_em.mission import Mission\n"
        "from hybrid_em.mpc import MpcSettings, ShrinkingHorizonMPC\n"
        "from hybrid_em.params import Scenario\n"
        "from hybrid_em.solvers.admm import AdmmSettings\n"
        "mpc = ShrinkingHorizonMPC(Mission(Scenario()), MpcSettings(\n"
        "    admm=AdmmSettings(max_iterations=10, check_interval=10, dual_passes=0),\n"
        "    accept_max_iterations=False))\n"
        "d = mpc.step(0, 42000.0, 1487.5)\n"
        "print(d.source.name, d.result.solver, d.result.status.name, 'cvxpy' in sys.modules)\n")
    src = str(Path(__file__).resolve().parents[1] / "src")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [src, *filter(None, [os.environ.get("PYTHONPATH")])])}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, timeout=600, check=True).stdout.split()
    assert out == ["FALLBACK", NAME, "OPTIMAL", "False"], out


def test_mpc_fallback_plan_matches_the_oracle_plan() -> None:
    mission = Mission(Scenario())
    settings = MpcSettings(admm=AdmmSettings(max_iterations=10, check_interval=10, dual_passes=0),
                           accept_max_iterations=False)
    d = ShrinkingHorizonMPC(mission, settings).step(0, 42000.0, 1487.5)
    assert d.source is PlanSource.FALLBACK and d.result.solver == NAME
    assert f"fell back to {NAME}" in d.fallback_reason
    oracle = solve_oracle(mission.program_at(0, 42000.0, 1487.5))
    assert d.result.fuel_kg == pytest.approx(oracle.fuel_kg, rel=FUEL_RTOL)
