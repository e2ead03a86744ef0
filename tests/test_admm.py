"""ADMM against the convex oracle, its own dynamics and bounds, and each status on purpose."""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence

import numpy as np
import pytest

from hybrid_em.mission import Mission
from hybrid_em.params import ModelOptions, PowertrainParams, Scenario
from hybrid_em.program import HorizonProgram
from hybrid_em.result import SolveResult, SolverStatus
from hybrid_em.solvers.admm import (
    AdmmSettings,
    driver,
    iteration,
    layout,
    repair,
    solve_admm,
    solve_admm_with_state,
)
from hybrid_em.solvers.admm import model as tables_of
from hybrid_em.solvers.oracle import solve_oracle
from hybrid_em.studies.instances import (
    SAMPLE_INTERVALS_S,
    held_out_program,
    oracle_feasible,
    random_program,
)

ARCHS = ("parallel", "series")
TUNED_SEED = 20261213
N_INSTANCES = 200
"""Instances drawn from the tuning set (instances.random_program), architectures alternating."""
N_QUICK = 30
"""The first N_QUICK of them run by default, the rest are marked slow (`make test` runs both)."""
HELD_OUT_SEED = 4590
HELD_OUT_DELTAS_S = (45.0, 90.0)
"""Sample intervals outside the tuning set (instances.held_out_program), in the quick set."""
HELD_OUT_PER_CASE = 2
"""Held-out instances per (delta, architecture)."""
FUEL_RTOL = 1e-5
ENERGY_TOL_MJ = 1e-6


def _assert_dynamics_and_bounds(program, result) -> None:  # type: ignore[no-untyped-def]
    """E recomputed from P_b stays in bounds; mass and fuel follow from the fuel rates."""
    b = program.bounds
    lo, up = program.energy_bounds_mj
    energy = program.initial_energy_mj - program.delta * np.cumsum(result.battery_power_mw)
    np.testing.assert_allclose(result.energy_mj, energy, rtol=0, atol=1e-9)
    assert np.all(energy >= lo - ENERGY_TOL_MJ)
    assert np.all(energy <= up + ENERGY_TOL_MJ)
    assert np.all(result.battery_power_mw >= b.battery_power_low_mw - 1e-9)
    assert np.all(result.battery_power_mw <= b.battery_power_up_mw + 1e-9)
    assert np.all(result.fuel_rate_kg_s >= b.fuel_rate_low_kg_s - 1e-12)
    assert np.all(result.fuel_rate_kg_s <= b.fuel_rate_up_kg_s + 1e-12)
    step = program.n_systems * program.delta
    mass = program.initial_mass_kg - step * np.concatenate(
        ([0.0], np.cumsum(result.fuel_rate_kg_s[:-1])))
    np.testing.assert_allclose(result.mass_kg, mass, rtol=1e-12)
    # Each fuel rate balances the drive power at that mass with that battery power.
    phi = np.maximum(program.fuel_rate(result.mass_kg, result.battery_power_mw),
                     b.fuel_rate_low_kg_s)
    np.testing.assert_allclose(result.fuel_rate_kg_s, phi, rtol=1e-9)
    assert result.fuel_kg == pytest.approx(step * float(np.sum(result.fuel_rate_kg_s)), rel=1e-12)


@functools.cache
def _tuned_instances() -> tuple[HorizonProgram, ...]:
    """The seeded draw of N_INSTANCES tuning-set programs, in order (the split keeps it)."""
    rng = np.random.default_rng(TUNED_SEED)
    return tuple(random_program(rng, architecture=ARCHS[i % 2]) for i in range(N_INSTANCES))


@functools.cache
def _held_out_instances() -> tuple[HorizonProgram, ...]:
    """HELD_OUT_PER_CASE feasible held-out programs per delta in HELD_OUT_DELTAS_S and
    architecture: the generator's own draws, keeping those with the wanted delta."""
    rng = np.random.default_rng(HELD_OUT_SEED)
    out = []
    for delta in HELD_OUT_DELTAS_S:
        def wanted(program: HorizonProgram, delta: float = delta) -> bool:
            return program.delta == delta and oracle_feasible(program)

        for arch in ARCHS:
            out += [held_out_program(rng, arch, feasible=wanted, max_tries=400)
                    for _ in range(HELD_OUT_PER_CASE)]
    return tuple(out)


def _assert_matches_oracle(programs: Sequence[HorizonProgram], label: str) -> None:
    """ADMM optimal (or trivial) within FUEL_RTOL of the oracle, certified, feasible."""
    worst = 0.0
    for i, program in enumerate(programs):
        oracle = solve_oracle(program)
        res = solve_admm(program)
        where = f"{label} instance {i} ({program.architecture}, delta={program.delta})"
        assert oracle.status == SolverStatus.OPTIMAL, f"{where}: {oracle.message}"
        assert res.status in (SolverStatus.OPTIMAL, SolverStatus.TRIVIAL), (
            f"{where}: {res.status.label}: {res.message}")
        rel = abs(res.fuel_kg - oracle.fuel_kg) / oracle.fuel_kg
        worst = max(worst, rel)
        assert rel <= FUEL_RTOL, where
        # The certificate: a bound no higher than the optimum, a gap covering the error.
        assert res.lower_bound_kg <= oracle.fuel_kg * (1 + 1e-9), where
        assert res.fuel_kg - oracle.fuel_kg <= res.duality_gap_kg + 1e-9 * oracle.fuel_kg, where
        assert res.duality_gap_kg <= 1.0001e-5 * res.lower_bound_kg or res.status != (
            SolverStatus.OPTIMAL) or "residuals" in res.message, where
        _assert_dynamics_and_bounds(program, res)
        # Re-simulating ADMM's P_b forward gives the same fuel.
        assert program.simulate(res.battery_power_mw).fuel_kg == pytest.approx(res.fuel_kg,
                                                                               rel=1e-12)
    print(f"worst relative fuel difference ADMM vs oracle over {len(programs)} {label} "
          f"instances: {worst:.2e}")


def test_random_instances_cover_both_architectures_and_every_delta() -> None:
    """The draw the sweep runs on, and its quick part alone, span the tuning set."""
    programs = _tuned_instances()
    for part in (programs, programs[:N_QUICK]):
        archs = [p.architecture for p in part]
        assert archs.count("parallel") == archs.count("series") == len(part) // 2
        assert {p.delta for p in part} == set(SAMPLE_INTERVALS_S)
    held_out = _held_out_instances()
    assert [(p.delta, p.architecture) for p in held_out] == [
        (d, a) for d in HELD_OUT_DELTAS_S for a in ARCHS for _ in range(HELD_OUT_PER_CASE)]
    assert not set(HELD_OUT_DELTAS_S) & set(SAMPLE_INTERVALS_S)


def test_admm_matches_oracle_on_random_instances() -> None:
    """The quick part of the sweep: the first N_QUICK tuning-set instances."""
    _assert_matches_oracle(_tuned_instances()[:N_QUICK], "tuning-set")


@pytest.mark.slow
def test_admm_matches_oracle_on_the_rest_of_the_random_instances() -> None:
    _assert_matches_oracle(_tuned_instances()[N_QUICK:], "tuning-set (rest)")


def test_admm_matches_oracle_on_held_out_sample_intervals() -> None:
    """delta = 45 s and 90 s, outside the tuning set (with its wider draws: saturating gas
    turbine, windmilling)."""
    _assert_matches_oracle(_held_out_instances(), "held-out")


@pytest.mark.parametrize("architecture", ["parallel", "series"])
def test_reference_mission_optimal_and_feasible(architecture: str) -> None:
    program = Mission(Scenario(architecture=architecture)).program
    res = solve_admm(program)
    oracle = solve_oracle(program)
    assert res.status == SolverStatus.OPTIMAL
    assert res.fuel_kg == pytest.approx(oracle.fuel_kg, rel=1e-5)
    _assert_dynamics_and_bounds(program, res)
    # The final energy bound is active at the optimum.
    assert res.energy_mj[-1] == pytest.approx(program.energy_bounds_mj[0], abs=0.05)


def test_kernel_fuel_rate_matches_program() -> None:
    rng = np.random.default_rng(3)
    for arch in ("parallel", "series"):
        for kappa2, nu2, beta2 in ((0.0, 0.0, 0.0), (0.01, 0.02, 0.003)):
            pt = PowertrainParams(motor_kappa0_mw=0.01, motor_kappa1=1.05,
                                  motor_kappa2_per_mw=kappa2, generator_nu2_per_mw=nu2,
                                  fuel_beta2_kg_s_mw2=beta2)
            program = Mission(Scenario(architecture=arch, powertrain=pt)).program
            model = tables_of.model_arrays(program)
            m = rng.uniform(38000, 42000, program.horizon)
            pb = rng.uniform(-1.0, 3.0, program.horizon)
            want = program.fuel_rate_terms(m, pb)
            got = np.array([tables_of.fphi_terms(model, i, m[i], pb[i])
                            for i in range(program.horizon)]).T
            for w, g in zip(want, got, strict=True):
                np.testing.assert_allclose(g, w, rtol=1e-10, atol=1e-14)


def test_structured_solves_match_dense() -> None:
    """Both systems solved at once, each as a dense solve of it: the xi system's (strict
    lower sums) and the zeta system's (lower sums), and with the two swapped."""
    rng = np.random.default_rng(5)
    n = 37
    lower = np.tril(np.ones((n, n)))
    strict = np.tril(np.ones((n, n)), -1)
    systems = [(2.5, 0.7, strict), (0.3, 11.0, lower)]
    for first, second in (systems, systems[::-1]):
        args, want = [], []
        for a, b, mat in (first, second):
            c = rng.normal(size=n)
            inv_d, le = iteration.tridiagonal_factor(a, b, mat is strict, n)
            args += [inv_d, le, c, np.empty(n), np.empty(n)]
            want.append(np.linalg.solve(a * np.eye(n) + b * mat.T @ mat, c))
        iteration.structured_solves(*args)
        for got, w in ((args[3], want[0]), (args[8], want[1])):
            np.testing.assert_allclose(got, w, rtol=1e-9, atol=1e-12)


def test_fuel_rate_convex_along_random_segments() -> None:
    """f_phi is jointly convex in (m, P_b): midpoint values never exceed the chord."""
    rng = np.random.default_rng(11)
    for arch in ("parallel", "series"):
        program = Mission(Scenario(architecture=arch)).program
        b = program.bounds
        n = program.horizon
        for _ in range(20):
            m1, m2 = rng.uniform(37000, 42000, (2, n))
            p1 = rng.uniform(b.battery_power_low_mw, b.battery_power_up_mw)
            p2 = rng.uniform(b.battery_power_low_mw, b.battery_power_up_mw)
            mid = program.fuel_rate(0.5 * (m1 + m2), 0.5 * (p1 + p2))
            chord = 0.5 * (program.fuel_rate(m1, p1) + program.fuel_rate(m2, p2))
            assert np.all(mid <= chord + 1e-12)


def test_status_max_iterations() -> None:
    program = Mission(Scenario()).program
    res = solve_admm(program, AdmmSettings(max_iterations=20, check_interval=10,
                                           dual_passes=0))
    assert res.status == SolverStatus.MAX_ITERATIONS
    assert res.iterations == 20
    assert "iteration limit" in res.message
    # Even then the reported plan is the repaired, feasible one.
    _assert_dynamics_and_bounds(program, res)


def test_status_inaccurate_on_stall() -> None:
    program = Mission(Scenario()).program
    res = solve_admm(program, AdmmSettings(stall_window=10, stall_tolerance=0.5,
                                           check_interval=10, dual_passes=0))
    assert res.status == SolverStatus.INACCURATE
    assert "stalled" in res.message
    assert res.success


def test_status_trivial_with_a_large_battery() -> None:
    sc = Scenario()
    big = Scenario(battery=dataclasses.replace(sc.battery, mass_kg=20000.0))
    program = Mission(big).program
    res = solve_admm(program)
    assert res.status == SolverStatus.TRIVIAL
    np.testing.assert_allclose(res.battery_power_mw, program.bounds.battery_power_up_mw)
    assert res.fuel_kg == pytest.approx(solve_oracle(program).fuel_kg, rel=1e-6)


def test_status_infeasible_when_the_gas_turbine_saturates_beyond_the_battery() -> None:
    # A 2 MW gas turbine cannot carry the 3.5 MW climb; the battery runs out before the top.
    pt = PowertrainParams(gas_turbine_power_bounds_mw=(0.0, 2.0))
    sc = Scenario(powertrain=pt, battery=dataclasses.replace(Scenario().battery, mass_kg=800.0))
    program = Mission(sc).program
    res = solve_admm(program, AdmmSettings(max_iterations=3000))
    assert res.status == SolverStatus.INFEASIBLE
    assert "fuel rate above its bound" in res.message
    assert solve_oracle(program).status == SolverStatus.INFEASIBLE


def test_status_infeasible_by_necessary_conditions() -> None:
    sc = Scenario()
    program = Mission(sc).program
    tight = dataclasses.replace(program, energy_bounds_mj=(350.0, 400.0))
    res = solve_admm(tight)
    # E0 = 1487.5 lies above E_up and the battery cannot drain fast enough in one step.
    assert res.status == SolverStatus.INFEASIBLE
    assert "E_up" in res.message


def test_saturation_and_windmilling_case() -> None:
    """Fig. 11: P_gt <= 3 MW and windmilling; the battery recharges in the descent."""
    pt = PowertrainParams(gas_turbine_power_bounds_mw=(0.0, 3.0))
    sc = Scenario(powertrain=pt, options=ModelOptions(windmilling=True))
    program = Mission(sc).program
    b = program.bounds
    assert np.any(b.fixed)
    res = solve_admm(program)
    oracle = solve_oracle(program)
    assert res.success
    assert res.fuel_kg == pytest.approx(oracle.fuel_kg, rel=FUEL_RTOL)
    _assert_dynamics_and_bounds(program, res)
    fixed = np.flatnonzero(b.fixed)
    assert np.all(res.battery_power_mw[fixed] < 0)  # charging while windmilling
    assert np.all(np.diff(res.energy_mj[fixed]) > 0)
    # Saturation: wherever the turbine is at 3 MW the battery covers the rest.
    assert np.all(res.gas_turbine_power_mw <= 3.0 + 1e-6)


def test_warm_start_converges_faster() -> None:
    """The iterations alone (no dual search): a warm start needs fewer of them."""
    mission = Mission(Scenario())
    program = mission.program
    alone = AdmmSettings(dual_passes=0)
    first = solve_admm_with_state(program, alone)
    assert first.state is not None
    nxt = mission.program_at(1, float(first.result.mass_kg[1]),
                             float(first.result.energy_mj[0]))
    cold = solve_admm(nxt, alone)
    warm = solve_admm(nxt, alone, warm_start=first.state.shifted(1))
    assert warm.fuel_kg == pytest.approx(cold.fuel_kg, rel=FUEL_RTOL)
    assert warm.iterations < cold.iterations


def test_settings_validation_names_the_field() -> None:
    with pytest.raises(ValueError, match="admm.max_iterations"):
        AdmmSettings(max_iterations=0)
    with pytest.raises(ValueError, match="admm.newton_steps"):
        AdmmSettings(newton_steps=0)
    with pytest.raises(ValueError, match="admm.eps_rel"):
        AdmmSettings(eps_abs=0.0, eps_rel=0.0)
    with pytest.raises(ValueError, match="admm.dual_passes"):
        AdmmSettings(dual_passes=-1)


def test_status_error_on_a_non_finite_iterate() -> None:
    program = Mission(Scenario()).program
    alone = AdmmSettings(max_iterations=20, check_interval=10, dual_passes=0)
    first = solve_admm_with_state(program, alone)
    assert first.state is not None
    poisoned = first.state.shifted(0)
    poisoned.lam[0][:] = np.nan
    res = solve_admm(program, AdmmSettings(dual_passes=0), warm_start=poisoned)
    assert res.status == SolverStatus.ERROR
    assert "non-finite" in res.message
    assert not res.success and res.horizon == 0


def test_oracle_status_error_when_its_solver_is_missing() -> None:
    res = solve_oracle(Mission(Scenario()).program, solver="NO_SUCH_SOLVER")
    assert res.status == SolverStatus.ERROR
    assert "solver failed" in res.message


def test_compile_kernel_runs_the_kernel() -> None:
    from hybrid_em.solvers.admm import compile_kernel

    assert compile_kernel() > 0.0


def test_compiled_result_figures_match_the_program() -> None:
    """The power split and energies ADMM reports (repair.finish) are the program's own
    (HorizonProgram.power_split and energy_trajectory), for every architecture and map kind."""
    for arch in ("parallel", "series"):
        for kappa2, nu2, beta2 in ((0.0, 0.0, 0.0), (0.01, 0.02, 0.003)):
            pt = PowertrainParams(motor_kappa2_per_mw=kappa2, generator_nu2_per_mw=nu2,
                                  fuel_beta2_kg_s_mw2=beta2)
            program = Mission(Scenario(architecture=arch, powertrain=pt)).program
            res = solve_admm(program)
            assert res.success, res.message
            split = program.power_split(res.mass_kg, res.battery_power_mw)
            for key, want in split.items():
                np.testing.assert_allclose(getattr(res, key), want, rtol=1e-12, atol=1e-12,
                                           err_msg=f"{arch} {key}")
            np.testing.assert_allclose(
                res.energy_mj, program.energy_trajectory(res.battery_power_mw), rtol=0,
                atol=1e-12)


def _windmilling(architecture: str) -> Scenario:
    s = Scenario(architecture=architecture, sample_interval_s=60.0)
    return dataclasses.replace(s, options=dataclasses.replace(s.options, windmilling=True))


def test_tables_cut_from_the_mission_are_the_tails_own() -> None:
    """tables_of.model_of: a tail's kernel tables cut from the mission program's equal, bit
    for bit, those model_arrays builds for the tail (windmilling, whose drive-power floor
    depends on the state, and quadratic maps take model_arrays itself)."""
    model_of = tables_of.model_of

    rng = np.random.default_rng(3)
    pt = PowertrainParams(motor_kappa2_per_mw=0.01)
    for scenario in (Scenario(architecture="parallel"), Scenario(architecture="series"),
                     Scenario(sample_interval_s=10.0), _windmilling("parallel"),
                     Scenario(powertrain=pt)):
        program = Mission(scenario).program
        for _ in range(10):
            k = int(rng.integers(0, program.horizon))
            tail = program.tail(k, float(rng.uniform(38_000, 42_000)), 900.0)
            for p in (tail, tail.tail(0, tail.initial_mass_kg - 5.0, 800.0)):
                coef, scal = model_of(p)
                want_coef, want_scal = tables_of.model_arrays(p)
                assert coef.flags.c_contiguous
                assert np.array_equal(coef, want_coef) and np.array_equal(scal, want_scal)
                # Kept in the mission's tables, by cut; a windmilling tail's depends on its
                # state, so it is built for each solve.
                assert (model_of(p)[0] is coef) != p.windmilling


def _same(a: object, b: object) -> bool:
    """Equal values of the same type (floats: NaN equal to NaN, arrays bit for bit)."""
    x, y = np.asarray(a), np.asarray(b)
    return (type(a) is type(b) and x.dtype == y.dtype
            and np.array_equal(x, y, equal_nan=x.dtype.kind == "f"))


def test_results_are_built_as_make_result_builds_them() -> None:
    """admm._result (plan figures compiled, the result's dict filled at once) gives, field
    for field, what make_result gives for the same flown plan; plan.new_result is
    SolveResult(**values)."""
    from hybrid_em.program import Trajectory, summarise_violations
    admm = driver
    model_of = tables_of.model_of
    from hybrid_em.solvers.plan import make_result, new_result

    for arch in ARCHS:
        mission = Mission(Scenario(architecture=arch))
        for program in (mission.program, mission.program_at(20, 41_000.0, 900.0)):
            res = solve_admm(program)
            assert res.success, res.message
            flown = np.vstack([res.battery_power_mw, res.mass_kg, res.fuel_rate_kg_s,
                               res.energy_mj])
            tables = model_of(program)
            extra = dict(iterations=7, primal_residual=1e-3, dual_residual=2e-3,
                         lower_bound_kg=1.0, duality_gap_kg=0.5)
            for status in (SolverStatus.OPTIMAL, SolverStatus.MAX_ITERATIONS):
                got = admm._result(program, tables, status, "m", flown, 0.0, **extra)
                n = program.horizon
                lo, up = program.energy_bounds_mj
                prob = np.zeros(layout.PROBLEM_SCALARS)
                prob[[layout.P_E0, layout.P_E_LO, layout.P_E_UP, layout.P_DELTA]] = (
                    program.initial_energy_mj, lo, up, program.delta)
                energy, split, viol = np.empty(n), np.empty((6, n)), np.empty(5)
                rates = repair.finish(tables, flown, program.bounds_rows, prob, energy, split,
                                      viol)
                step = program.n_systems * program.delta
                traj = Trajectory(flown[0], flown[2], flown[1], 0.0, energy, step * rates,
                                  summarise_violations(tuple(viol)))
                want = make_result(program, "admm", status, "m", flown[0], trajectory=traj,
                                   split=dict(zip(admm.SPLIT_NAMES, split, strict=True)),
                                   solve_time_s=got.solve_time_s, **extra)
                for f in dataclasses.fields(want):
                    a, w = getattr(got, f.name), getattr(want, f.name)
                    assert _same(a, w), f.name
                assert got.__dict__.keys() == want.__dict__.keys()
    # new_result: every array given (the dict filled at once) or not (SolveResult's __init__).
    arrays = {f.name: np.arange(3.0) + i for i, f in enumerate(dataclasses.fields(SolveResult))
              if f.name.endswith(("_mw", "_kg_s", "_mj")) or f.name == "mass_kg"}
    for values in ({"solver": "x", "status": SolverStatus.OPTIMAL, "message": "m", **arrays,
                    "iterations": 3},
                   {"solver": "x", "status": SolverStatus.ERROR, "message": "m"}):
        got, want = new_result(dict(values)), SolveResult(**values)  # type: ignore[arg-type]
        assert got.__dict__.keys() == want.__dict__.keys()
        for f in dataclasses.fields(SolveResult):
            assert _same(getattr(got, f.name), getattr(want, f.name)), f.name
