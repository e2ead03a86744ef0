"""The penalty rule row by row (``AdmmSettings.penalty_rule = "rows"``): its update on
hand-made residuals with a known answer, each row's own dual residual from a batch of
iterations, and the iterations alone (no dual search) on Table I's mission and on held-out
instances against Section V's shared rule: fewer in both architectures, every solve
certified and within 1e-5 of a tight oracle solve.
"""
from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest

pytest.importorskip("numba")

from hybrid_em.mission import Mission  # noqa: E402
from hybrid_em.params import Scenario  # noqa: E402
from hybrid_em.program import HorizonProgram  # noqa: E402
from hybrid_em.result import SolveResult, SolverStatus  # noqa: E402
from hybrid_em.solvers.admm import AdmmSettings, iteration, layout, solve_admm  # noqa: E402
from hybrid_em.solvers.oracle import solve_oracle  # noqa: E402
from hybrid_em.studies.instances import held_out_program  # noqa: E402

ALONE = AdmmSettings(dual_passes=0)
"""The iterations alone with the default (row by row) rule."""
SHARED = dataclasses.replace(ALONE, penalty_rule="shared", penalty_update_interval=20,
                             tau_max=2.0, mu=5.0, over_relaxation=1.6)
"""Section V's shared rule with the settings it was tuned with."""
TIGHT = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}
HELD_OUT_SEED = 4242
"""Not the seed of any other test's held-out draw."""


def _penalties(lo: float = 1e-3, hi: float = 1e3) -> np.ndarray:
    return layout.fresh_penalties(np.ones(5), np.sqrt(lo * hi) * np.ones(5),
                                  np.sqrt(hi / lo))


def test_each_row_follows_its_own_residuals() -> None:
    """Row 1 lags its own dual by 16 (factor sqrt(16) = 4, capped at tau_max = 3), row 2's
    dual lags it by 4 (factor 2), row 3 is within mu = 3, row 4 has no dual residual (tau_max
    up) and row 5 no primal one (tau_max down, to the floor 0.5): the multipliers rescaled by
    sigma_old / sigma_new."""
    pen = _penalties(lo=0.5, hi=2e3)
    state = np.ones((layout.STATE_ROWS, 4))
    rel_r = np.array([16.0, 1.0, 2.0, 1.0, 0.0])
    rel_d = np.array([1.0, 4.0, 1.0, 0.0, 1.0])
    assert iteration.adapt_rows(pen, rel_r, rel_d, 3.0, 3.0, state)
    assert pen[layout.SIG_NOW].tolist() == [3.0, 0.5, 1.0, 3.0, 0.5]
    np.testing.assert_allclose(state[layout.LAM1:layout.LAM5 + 1, 0],
                               [1 / 3, 2.0, 1.0, 1 / 3, 2.0])
    # Balanced rows (within mu of each other) change nothing.
    pen = _penalties()
    assert not iteration.adapt_rows(pen, np.array([1.0, 2.0, 0.5, 1.0, 1.0]), np.ones(5), 3.0,
                                    3.0, state)
    assert pen[layout.SIG_NOW].tolist() == [1.0] * 5


def test_a_row_that_swings_back_takes_smaller_steps() -> None:
    """Row 1 pushed up, down, up, down with a residual ratio of 100 (factor 10 wanted, tau_max
    = 4): 4 up, then the allowance's square root at each reversal, 2 down, sqrt 2 up, 2^(1/4)
    down; rows 2-5 balanced stay. The allowance is the row's own: row 2 then goes down by 4."""
    pen = _penalties()
    state = np.ones((layout.STATE_ROWS, 2))
    ones = np.ones(5)
    up = np.array([100.0, 1.0, 1.0, 1.0, 1.0])
    down = np.array([0.01, 1.0, 1.0, 1.0, 1.0])
    factors = []
    for rel_r in (up, down, up, down):
        before = pen[layout.SIG_NOW, 0]
        assert iteration.adapt_rows(pen, rel_r, ones, 4.0, 3.0, state)
        factors.append(pen[layout.SIG_NOW, 0] / before)
    np.testing.assert_allclose(factors, [4.0, 0.5, 2 ** 0.5, 2 ** -0.25])
    assert pen[layout.SIG_NOW, 1:].tolist() == [1.0] * 4
    assert iteration.adapt_rows(pen, np.array([1.0, 0.01, 1.0, 1.0, 1.0]), ones, 4.0, 3.0,
                                state)
    assert pen[layout.SIG_NOW, 1] == 0.25


def test_a_row_without_a_change_has_no_dual_residual() -> None:
    """_own_duals on a state whose second blocks (f_phi, m, E, phi, P_b) moved by known
    amounts from the previous iteration's: each row's dual residual is the norm of its own
    change over its tolerance, its primal one the given norm over its tolerance."""
    n = 4
    state = np.zeros((layout.STATE_ROWS, n))
    scratch = np.zeros((layout.SCRATCH_ROWS, n))
    now = (layout.T_F, layout.MASS, layout.ENERGY, layout.PHI, layout.PB)
    before = (layout.T_PREV_F, layout.T_PREV_MASS, layout.T_PREV_ENERGY, layout.T_PREV_PHI,
              layout.T_PREV_PB)
    moves = (0.0, 1.0, 2.0, 0.0, 0.5)
    for k, (row, prev, move) in enumerate(zip(now, before, moves, strict=True)):
        (scratch if row == layout.T_F else state)[row] = 10.0 + k + move
        scratch[prev] = 10.0 + k
    eps_rel = 1e-3
    eps_p = np.full(5, eps_rel * 2.0)  # each row's values' scale 2
    r_blocks = np.array([1.0, 0.0, 0.0, 3.0, 0.0])
    rel_r, rel_d = np.empty(5), np.empty(5)
    iteration._own_duals(state, scratch, np.ones(5), eps_p, 0.0, eps_rel, rel_r, rel_d,
                         r_blocks)
    np.testing.assert_allclose(rel_r, r_blocks / eps_p)
    # Multipliers 0: each tolerance is eps_rel times the values' scale 2.
    np.testing.assert_allclose(rel_d, np.array(moves) * math.sqrt(n) / (eps_rel * 2.0))


def test_a_penalty_rule_out_of_the_list_is_refused() -> None:
    with pytest.raises(ValueError, match=r"admm.penalty_rule='fast': must be one of"):
        AdmmSettings(penalty_rule="fast")


@functools.cache
def _table_i(architecture: str, n: int) -> HorizonProgram:
    delta = 3600.0 / n
    mission = Mission(Scenario(architecture=architecture, sample_interval_s=delta))
    assert mission.n_steps == n
    return mission.program


@functools.cache
def _held_out(architecture: str, count: int) -> tuple[HorizonProgram, ...]:
    rng = np.random.default_rng(HELD_OUT_SEED + (architecture == "series"))
    return tuple(held_out_program(rng, architecture) for _ in range(count))


def _optimum(program: HorizonProgram) -> float:
    tight = solve_oracle(program, "CLARABEL", **TIGHT)
    return (tight if tight.status == SolverStatus.OPTIMAL else solve_oracle(program)).fuel_kg


def _certified(program: HorizonProgram, res: SolveResult, opt: float) -> None:
    """Certified at eps_gap by iterating: within 1e-5 of the optimum, the bound below it."""
    where = f"{program.architecture} N={program.horizon}: {res.message}"
    assert res.status == SolverStatus.OPTIMAL and "certified in" in res.message, where
    assert res.iterations > 0, where
    assert abs(res.fuel_kg - opt) <= 1e-5 * opt, where
    assert res.lower_bound_kg <= opt * (1 + 1e-9), where


def _iterations(programs: tuple[HorizonProgram, ...], optima: list[float],
                settings: AdmmSettings) -> int:
    total = 0
    for program, opt in zip(programs, optima, strict=True):
        res = solve_admm(program, settings)
        _certified(program, res, opt)
        total += res.iterations
    return total


@pytest.mark.parametrize("architecture", ["parallel", "series"])
def test_fewer_iterations_than_the_shared_rule_on_held_out_instances(architecture: str) -> None:
    """Eight held-out instances (other sample intervals, a saturating gas turbine,
    windmilling): together fewer iterations than Section V's rule, every one certified."""
    programs = _held_out(architecture, 8)
    optima = [_optimum(p) for p in programs]
    rows = _iterations(programs, optima, ALONE)
    shared = _iterations(programs, optima, SHARED)
    print(f"{architecture}: {rows} iterations row by row, {shared} shared")
    assert rows < shared


@pytest.mark.parametrize("n", [60, 360])
def test_series_iterations_on_table_i(n: int) -> None:
    """Table I's mission: series certified by iterating in fewer iterations than with the
    shared rule (parallel's printed beside)."""
    series = solve_admm(_table_i("series", n), ALONE)
    parallel = solve_admm(_table_i("parallel", n), ALONE)
    shared = solve_admm(_table_i("series", n), SHARED)
    for arch, res in (("series", series), ("parallel", parallel)):
        _certified(_table_i(arch, n), res, _optimum(_table_i(arch, n)))
    print(f"N={n}: series {series.iterations}, parallel {parallel.iterations}, series with "
          f"the shared rule {shared.iterations}")
    assert series.iterations < shared.iterations


@pytest.mark.slow
def test_series_iterations_on_table_i_at_3600_steps() -> None:
    program = _table_i("series", 3600)
    rows, shared = solve_admm(program, ALONE), solve_admm(program, SHARED)
    _certified(program, rows, _optimum(program))
    assert rows.iterations < shared.iterations
