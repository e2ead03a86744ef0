"""A wall-clock deadline for ADMM: a paused and resumed solve is the uninterrupted one,
a limit too short to converge returns the best feasible plan so far flagged TIME_LIMIT with a
true bound, and the MPC's per-step time budget applies such a plan, or holds the last one, or
falls to the safe default, never spending more time on the oracle."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hybrid_em.mission import Mission
from hybrid_em.mpc import MpcSettings, ShrinkingHorizonMPC, load_mpc_settings
from hybrid_em.params import ConfigError, load_scenario
from hybrid_em.result import PlanSource, SolverStatus
from hybrid_em.solvers import admm
from hybrid_em.solvers.admm import AdmmSettings, solve_admm, solve_admm_with_state
from hybrid_em.solvers.oracle import solve_oracle
from hybrid_em.solvers.plan import bound_violations, failed_result
from hybrid_em.studies.bench import TIGHT
from hybrid_em.studies.instances import random_program

SEED = 8088
N_RESUMED = 12


@pytest.fixture
def small_chunks(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every chunk one check interval: a solve with a deadline pauses at every check."""
    monkeypatch.setattr(admm.driver, "_next_chunk", lambda check, *_: check)


@pytest.mark.usefixtures("small_chunks")
def test_paused_and_resumed_solve_is_the_uninterrupted_one() -> None:
    rng = np.random.default_rng(SEED)
    for i in range(N_RESUMED):
        program = random_program(rng, architecture=("parallel", "series")[i % 2])
        whole = solve_admm_with_state(program)
        chunked = solve_admm_with_state(program, deadline=float("inf"))
        a, b = whole.result, chunked.result
        assert a.status == b.status and a.iterations == b.iterations, i
        assert a.fuel_kg == b.fuel_kg and a.lower_bound_kg == b.lower_bound_kg, i
        np.testing.assert_array_equal(a.battery_power_mw, b.battery_power_mw)
        if whole.state is not None:
            assert chunked.state is not None
            np.testing.assert_array_equal(whole.state.data, chunked.state.data)
            np.testing.assert_array_equal(whole.state.sigma, chunked.state.sigma)


@pytest.mark.usefixtures("small_chunks")
def test_resumed_warm_start_and_iteration_limit_are_the_uninterrupted_ones() -> None:
    program = Mission(load_scenario("paper", architecture="series")).program
    # Not a multiple of the check interval; the iterations alone (the dual would certify).
    settings = AdmmSettings(max_iterations=95, dual_passes=0)
    a = solve_admm(program, settings)
    b = solve_admm_with_state(program, settings, deadline=float("inf")).result
    assert a.status == b.status == SolverStatus.MAX_ITERATIONS
    assert a.iterations == b.iterations == 95 and a.fuel_kg == b.fuel_kg
    first = solve_admm_with_state(program)
    tail = Mission(load_scenario("paper", architecture="series")).program_at(
        1, first.result.mass_kg[1], first.result.energy_mj[0] + 0.3)
    warm = first.state.shifted(1)  # type: ignore[union-attr]
    c = solve_admm_with_state(tail, warm_start=warm).result
    d = solve_admm_with_state(tail, warm_start=warm, deadline=float("inf")).result
    assert c.iterations == d.iterations and c.fuel_kg == d.fuel_kg


@pytest.mark.parametrize("architecture", ["parallel", "series"])
def test_limit_too_short_to_converge_gives_the_best_plan_with_a_true_bound(
        architecture: str) -> None:
    program = Mission(load_scenario("paper", architecture=architecture,
                                    sample_interval_s=10.0)).program  # N = 360
    result = solve_admm(program, AdmmSettings(time_limit_s=1e-6))
    assert result.status == SolverStatus.TIME_LIMIT and not result.success
    assert result.iterations == AdmmSettings().check_interval  # the first chunk, then stop
    assert "time limit" in result.message
    optimum = solve_oracle(program, "CLARABEL", **TIGHT).fuel_kg
    # A feasible plan, not optimal, and a bound that never exceeds the optimum.
    assert np.isfinite(result.fuel_kg)
    assert not bound_violations(program.simulate(result.battery_power_mw))
    assert result.fuel_kg >= optimum * (1 - 1e-9)
    assert result.lower_bound_kg <= optimum * (1 + 1e-9)
    assert result.duality_gap_kg == pytest.approx(result.fuel_kg - result.lower_bound_kg)
    assert result.duality_gap_kg > 1e-5 * result.lower_bound_kg  # not certified: flagged
    # A generous limit changes nothing.
    assert solve_admm(program, AdmmSettings(time_limit_s=60.0)).status == SolverStatus.OPTIMAL


def test_time_limit_setting_is_checked() -> None:
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match=r"admm\.time_limit_s"):
            AdmmSettings(time_limit_s=bad)
    for bad in (0.0, float("inf"), -0.5):
        with pytest.raises(ValueError, match=r"mpc\.time_budget_s"):
            MpcSettings(time_budget_s=bad)
    root = Path(__file__).resolve().parent.parent
    assert load_mpc_settings(root / "config" / "solver.yaml").time_budget_s is None
    with pytest.raises(ConfigError, match="time_budget_s"):
        load_mpc_settings(root / "config" / "solver.yaml", {"time_budget_s": -1.0})


def test_mpc_with_a_budget_too_short_flies_the_mission_within_its_bounds(
        monkeypatch: pytest.MonkeyPatch) -> None:
    mission = Mission(load_scenario("paper", architecture="series", sample_interval_s=60.0))
    mpc = ShrinkingHorizonMPC(mission, MpcSettings(time_budget_s=1e-6))

    def no_oracle(*_: object, **__: object) -> None:
        raise AssertionError("the oracle was tried after the time budget ran out")

    monkeypatch.setattr("hybrid_em.solvers.oracle.solve_oracle", no_oracle)
    monkeypatch.setattr("hybrid_em.solvers.fallback.solve_fallback", no_oracle)
    mass, energy = mission.program.initial_mass_kg, mission.program.initial_energy_mj
    statuses, sources = set(), set()
    for k in range(mission.n_steps):
        decision = mpc.step(k, mass, energy)
        statuses.add(decision.primary.status)
        sources.add(decision.source)
        assert not decision.withheld
        if decision.primary.status == SolverStatus.TIME_LIMIT:
            assert decision.source in (PlanSource.SOLVER, PlanSource.HELD, PlanSource.IDLE)
        applied = decision.result
        assert not bound_violations(mission.program_at(k, mass, energy).simulate(
            applied.battery_power_mw)), k
        energy = applied.energy_mj[0]  # the prediction model flies the plan's first step
        mass = applied.mass_kg[1] if applied.horizon > 1 else mass
    assert SolverStatus.TIME_LIMIT in statuses  # the budget did bind
    assert PlanSource.SOLVER in sources  # and its best plans were applied
    lo, _ = mission.scenario.battery.energy_bounds_mj
    assert energy >= lo - 1e-6


def test_time_limited_solve_without_a_plan_holds_the_last_one(
        monkeypatch: pytest.MonkeyPatch) -> None:
    mission = Mission(load_scenario("paper", sample_interval_s=300.0))
    mpc = ShrinkingHorizonMPC(mission, MpcSettings(time_budget_s=10.0))
    first = mpc.step(0, mission.program.initial_mass_kg, mission.program.initial_energy_mj)
    assert first.source is PlanSource.SOLVER and first.result.success

    def out_of_time(program, settings, warm, deadline):  # type: ignore[no-untyped-def]
        assert deadline is not None  # the budget reached the solver as a deadline
        res = failed_result(program, "admm", SolverStatus.TIME_LIMIT,
                            "time limit reached after 10 iterations (no bound)", iterations=10)
        return admm.AdmmOutcome(res, None)

    monkeypatch.setattr("hybrid_em.mpc.solve_admm_with_state", out_of_time)
    monkeypatch.setattr("hybrid_em.solvers.oracle.solve_oracle",
                        lambda *_a, **_k: pytest.fail("oracle tried after the budget"))
    second = mpc.step(1, first.result.mass_kg[1], first.result.energy_mj[0])
    assert second.source is PlanSource.HELD and second.primary.status == SolverStatus.TIME_LIMIT
    assert "holding the previous plan" in second.fallback_reason
    np.testing.assert_allclose(second.result.battery_power_mw,
                               first.result.battery_power_mw[1:], atol=1e-9)
    # Nothing to hold either (a new flight): the safe default, still no oracle.
    mpc.reset()
    third = mpc.step(0, mission.program.initial_mass_kg, mission.program.initial_energy_mj)
    assert third.source is PlanSource.IDLE and "battery idle" in third.fallback_reason


def test_time_limited_plans_are_held_later() -> None:
    mission = Mission(load_scenario("paper", architecture="series", sample_interval_s=10.0))
    mpc = ShrinkingHorizonMPC(mission, MpcSettings(time_budget_s=1e-6))
    decision = mpc.step(0, mission.program.initial_mass_kg, mission.program.initial_energy_mj)
    assert decision.primary.status == SolverStatus.TIME_LIMIT
    assert decision.source is PlanSource.SOLVER
    held = mpc.plan_for(1)
    assert held is not None
    np.testing.assert_array_equal(held.battery_power_mw, decision.result.battery_power_mw[1:])


def test_cli_time_limit(tmp_path: Path) -> None:
    program = Mission(load_scenario("paper", sample_interval_s=10.0)).program
    from hybrid_em.problem_format import dumps, program_to_json

    path = tmp_path / "p.json"
    path.write_text(dumps(program_to_json(program)))
    cmd = [sys.executable, "-m", "hybrid_em.cli", "solve", str(path)]
    proc = subprocess.run([*cmd, "--time-limit", "1e-6"], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 1, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["status"] == "time_limit"
    assert doc["lower_bound_kg"] < doc["fuel_kg"]
    assert doc["duality_gap_kg"] == pytest.approx(doc["fuel_kg"] - doc["lower_bound_kg"])
    proc = subprocess.run([*cmd, "--time-limit", "1e-6", "--solver", "oracle"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and "--time-limit" in proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr



def test_oracle_planner_under_a_budget_too_short_holds_or_idles() -> None:
    mission = Mission(load_scenario("paper", sample_interval_s=300.0))
    mpc = ShrinkingHorizonMPC(mission, MpcSettings(solver="oracle", time_budget_s=1e-6))
    decision = mpc.step(0, mission.program.initial_mass_kg, mission.program.initial_energy_mj)
    assert decision.primary.status == SolverStatus.TIME_LIMIT, decision.primary.message
    assert decision.source is PlanSource.IDLE and not decision.withheld
    relaxed = ShrinkingHorizonMPC(mission, MpcSettings(solver="oracle", time_budget_s=60.0))
    assert relaxed.step(0, mission.program.initial_mass_kg,
                        mission.program.initial_energy_mj).primary.status == SolverStatus.OPTIMAL
