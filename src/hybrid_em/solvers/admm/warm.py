"""The start of a solve of the compiled ADMM: what a solve needs before (and often instead
of) iterating, in one call (:func:`begin`).

Measured noise moves the state a little, so the previous step's plan is often still within
eps_gap of the new optimum: :func:`warm_certificate` repairs, flies and bounds the shifted
plan before any iteration; the certificate then holds at iteration 0, and the step costs one
flight of the plan and one bound instead of a block of iterations.

The same pass is a solver of its own (:func:`dual_search`): the Lagrangian dual over the
energy weights, searched by the certificate's one-dimensional fits, with the level plan (the
dual's primal) flown and bounded at each pass. From a cold start (the usable energy spread
evenly, no weights) it certifies the Table I instances in 3-4 passes, each a few linear
sweeps of the horizon; the ADMM iterations are its fall-back when it does not certify.

Arrays by their layout names (:mod:`.layout`).
"""

from __future__ import annotations

import math

import numpy as np

from ...jit import kernel
from .certificate import certified, energy_weights, fit_weights, level_plan, lower_bound
from .layout import (
    B_PB_LO,
    B_PB_UP,
    B_PHI_LO,
    CERT_WEIGHTS,
    CHECK_ABOVE_UP,
    CHECK_BELOW_LOW,
    CHECK_TRIVIAL,
    CHI,
    ENERGY,
    LAM1,
    LAM3,
    MASS,
    P_DELTA,
    P_DUAL_PASSES,
    P_E0,
    P_E_LO,
    P_E_UP,
    P_EPS_GAP,
    P_FEAS_KG_S,
    P_M0,
    P_M_FLOOR,
    P_SIGMA3,
    P_STEP,
    P_TOL_MJ,
    PB,
    PHI,
    PLAN_ENERGY,
    PLAN_MASS,
    PLAN_PB,
    PLAN_PHI,
    PLAN_ROWS,
    PROBLEM_SCALARS,
    STATE_ROWS,
    XI,
    ZETA,
)
from .model import COEF_ROWS, fphi
from .repair import (
    copy_row,
    copy_rows,
    energy_check,
    finish,
    simulate_plan,
    start_values,
)

OUT_STATE = 0
"""The rows of :func:`begin`'s output block: the solver state (STATE_ROWS rows) ..."""
OUT_BEST = STATE_ROWS
"""... the best plan (PLAN_ROWS rows) ..."""
OUT_ENERGY = OUT_BEST + PLAN_ROWS
"""... the flown plan's E_1 ... E_N ..."""
OUT_SPLIT = OUT_ENERGY + 1
"""... its power split (repair.finish's six SPLIT_* rows) ..."""
OUT_WEIGHTS = OUT_SPLIT + 6
"""... the energy weights of the best bound ..."""
OUT_MODEL = OUT_WEIGHTS + 1
"""... and the step's model table (model.COEF_ROWS rows)."""
OUT_ROWS = OUT_MODEL + COEF_ROWS
FIG_VIOLATION = 0
"""The entries of :func:`begin`'s figures: the flown plan's five violations ..."""
FIG_PROBLEM = 5
"""... and the problem's scalars (layout's P_* entries)."""
FIGURES = FIG_PROBLEM + PROBLEM_SCALARS


@kernel()
def prepare(model, warm_state, bnd, prob, state, best):  # type: ignore[no-untyped-def]
    """The set-up of a solve in one call: repair.energy_check (code, step), then the state
    (``warm_state`` copied when it fits and the plan is not trivial, else zeros with no
    certificate weights; the trivial plan flown into ``best`` and the state's primal rows),
    and repair.start_values, whose mass floor goes into prob[P_M_FLOOR]; returns (code,
    step, phi_s, p_s)."""
    pb_lo, pb_up = bnd[B_PB_LO], bnd[B_PB_UP]
    n = pb_lo.shape[0]
    code, where = energy_check(pb_lo, pb_up, prob[P_E0], prob[P_E_LO], prob[P_E_UP],
                               prob[P_DELTA], prob[P_TOL_MJ])
    if code == CHECK_BELOW_LOW or code == CHECK_ABOVE_UP:  # noqa: SIM109 - numba
        _zero(state)
        return code, where, 0.0, 0.0
    trivial = code == CHECK_TRIVIAL
    warm = warm_state.shape[1] == n and not trivial
    if warm:
        copy_rows(warm_state, state)
    else:
        _zero(state)
        state[CERT_WEIGHTS, :] = np.nan
    if trivial:
        # Section V's shortcut (see driver.solve_admm_with_state).
        simulate_plan(model, pb_up, bnd, prob, best)
        copy_row(best[PLAN_PHI], state[XI])
        copy_row(best[PLAN_PB], state[ZETA])
        copy_row(best[PLAN_ENERGY], state[ENERGY])
        copy_row(best[PLAN_PHI], state[PHI])
        copy_row(best[PLAN_MASS], state[MASS])
        copy_row(best[PLAN_PB], state[PB])
    phi_s, p_s, m_floor = start_values(model, bnd, prob, not warm and not trivial, state)
    prob[P_M_FLOOR] = m_floor
    return code, where, phi_s, p_s


@kernel(inline="always")
def _zero(a):  # type: ignore[no-untyped-def]
    """a[k, i] = 0 throughout (a loop, as repair.copy_rows)."""
    for k in range(a.shape[0]):
        for i in range(a.shape[1]):
            a[k, i] = 0.0


@kernel()
def respread(pb_in, phi_in, pb_lo, pb_up, phi_lo, e0, delta, final_energy, floor_aware,
             pb):  # type: ignore[no-untyped-def]
    """The warm plan with the energy it would leave over (or lack) at the end, against the
    final energy it was planned to reach, spread evenly over its free steps, clipped to the
    bounds (one pass); into ``pb``. Free: P_b strictly inside its bounds and, when
    ``floor_aware``, the fuel rate ``phi_in`` above its floor (there more battery power saves
    no fuel: energy spread onto such steps is wasted, the plan ends above E_low and its
    weights fit a free end). The measured energy differs from the predicted one by the noise:
    spent evenly, that difference costs second-order fuel, cut from the last steps by the
    repair, first-order."""
    n = pb_in.shape[0]
    used = 0.0
    free = 0
    for i in range(n):
        used += pb_in[i]
        if _spreadable(pb_in[i], phi_in[i], pb_lo[i], pb_up[i], phi_lo[i], floor_aware):
            free += 1
    surplus = e0 - delta * used - final_energy
    shift = surplus / (delta * free) if free > 0 else 0.0
    for i in range(n):
        p = pb_in[i]
        if _spreadable(p, phi_in[i], pb_lo[i], pb_up[i], phi_lo[i], floor_aware):
            p = min(max(p + shift, pb_lo[i]), pb_up[i])
        pb[i] = p


@kernel()
def _spreadable(p, phi, lo, up, phi_lo, floor_aware):  # type: ignore[no-untyped-def]
    """A step :func:`respread` may move: P_b strictly inside its bounds and, when
    ``floor_aware``, the fuel rate above its floor."""
    return lo < p < up and (not floor_aware or phi > phi_lo * (1.0 + 1e-7))


@kernel()
def warm_certificate(model, pb_in, w, bnd, prob, final_energy, best,
                     bound):  # type: ignore[no-untyped-def]
    """Try to certify a warm start without iterating; returns (certified, fuel, bound).

    The warm plan is repaired and flown into ``best`` (PLAN_* rows, as iteration.run keeps
    its best plan) and bounded as run's checks do: with the energy weights ``w`` given (the
    last certificate's, or the ADMM's multipliers'), then with weights refitted to the plan.
    If the gap is still open, the plan is polished once (certificate.level_plan: the dual's
    primal at those weights, spending at least the energy down to ``final_energy``, where
    the previous plan meant to end: optimal up to the mass and segment changes the noise
    made), flown and bounded again; the better plan stays in ``best``. A plan still over its
    fuel-rate bound once flown (repair.simulate_plan) is no candidate (fuel inf). ``w`` is
    left holding the weights of the best bound (those of the certificate when it holds);
    ``bound``: a lower bound known already (-inf: none), kept when no evaluation here beats
    it."""
    n = pb_in.shape[0]
    fuel, _, excess = simulate_plan(model, pb_in, bnd, prob, best)
    if not excess <= prob[P_FEAS_KG_S]:
        fuel = np.inf
    omega = np.empty(n)
    weight = np.empty(n)
    kept = w.copy()
    done, bound = _bound_twice(model, w, kept, omega, weight, best, bnd, prob, fuel, bound)
    if not done:
        better, fuel = _polish(model, weight, w, best, bnd, prob, final_energy, fuel,
                               np.empty(n))
        if better:
            done, bound = _bound_twice(model, w, kept, omega, weight, best, bnd, prob, fuel,
                                       bound)
    copy_row(kept, w)
    return done, fuel, bound


@kernel()
def _polish(model, weight, w, best, bnd, prob, final_energy, fuel,
            plan):  # type: ignore[no-untyped-def]
    """The best plan polished at the weights (certificate.level_plan, with the bound's fuel
    weights ``weight``, spending at least the energy down to ``final_energy``) into ``plan``
    and flown; into ``best`` when feasible and lighter than ``fuel``. Returns (better, fuel)."""
    aim = (prob[P_E0] - min(max(final_energy, prob[P_E_LO]), prob[P_E_UP])) / prob[P_DELTA]
    level_plan(model, weight, w, best, bnd, aim, plan)
    trial = np.empty((PLAN_ROWS, plan.shape[0]))
    polished, _, excess = simulate_plan(model, plan, bnd, prob, trial)
    if excess <= prob[P_FEAS_KG_S] and polished < fuel:
        copy_rows(trial, best)
        return True, polished
    return False, fuel


@kernel()
def shifted_certificate(model, pb_in, w, bnd, prob, final_energy,
                        best):  # type: ignore[no-untyped-def]
    """:func:`warm_certificate` of a shifted plan whose weights ``w`` are those of the
    certificate it had; returns (certified, fuel, bound). The noise moved the optimum by
    little, so the weights still price the energy: the plan, flown into ``best``, is bounded
    at them and, when that leaves the gap open, polished at them (certificate.level_plan,
    with the bound's fuel weights) before any refit, flown and bounded at them again (the
    better plan stays in ``best``). Only when neither certifies does warm_certificate refit
    the weights to the best plan (``w`` then left as it leaves them)."""
    n = pb_in.shape[0]
    eps_gap = prob[P_EPS_GAP]
    fuel, _, excess = simulate_plan(model, pb_in, bnd, prob, best)
    if not excess <= prob[P_FEAS_KG_S]:
        fuel = np.inf
    omega = np.empty(n)
    weight = np.empty(n)
    bound = lower_bound(model, w, best, bnd, prob, omega, weight)
    if certified(fuel, bound, eps_gap):
        return True, fuel, bound
    if not bound > -np.inf:  # NaN: weights that price nothing; refit them
        return warm_certificate(model, pb_in, w, bnd, prob, final_energy, best, -np.inf)
    plan = np.empty(n)
    better, fuel = _polish(model, weight, w, best, bnd, prob, final_energy, fuel, plan)
    if better:
        value = lower_bound(model, w, best, bnd, prob, omega, weight)
        if value > bound:
            bound = value
        if certified(fuel, bound, eps_gap):
            return True, fuel, bound
    copy_row(best[PLAN_PB], plan)
    return warm_certificate(model, plan, w, bnd, prob, final_energy, best, bound)


@kernel()
def _bound_twice(model, w, kept, omega, weight, best, bnd, prob, fuel,
                 bound):  # type: ignore[no-untyped-def]
    """Bound the plan in ``best`` at the weights ``w``, refit them to the plan and bound it
    again (``w`` keeps the refit, ``kept`` the weights of the best bound, ``bound``
    included); returns (certified, the best bound)."""
    eps_gap = prob[P_EPS_GAP]
    for _ in range(2):
        value = lower_bound(model, w, best, bnd, prob, omega, weight)
        if value > bound:
            bound = value
            copy_row(w, kept)
        if certified(fuel, bound, eps_gap):
            return True, bound
        fit_weights(model, weight, omega, best, bnd, prob, w)
    return False, bound


@kernel()
def dual_search(model, pb_in, w, bnd, prob, final_energy, best, passes,
                bound):  # type: ignore[no-untyped-def]
    """The dual's search: up to ``passes`` passes of :func:`warm_certificate`, the first from
    the battery plan ``pb_in``, each later one from the best plan so far (in ``best``) and the
    weights of the best bound (in ``w``); the bound is kept across passes. Stops when the
    plan is certified, or when a pass improves neither the plan's fuel nor the bound (the
    fits have converged short of the certificate). Returns (certified, fuel, bound, passes
    made)."""
    pb = pb_in.copy()
    fuel = np.inf
    done = False
    made = 0
    for _ in range(passes):
        done, value, low = warm_certificate(model, pb, w, bnd, prob, final_energy, best, bound)
        made += 1
        progress = value < fuel or low > bound
        fuel = min(fuel, value)
        bound = max(bound, low)
        if done or certified(fuel, bound, prob[P_EPS_GAP]):
            done = True
            break
        if not progress:
            break
        copy_row(best[PLAN_PB], pb)
    return done, fuel, bound, made


@kernel()
def cold_plan(bnd, prob, pb):  # type: ignore[no-untyped-def]
    """The dual's cold start: the usable energy (E0 down to E_low) spread evenly over the
    horizon, each step clipped to its power bounds (the repair keeps E within its bounds),
    into ``pb``."""
    pb_lo, pb_up = bnd[B_PB_LO], bnd[B_PB_UP]
    n = pb.shape[0]
    even = (prob[P_E0] - prob[P_E_LO]) / (n * prob[P_DELTA])
    for i in range(n):
        pb[i] = min(max(even, pb_lo[i]), pb_up[i])


@kernel()
def certified_state(model, best, w, state):  # type: ignore[no-untyped-def]
    """The solver state at a plan certified by the dual (``best``, PLAN_* rows): the primal
    rows at the plan, the multipliers 0 and the certificate's weights ``w``, from which the
    next MPC step starts warm."""
    n = best.shape[1]
    for i in range(n):
        phi = best[PLAN_PHI, i]
        p = best[PLAN_PB, i]
        state[CHI, i] = max(phi - fphi(model, i, best[PLAN_MASS, i], p), 0.0)
        state[XI, i] = phi
        state[ZETA, i] = p
        state[ENERGY, i] = best[PLAN_ENERGY, i]
        state[PHI, i] = phi
        state[MASS, i] = best[PLAN_MASS, i]
        state[PB, i] = p
        for k in range(5):
            state[LAM1 + k, i] = 0.0
        state[CERT_WEIGHTS, i] = w[i]


@kernel()
def begin(table, first, scal, warm_state, bnd, out, figures, m0, e0, e_lo, e_up, step, delta,
          tol_mj, eps_gap, feas_kg_s, sigma3, dual_passes):  # type: ignore[no-untyped-def]
    """A solve up to its iterations, in one call. Each array a compiled call returns is boxed
    (a few hundred ns), and each NumPy call of the caller's runs cold after the plant's step
    (several us in flight): the caller allocates the two arrays, the problem's scalars come
    as arguments, and the step's model is cut here.

    Into the output block ``out`` (OUT_ROWS x n): the step's model table (OUT_MODEL rows:
    columns first ... first + n - 1 of ``table``, a mission's whole table at a
    shrinking-horizon step's first column; model.model_source), the state (OUT_STATE rows),
    the best plan (OUT_BEST), the energy weights of the best bound (OUT_WEIGHTS); into
    ``figures`` (FIGURES entries) the problem's scalars (FIG_PROBLEM: layout's P_* entries,
    the mass floor P_M_FLOOR from repair.start_values) and the violations. Then
    :func:`prepare`, the trivial plan or, from a fitting warm state, :func:`respread` and
    :func:`shifted_certificate` (:func:`warm_certificate` when the state has no
    certificate's weights), and then (cold, or the warm start not certified) up to
    ``dual_passes`` passes of :func:`dual_search` (cold: from :func:`cold_plan`); when one of
    them is the answer (``done``), the flown plan's figures (repair.finish into the
    OUT_ENERGY and OUT_SPLIT rows and FIG_VIOLATION) and, after the dual's search, the state
    at its plan (:func:`certified_state`). Returns (code, step, phi_s, p_s, done, fuel,
    bound, sum of the fuel rates, iterate objective, the dual's passes). Without a
    certificate the best plan, ``fuel`` and ``bound`` are the best plan and bound found
    (fuel inf, bound -inf: none), which the iterations start from.
    """
    n = bnd.shape[1]
    coef = out[OUT_MODEL:OUT_MODEL + COEF_ROWS]
    for r in range(COEF_ROWS):
        for i in range(n):
            coef[r, i] = table[r, first + i]
    model = (coef, scal)
    prob = figures[FIG_PROBLEM:]
    violation = figures[FIG_VIOLATION:FIG_PROBLEM]
    prob[P_M0] = m0
    prob[P_E0] = e0
    prob[P_E_LO] = e_lo
    prob[P_E_UP] = e_up
    prob[P_STEP] = step
    prob[P_DELTA] = delta
    prob[P_M_FLOOR] = 0.0
    prob[P_TOL_MJ] = tol_mj
    prob[P_EPS_GAP] = eps_gap
    prob[P_FEAS_KG_S] = feas_kg_s
    prob[P_SIGMA3] = sigma3
    prob[P_DUAL_PASSES] = dual_passes
    pb_lo, pb_up, phi_lo = bnd[B_PB_LO], bnd[B_PB_UP], bnd[B_PHI_LO]
    state = out[OUT_STATE:OUT_STATE + STATE_ROWS]
    best = out[OUT_BEST:OUT_BEST + PLAN_ROWS]
    w = out[OUT_WEIGHTS]
    code, where, phi_s, p_s = prepare(model, warm_state, bnd, prob, state, best)
    done = False
    fuel = np.inf
    bound = -np.inf
    rates = 0.0
    objective = 0.0
    passes = 0
    for i in range(n):
        w[i] = 0.0
    if code == CHECK_BELOW_LOW or code == CHECK_ABOVE_UP:  # noqa: SIM109 - numba
        return code, where, phi_s, p_s, done, fuel, bound, rates, objective, passes
    if code == CHECK_TRIVIAL:
        done = True
    elif eps_gap > 0.0:
        plan = np.empty(n)
        warm = warm_state.shape[1] == n
        final_energy = e_lo
        if warm:
            final_energy = state[ENERGY, n - 1]
            # The surplus spread over the steps above their rate floor, then (when that plan
            # is not certified) over every step inside its power bounds: in the bench's noisy
            # loops each rule alone left warm steps iterating that the other certifies.
            for floor_aware in (True, False):
                respread(state[PB], state[PHI], pb_lo, pb_up, phi_lo, e0, delta, final_energy,
                         floor_aware, plan)
                copy_row(state[CERT_WEIGHTS], w)
                if math.isfinite(w[0]):
                    done, fuel, low = shifted_certificate(model, plan, w, bnd, prob,
                                                          final_energy, best)
                else:
                    energy_weights(prob[P_SIGMA3], state[LAM3], delta, w)
                    done, fuel, low = warm_certificate(model, plan, w, bnd, prob,
                                                       final_energy, best, -np.inf)
                bound = max(bound, low)
                if done:
                    break
            copy_row(best[PLAN_PB], plan)
        else:
            cold_plan(bnd, prob, plan)
        if not done and dual_passes > 0:
            done, fuel, bound, passes = dual_search(model, plan, w, bnd, prob, final_energy,
                                                    best, dual_passes, bound)
            if not done and final_energy > e_lo:
                # The previous plan left energy over (a trivial one ends where the battery's
                # power bound left it, which no longer holds once E_low binds): the search
                # again from the same plan and weights, levelled down to E_low; its plan
                # taken when it certifies or is better.
                w_low = w.copy()
                low_best = np.empty((PLAN_ROWS, n))
                done, value, bound, more = dual_search(model, plan, w_low, bnd, prob, e_lo,
                                                       low_best, dual_passes, bound)
                passes += more
                if done or value < fuel:
                    fuel = value
                    copy_rows(low_best, best)
                    copy_row(w_low, w)
            if done:
                certified_state(model, best, w, state)
        for i in range(n):
            objective += step * state[XI, i]
        # The next warm start's first bound: this certificate's weights, or (after
        # iterations, which refresh the multipliers) the ADMM's own.
        if done:
            copy_row(w, state[CERT_WEIGHTS])
        else:
            state[CERT_WEIGHTS, :] = np.nan
    if done:
        rates = finish(model, best, bnd, prob, out[OUT_ENERGY],
                       out[OUT_SPLIT:OUT_SPLIT + 6], violation)
    return code, where, phi_s, p_s, done, fuel, bound, rates, objective, passes
