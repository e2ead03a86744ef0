"""Closed-loop flights: constraints at every step, Table II orderings, defined fallbacks."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hybrid_em.mission import Mission
from hybrid_em.mpc import MpcSettings, ShrinkingHorizonMPC
from hybrid_em.params import Scenario
from hybrid_em.result import PlanSource, SolverStatus
from hybrid_em.solvers.admm import AdmmSettings
from hybrid_em.studies.closed_loop import STRATEGIES, fly
from hybrid_em.studies.table2 import format_table2, reproduce_table2

TOL_MJ = 1e-6


def _check_flight(scenario: Scenario, strategy: str) -> float:
    res = fly(scenario, strategy)
    mission = Mission(scenario)
    lo, up = scenario.battery.energy_bounds_mj
    pt = scenario.powertrain
    energies = [s.energy_mj for s in res.steps] + [res.final_state.energy_mj]
    assert min(energies) >= lo - TOL_MJ and max(energies) <= up + TOL_MJ
    for s in res.steps:
        b = mission.program_at(s.step, s.mass_kg, s.energy_mj).bounds
        assert b.battery_power_low_mw[0] - 1e-9 <= s.battery_power_mw
        assert s.battery_power_mw <= b.battery_power_up_mw[0] + 1e-9
        assert pt.gas_turbine_power_bounds_mw[0] - 1e-9 <= s.gas_turbine_power_mw
        assert s.gas_turbine_power_mw <= pt.gas_turbine_power_bounds_mw[1] + 1e-9
        if scenario.architecture == "parallel":
            assert pt.motor_power_bounds_mw[0] - 1e-9 <= s.motor_power_mw
            assert s.motor_power_mw <= pt.motor_power_bounds_mw[1] + 1e-9
        assert s.fuel_rate_kg_s >= 0
        assert not s.fallback and s.source == "solver", s.fallback_reason
    assert res.max_shortfall_mw == 0.0
    assert res.min_energy_margin_mj >= -TOL_MJ
    assert res.min_power_margin_mw >= -1e-9
    assert len(res.steps) == mission.n_steps
    return res.fuel_kg


@pytest.mark.parametrize("architecture", ["parallel", "series"])
def test_every_strategy_keeps_the_constraints(architecture: str) -> None:
    sc = Scenario(architecture=architecture)
    fuels = {s: _check_flight(sc, s) for s in STRATEGIES}
    # ADMM and the oracle plan the same law.
    assert fuels["admm"] == pytest.approx(fuels["oracle"], rel=1e-4)


@pytest.mark.parametrize("params", ["paper", "authors-code"])
def test_table2_orderings(params: str) -> None:
    table = reproduce_table2(params)
    print(format_table2(table))
    for arch in ("parallel", "series"):
        f = table[arch]
        assert f["variable_mass"] < f["constant_mass"] < f["cdcs"] < table["conventional"]
        # Savings of the same size as the paper's (1.3-1.9 %).
        assert 0.5 < table[f"{arch}_savings_percent"]["variable_mass"] < 4.0
    for key in table["parallel"]:
        assert table["series"][key] > table["parallel"][key]
    assert all(table["orderings_hold"].values())


def test_closed_loop_matches_open_loop_plan_with_a_perfect_model() -> None:
    """Shrinking horizon with the prediction model: the first plan is optimal throughout."""
    sc = Scenario()
    from hybrid_em.solvers.oracle import solve_oracle

    open_loop = solve_oracle(Mission(sc).program)
    closed = fly(sc, "oracle")
    assert closed.fuel_kg == pytest.approx(open_loop.fuel_kg, rel=1e-5)


def test_mpc_rejects_non_finite_measurements() -> None:
    mpc = ShrinkingHorizonMPC(Mission(Scenario()))
    with pytest.raises(ValueError, match="mass_kg=nan"):
        mpc.step(0, float("nan"), 1487.5)


def test_mpc_holds_the_previous_plan_when_the_solver_fails() -> None:
    mission = Mission(Scenario())
    good = ShrinkingHorizonMPC(mission)
    first = good.step(0, 42000.0, 1487.5)
    assert not first.fallback
    # From now on ADMM may run only 10 iterations, without the certificate (which would
    # accept this exactly predicted warm start at once), and the oracle is not allowed.
    good.settings = MpcSettings(admm=AdmmSettings(max_iterations=10, check_interval=10,
                                                  eps_gap=0.0),
                                accept_max_iterations=False, fallback_solver="none")
    m1 = float(first.result.mass_kg[1])
    e1 = float(first.result.energy_mj[0])
    nxt = good.step(1, m1, e1)
    assert nxt.primary.status == SolverStatus.MAX_ITERATIONS
    assert nxt.fallback and "holding the previous plan" in nxt.fallback_reason
    # Where the plan came from is its source; its status stays the failed solve's own.
    assert nxt.source is PlanSource.HELD and nxt.result.status == SolverStatus.MAX_ITERATIONS
    np.testing.assert_allclose(nxt.result.battery_power_mw, first.result.battery_power_mw[1:],
                               atol=1e-9)


def test_mpc_falls_back_to_the_oracle_then_to_battery_idle() -> None:
    mission = Mission(Scenario())
    settings = MpcSettings(admm=AdmmSettings(max_iterations=10, check_interval=10,
                                             dual_passes=0), accept_max_iterations=False)
    mpc = ShrinkingHorizonMPC(mission, settings)
    d = mpc.step(0, 42000.0, 1487.5)
    assert d.fallback and "fell back to oracle" in d.fallback_reason
    assert d.result.solver.startswith("oracle")
    assert d.source is PlanSource.FALLBACK and d.primary.status == SolverStatus.MAX_ITERATIONS
    assert d.result.status in (SolverStatus.OPTIMAL, SolverStatus.INACCURATE)
    idle = ShrinkingHorizonMPC(mission, dataclasses.replace(settings, fallback_solver="none"))
    d2 = idle.step(0, 42000.0, 1487.5)
    assert d2.fallback and "battery idle" in d2.fallback_reason
    assert d2.setpoint.battery_power_mw == pytest.approx(0.0)
    assert d2.source is PlanSource.IDLE and d2.result.status == SolverStatus.MAX_ITERATIONS
    # An idle plan is not held at the next step: the controller tries to solve again.
    assert idle.plan_for(1) is None


def test_energy_reserve_keeps_the_true_energy_above_e_low_under_noise() -> None:
    from hybrid_em.plant import PlantSettings, make_plant

    sc = Scenario()
    lo = sc.battery.energy_bounds_mj[0]
    finals = []
    for reserve in (0.0, 6.0):
        plant = make_plant(Mission(sc), PlantSettings(energy_noise_std_mj=2.0, seed=2))
        res = fly(sc, "admm", MpcSettings(energy_reserve_mj=reserve), plant=plant)
        finals.append(plant.true_state.energy_mj)  # type: ignore[attr-defined]
        assert plant.true_state.energy_mj >= lo  # type: ignore[attr-defined]
        assert res.fuel_kg > 0
    # The reserve is left in the battery (within the noise).
    assert finals[1] - finals[0] == pytest.approx(6.0, abs=1.0)
    with pytest.raises(ValueError, match="mpc.energy_reserve_mj"):
        MpcSettings(energy_reserve_mj=-1.0)


def test_bound_violations_are_per_unit() -> None:
    """MJ, MW and kg/s are compared each with its own tolerance, never against one another."""
    from hybrid_em.program import summarise_violations

    v = summarise_violations((0.0, 2e-6, 0.5, 0.0, 3e-7))
    assert (v.energy_mj, v.battery_power_mw, v.fuel_rate_kg_s) == (2e-6, 0.5, 3e-7)
    assert v.beyond(1e-6, 1.0, 1e-6) == "energy above E_up (MJ): 2e-06"
    assert "battery power below its bound (MW)" in v.beyond(1e-3, 1e-3, 1e-3)
    assert v.beyond(1e-3, 1.0, 1e-6) == ""
    assert summarise_violations((math.nan, 0, 0, 0, 0)).beyond(1.0, 1.0, 1.0) != ""
    # A flown plan: the solver's tolerance per unit decides INFEASIBLE.
    program = Mission(Scenario()).program
    traj = program.simulate(program.bounds.battery_power_up_mw)
    assert traj.violations.battery_power_mw == 0.0 and traj.violations.fuel_rate_kg_s == 0.0


def test_the_solver_is_loaded_once_per_process(monkeypatch: pytest.MonkeyPatch) -> None:
    """The first flight of a strategy loads its solver before any clock; later ones load none
    (a campaign's flights in one worker pay the load once)."""
    from hybrid_em.studies import closed_loop

    monkeypatch.setattr(closed_loop, "_LOADED", set())
    assert closed_loop.load_solver("admm") > 0.0
    assert closed_loop.load_solver("admm") == 0.0
    assert "admm" in closed_loop._LOADED
