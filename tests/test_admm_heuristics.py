"""Each heuristic of the ADMM on small hand-made inputs with a known answer: the adaptive
penalty rule, the weight fit's pool-adjacent-violators merge, the bracketing search of a
segment's weight, the level plan and the plan repair; and ``newton_steps`` on a Table I
instance.

The model is a hand-made linear one (layout of admm.model): f_phi = 1 + P_drv - (P - a P^2)
with no drive power, so each step's P_b minimising c f_phi + w P_b is (1 - w/c) / (2a), and
with a = 0 (no loss) the minimiser jumps from the upper to the lower bound at w = c.
"""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("numba")

from hybrid_em.mission import Mission  # noqa: E402
from hybrid_em.params import Scenario  # noqa: E402
from hybrid_em.solvers.admm import (  # noqa: E402  # noqa: E402
    AdmmSettings,
    certificate,
    iteration,
    layout,
    model,
    repair,
    solve_admm,
)


def _linear_model(n: int, a_bat: float) -> tuple[np.ndarray, np.ndarray]:
    coef = np.zeros((model.COEF_ROWS, n))
    coef[model.C_K1] = 1.0
    coef[model.C_LIN_K] = 1.0
    coef[model.C_LIN_AM] = 1.0
    coef[model.C_LIN_AP] = 1.0
    scal = np.zeros(9)
    scal[model.S_ARCH] = model.LINEAR
    scal[model.S_A_BAT] = a_bat
    scal[model.S_B1] = 1.0
    return coef, scal


def _bounds(n: int, pb_lo: float, pb_up: float) -> np.ndarray:
    """Fuel-rate bounds far away, so no rate range cuts the power bounds."""
    bnd = np.empty((4, n))
    bnd[layout.B_PHI_LO] = -1e9
    bnd[layout.B_PHI_UP] = 1e9
    bnd[layout.B_PB_LO] = pb_lo
    bnd[layout.B_PB_UP] = pb_up
    return bnd


def _prob(e0: float, e_lo: float, e_up: float) -> np.ndarray:
    prob = np.zeros(layout.PROBLEM_SCALARS)
    prob[[layout.P_M0, layout.P_E0, layout.P_E_LO, layout.P_E_UP, layout.P_STEP,
          layout.P_DELTA]] = (1.0, e0, e_lo, e_up, 1.0, 1.0)
    return prob


def _penalties(lo: float = 1e-3, hi: float = 1e3) -> np.ndarray:
    pen = np.ones((3, 5))
    pen[layout.SIG_LO] = lo
    pen[layout.SIG_HI] = hi
    return pen


def test_penalty_rule_raises_the_lagging_row_and_rescales_its_multiplier() -> None:
    """Row 1's relative residual 100 against the dual's 1: gamma = sqrt(|r| / s) ~ 10 is past
    tau_max = 2, so tau = 2; only row 1 exceeds mu = 5 times the dual: sigma_1 doubles, its
    scaled multiplier halves, the rest stay."""
    pen = _penalties()
    state = np.ones((layout.STATE_ROWS, 3))
    r_blocks = np.array([100.0, 1.0, 1.0, 1.0, 1.0])
    r_tot = float(np.linalg.norm(r_blocks))
    assert iteration.adapt(pen, r_blocks, np.ones(5), 1.0, r_tot, 2.0, 5.0, state)
    assert pen[layout.SIG_NOW].tolist() == [2.0, 1.0, 1.0, 1.0, 1.0]
    assert np.all(state[layout.LAM1] == 0.5)
    assert np.all(state[layout.LAM2:layout.LAM5 + 1] == 1.0)


def test_penalty_rule_takes_gamma_within_tau_max_and_keeps_its_bounds() -> None:
    """gamma = sqrt(4 / 1) = 2 within [1, tau_max = 10) is the factor: with mu = 3 row 1
    (4 > 3 x 1) rises to 2 and rows 2-5 (no residual, the dual's 1 more than 3 x 0) fall to
    1/2, their multipliers doubled; a floor of 0.8 holds them there."""
    pen = _penalties()
    state = np.ones((layout.STATE_ROWS, 2))
    r_blocks = np.array([4.0, 0.0, 0.0, 0.0, 0.0])
    assert iteration.adapt(pen, r_blocks, np.ones(5), 1.0, 4.0, 10.0, 3.0, state)
    assert pen[layout.SIG_NOW].tolist() == [2.0, 0.5, 0.5, 0.5, 0.5]
    assert np.all(state[layout.LAM2] == 2.0)
    pen = _penalties(lo=0.8)
    assert iteration.adapt(pen, r_blocks, np.ones(5), 1.0, 4.0, 10.0, 3.0, state)
    assert pen[layout.SIG_NOW].tolist() == [2.0, 0.8, 0.8, 0.8, 0.8]
    # Nothing to change: no residual lags the other by mu.
    pen = _penalties()
    assert not iteration.adapt(pen, np.ones(5), np.ones(5), 1.0, np.sqrt(5.0), 2.0, 5.0, state)


def test_weight_fit_merges_adjacent_violators() -> None:
    """E touches E_low after step 0 and at the end. Alone, segment 0 spends 10 (w = 1 - 10/5
    = -1) and segment 1 nothing (w = 1): w would rise across a touch of E_low, so the two are
    pooled: 10 over two steps, 5 each, w = 1 - 5/5 = 0 on both."""
    n = 2
    mdl = _linear_model(n, 0.1)
    plan = np.empty((layout.PLAN_ROWS, n))
    plan[layout.PLAN_PB] = (10.0, 0.0)
    plan[layout.PLAN_MASS] = 1.0
    plan[layout.PLAN_PHI] = 5.0
    plan[layout.PLAN_ENERGY] = (0.0, 0.0)
    w = np.full(n, np.nan)
    certificate.fit_weights(mdl, np.ones(n), np.full(n, 0.5), plan, _bounds(n, -10.0, 10.0),
                            _prob(10.0, 0.0, 100.0), w)
    assert w == pytest.approx([0.0, 0.0], abs=1e-9)
    # A plan that ends inside its bounds after its last touch: w = 0 past it (the energy left
    # has no value); the first segment alone spends 2.5 in one step, w = 1 - 2.5/5 = 0.5,
    # which may fall to 0 across its touch of E_low: no merge.
    plan[layout.PLAN_ENERGY] = (7.5, 57.5)
    plan[layout.PLAN_PB] = (2.5, -50.0)
    certificate.fit_weights(mdl, np.ones(n), np.full(n, 0.5), plan,
                            _bounds(n, -100.0, 10.0), _prob(10.0, 7.5, 100.0), w)
    assert w == pytest.approx([0.5, 0.0], abs=1e-9)


def test_segment_weight_newton_and_bracketing() -> None:
    """Two steps, spend 2: each minimiser (1 - w)/0.2 = 1 at w = 0.8 (Newton). Without loss
    (a = 0) each minimiser jumps from +1 to -1 at w = 1, so no w spends 0 exactly: the search
    brackets the jump and bisects to it."""
    n = 2
    ones, zeros = np.ones(n), np.zeros(n)
    v, total, slope = certificate._segment_weight(_linear_model(n, 0.1), ones, zeros, ones,
                                                  np.full(n, -10.0), np.full(n, 10.0), 0, n,
                                                  2.0, 0.3)
    assert v == pytest.approx(0.8, abs=1e-10)
    assert total == pytest.approx(2.0) and slope == pytest.approx(-10.0)
    v, total, _ = certificate._segment_weight(_linear_model(n, 0.0), ones, zeros, ones,
                                              np.full(n, -1.0), np.full(n, 1.0), 0, n, 0.0, 0.3)
    assert v == pytest.approx(1.0, abs=1e-9)
    assert total in (-2.0, 2.0)


def test_level_plan_moves_the_minimisers_by_one_constant() -> None:
    """At weights w = 0 each minimiser is 5: the constant s with 2 x 5 (1 - s) = 4 (the plan's
    energy) is 0.6, each step 2; asked to spend at least 6, each step 3."""
    n = 2
    mdl = _linear_model(n, 0.1)
    flown = np.empty((layout.PLAN_ROWS, n))
    flown[layout.PLAN_PB] = (3.0, 1.0)
    flown[layout.PLAN_MASS] = 1.0
    flown[layout.PLAN_PHI] = 5.0
    flown[layout.PLAN_ENERGY] = (7.0, 6.0)
    bnd = _bounds(n, -10.0, 10.0)
    plan = np.empty(n)
    certificate.level_plan(mdl, np.ones(n), np.zeros(n), flown, bnd, 0.0, plan)
    assert plan == pytest.approx([2.0, 2.0], abs=1e-9)
    certificate.level_plan(mdl, np.ones(n), np.zeros(n), flown, bnd, 6.0, plan)
    assert plan == pytest.approx([3.0, 3.0], abs=1e-9)


def test_repair_plan_clips_then_stops_at_the_energy_bounds() -> None:
    lo, up = np.full(3, -2.0), np.full(3, 4.0)
    out = np.empty(3)
    repair.repair_plan(np.array([5.0, 5.0, -20.0]), lo, up, 10.0, 2.0, 12.0, 1.0, out)
    assert out.tolist() == [4.0, 4.0, -2.0]  # clipped; E 6, 2, 4 within [2, 12]
    repair.repair_plan(np.array([4.0, 4.0, 4.0]), lo, up, 10.0, 2.0, 12.0, 1.0, out)
    assert out.tolist() == [4.0, 4.0, 0.0]  # the third step would take E to -2: cut to 0
    repair.repair_plan(np.array([-2.0, 0.0, 0.0]), lo, up, 10.0, 2.0, 11.0, 1.0, out)
    assert out.tolist() == [-1.0, 0.0, 0.0]  # charging stops at E_up = 11


def test_newton_steps_change_the_iterations_on_a_table_i_instance() -> None:
    """A Table I instance takes the setting's Newton steps per sub-problem (the linear-map
    loops at the default 2, the per-step path at other counts)."""
    program = Mission(Scenario()).program
    assert model.linear_maps(program)
    runs = {k: solve_admm(program, AdmmSettings(newton_steps=k, dual_passes=0))
            for k in (1, 2, 3)}
    assert runs[2].success and runs[3].success
    # The iterates differ (the counts, in whole check intervals, may not).
    ends = {k: (r.iterations, r.primal_residual) for k, r in runs.items()}
    assert len(set(ends.values())) == 3, ends
