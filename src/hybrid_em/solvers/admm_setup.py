"""What a warm-started ADMM solve needs before (and instead of) iterating, kept cheap.

- :func:`model_of`: the kernel's coefficient tables of a program. A shrinking-horizon program
  (``HorizonProgram.tail``) remembers the mission program it was cut from; when that one's
  table is the same at every state (no windmilling: no step's drive-power floor depends on the
  mass) its table is computed once and each tail takes a contiguous copy of its columns, the
  very numbers ``admm_kernel.model_arrays`` would compute for the tail.
- :func:`warm_certificate`: the shifted warm start's plan repaired, flown and bounded before
  any iteration. Measured noise moves the state a little, so the previous step's plan is often
  still within eps_gap of the new optimum: the certificate then holds at iteration 0, and the
  step costs one flight of the plan and one bound instead of a block of iterations.
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import kernel as jit
from ..program import HorizonProgram
from . import admm_kernel as kernel
from .admm_kernel import (
    _argmin_power,
    certified,
    energy_check,
    energy_weights,
    finish,
    fit_weights,
    lower_bound,
    rate_ranges,
    row,
    scalars,
    simulate_plan,
    start_values,
)

STATE_ROWS = 13
"""Rows of a solver state (admm.AdmmState.data): chi, xi, zeta, E, phi, m, P_b, the five scaled
multipliers, and W_ROW."""
W_ROW = 12
"""The energy weights of the certificate that ended the last solve (NaN when it iterated: the
ADMM's multipliers are fresher then); the next warm start bounds with them first."""

MODEL_KEY = "_kernel_model"
"""Where a program keeps its tables (its instance dict: a frozen dataclass's cache)."""


def model_of(program: HorizonProgram) -> tuple[np.ndarray, np.ndarray]:
    """``admm_kernel.model_arrays(program)``, cached on the program and, for a tail of a
    mission program, cut from that program's tables."""
    cached = program.__dict__.get(MODEL_KEY)
    if cached is not None:
        return cached  # type: ignore[no-any-return]
    model = None
    origin = program.origin
    if origin is not None and not program.windmilling:
        root, k = origin
        coef, scal = model_of(root)
        # A linear root has every step linear, so has every cut of it; otherwise a cut may
        # differ in its architecture code: rebuild it.
        if scal[kernel.S_ARCH] == kernel.LINEAR:
            model = (np.ascontiguousarray(coef[:, k:k + program.horizon]), scal)
    if model is None:
        model = kernel.model_arrays(program)
    program.__dict__[MODEL_KEY] = model
    return model


@jit()
def prepare(model, warm_data, m0, e0, e_lo, e_up, pb_lo, pb_up, phi_lo, phi_up, step, delta,
            tol):  # type: ignore[no-untyped-def]
    """The set-up of a solve in one call: admm_kernel.energy_check (code, step), then the
    state (a copy of ``warm_data`` when it fits and the plan is not trivial, else zeros with
    no certificate weights; the trivial plan flown into ``best`` and the state's primal
    rows), and
    admm_kernel.start_values; returns (code, step, phi_s, p_s, m_floor, state, best)."""
    n = pb_lo.shape[0]
    code, where = energy_check(pb_lo, pb_up, e0, e_lo, e_up, delta, tol)
    best = np.empty((4, n))
    if code == 1 or code == 2:
        return code, where, 0.0, 0.0, 0.0, np.zeros((STATE_ROWS, n)), best
    trivial = code == 3
    warm = warm_data.shape[1] == n and not trivial
    if warm:
        data = warm_data.copy()
    else:
        data = np.zeros((STATE_ROWS, n))
        data[W_ROW, :] = np.nan
    if trivial:
        # Section V's shortcut (see admm.solve_admm_with_state).
        simulate_plan(model, pb_up, pb_lo, pb_up, phi_lo, phi_up, m0, e0, e_lo, e_up, step,
                      delta, best[0], best[1], best[2], best[3])
        data[1, :] = best[2]
        data[2, :] = best[0]
        data[3, :] = best[3]
        data[4, :] = best[2]
        data[5, :] = best[1]
        data[6, :] = best[0]
    phi_s, p_s, m_floor = start_values(model, m0, e0, e_lo, e_up, pb_lo, pb_up, phi_lo, phi_up,
                                       step, delta, not warm and not trivial, data)
    return code, where, phi_s, p_s, m_floor, data, best


@jit()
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


@jit(inline="always")
def _spreadable(p, phi, lo, up, phi_lo, floor_aware):  # type: ignore[no-untyped-def]
    """A step :func:`respread` may move: P_b strictly inside its bounds and, when
    ``floor_aware``, the fuel rate above its floor."""
    return lo < p < up and (not floor_aware or phi > phi_lo * (1.0 + 1e-7))


@jit()
def _minimisers(model, weight, w, shift, pb, mass, bottom, top, plan):  # type: ignore[no-untyped-def]
    """Each step's P_b in [bottom, top] minimising weight f_phi + (w + shift) P_b at the
    plan's mass, into ``plan``; returns their sum."""
    sc = scalars(model)
    total = 0.0
    for k in range(pb.shape[0]):
        plan[k] = _argmin_power(row(model, k), sc, mass[k], weight[k], w[k] + shift, pb[k],
                                bottom[k], top[k])
        total += plan[k]
    return total


@jit()
def _level_plan(model, weight, w, pb, mass, pb_lo, pb_up, phi_lo, phi_up, least,
                plan):  # type: ignore[no-untyped-def]
    """The Lagrangian's minimisers at the energy weights w moved by one constant that spend
    the plan's energy (sum of P_b) or ``least``, whichever is more (what the previous plan
    meant to spend: a plan that left energy over is not levelled at its shortfall), into
    ``plan``: each step's P_b minimises c_k f_phi + w P_b
    (``weight``: the bound's fuel weights c_k) within the powers that keep its fuel rate in
    its bounds (admm_kernel.rate_ranges: past its floor the battery saves no fuel). Where the
    plan is at its bounds (a bang-bang segment) the weights say which steps should draw the
    battery, and the repair after it cuts the one step where the energy runs out. The
    constant is found by regula falsi (Illinois) on the bracketed, falling sum."""
    n = pb.shape[0]
    bottom = np.empty(n)
    top = np.empty(n)
    rate_ranges(model, pb, mass, pb_lo, pb_up, phi_lo, phi_up, bottom, top)
    target = 0.0
    for k in range(n):
        target += pb[k]
    target = max(target, least)
    tol = 1e-10 * (1.0 + abs(target))
    g_a = _minimisers(model, weight, w, 0.0, pb, mass, bottom, top, plan) - target
    if abs(g_a) <= tol:
        return
    reach = 1e-3 * (1.0 + np.max(np.abs(w)))
    a = 0.0
    b = reach if g_a > 0.0 else -reach
    g_b = _minimisers(model, weight, w, b, pb, mass, bottom, top, plan) - target
    while g_a * g_b > 0.0:
        a, g_a = b, g_b
        b *= 2.0
        if abs(b) > 1e12 * reach:
            return
        g_b = _minimisers(model, weight, w, b, pb, mass, bottom, top, plan) - target
    kept = 0
    for _ in range(100):
        x = (a * g_b - b * g_a) / (g_b - g_a)
        g_x = _minimisers(model, weight, w, x, pb, mass, bottom, top, plan) - target
        if abs(g_x) <= tol:
            return
        if g_x * g_b < 0.0:
            a, g_a = b, g_b
            kept = 0
        else:
            if kept == 1:  # the same end kept twice: halve its value (Illinois)
                g_a *= 0.5
            kept = 1
        b, g_b = x, g_x
        if abs(b - a) <= 1e-13 * (1.0 + abs(b)):
            break
    # At a jump of the sum (steps pinned at their ranges' ends switching together, as when
    # every step's fuel rate sits at its floor) no constant spends the target: the side that
    # spends more, which the repair trims where the energy runs out.
    _minimisers(model, weight, w, a if g_a > 0.0 else b, pb, mass, bottom, top, plan)


@jit()
def warm_certificate(model, pb_in, w, pb_lo, pb_up, phi_lo, phi_up, m0, e0, e_lo, e_up, step,
                     delta, eps_gap, feas_tol, final_energy,
                     best):  # type: ignore[no-untyped-def]
    """Try to certify a warm start without iterating; returns (certified, fuel, bound).

    The warm plan is repaired and flown into ``best`` (rows P_b, m, phi, E, as
    admm_kernel.run keeps its best plan) and bounded as run's checks do: with the energy
    weights ``w`` given (the last certificate's, or the ADMM's multipliers'), then with
    weights refitted to the plan. If the gap is still open, the plan is polished once
    (:func:`_level_plan`: the dual's primal at those weights, spending at least the energy
    down to ``final_energy``, where the previous plan meant to end: optimal up to the mass and
    segment changes the noise made), flown and bounded again; the better plan stays in
    ``best``. A plan over its fuel-rate bound is no candidate (fuel inf). ``w`` is left
    holding the weights of the best bound (those of the certificate when it holds)."""
    n = pb_in.shape[0]
    fuel, _, excess = simulate_plan(model, pb_in, pb_lo, pb_up, phi_lo, phi_up, m0, e0, e_lo,
                                    e_up, step, delta, best[0], best[1], best[2], best[3])
    if not excess <= feas_tol:
        fuel = np.inf
    omega = np.empty(n)
    weight = np.empty(n)
    kept = w.copy()
    done, bound = _bound_twice(model, w, kept, omega, weight, best, pb_lo, pb_up, phi_lo,
                               phi_up, m0, e0, e_lo, e_up, step, delta, fuel, eps_gap, -np.inf)
    if not done:
        plan = np.empty(n)
        aim = (e0 - min(max(final_energy, e_lo), e_up)) / delta
        _level_plan(model, weight, w, best[0], best[1], pb_lo, pb_up, phi_lo, phi_up, aim,
                    plan)
        trial = np.empty((4, n))
        polished, _, excess = simulate_plan(model, plan, pb_lo, pb_up, phi_lo, phi_up, m0, e0,
                                            e_lo, e_up, step, delta, trial[0], trial[1],
                                            trial[2], trial[3])
        if excess <= feas_tol and polished < fuel:
            best[:, :] = trial
            fuel = polished
            done, bound = _bound_twice(model, w, kept, omega, weight, best, pb_lo, pb_up,
                                       phi_lo, phi_up, m0, e0, e_lo, e_up, step, delta, fuel,
                                       eps_gap, bound)
    w[:] = kept
    return done, fuel, bound


@jit(inline="always")
def _bound_twice(model, w, kept, omega, weight, best, pb_lo, pb_up, phi_lo, phi_up, m0, e0,
                 e_lo, e_up, step, delta, fuel, eps_gap,
                 bound):  # type: ignore[no-untyped-def]
    """Bound the plan in ``best`` at the weights ``w``, refit them to the plan and bound it
    again (``w`` keeps the refit, ``kept`` the weights of the best bound, ``bound``
    included); returns (certified, the best bound)."""
    for _ in range(2):
        value = lower_bound(model, w, best[0], best[1], pb_lo, pb_up, phi_lo, phi_up, m0, e0,
                            e_lo, e_up, step, delta, omega, weight)
        if value > bound:
            bound = value
            kept[:] = w
        if certified(fuel, bound, eps_gap):
            return True, bound
        fit_weights(model, weight, omega, best[0], best[1], best[2], best[3], pb_lo, pb_up,
                    phi_lo, phi_up, e0, e_lo, e_up, delta, w)
    return False, bound


# Entries of ``begin``'s scalar argument.
(A_M0, A_E0, A_E_LO, A_E_UP, A_STEP, A_DELTA, A_TOL_MJ, A_EPS_GAP, A_FEAS_KG_S,
 A_SIGMA3) = range(10)


@jit()
def begin(coef, scal, warm_data, bnd, args, energy, split,
          violation):  # type: ignore[no-untyped-def]
    """A solve up to its iterations, in one call (numba checks every argument's type on each
    call from Python, a few hundred ns per array: few arguments, bounds as one 4 x N array of
    rows phi_lo, phi_up, P_b lo, P_b up, scalars as one array, A_* layout).

    :func:`prepare`, then the trivial plan or, from a fitting warm state, :func:`respread`
    and :func:`warm_certificate`; when either is the answer (``done``), the flown plan's
    figures (admm_kernel.finish into energy, split, violation). Returns (code, step, phi_s,
    p_s, m_floor, state, best, done, fuel, bound, sum of the fuel rates, iterate objective).
    """
    model = (coef, scal)
    phi_lo, phi_up, pb_lo, pb_up = bnd[0], bnd[1], bnd[2], bnd[3]
    m0, e0, e_lo, e_up = args[A_M0], args[A_E0], args[A_E_LO], args[A_E_UP]
    step, delta = args[A_STEP], args[A_DELTA]
    n = pb_lo.shape[0]
    code, where, phi_s, p_s, m_floor, data, best = prepare(
        model, warm_data, m0, e0, e_lo, e_up, pb_lo, pb_up, phi_lo, phi_up, step, delta,
        args[A_TOL_MJ])
    done = False
    fuel = np.inf
    bound = -np.inf
    rates = 0.0
    objective = 0.0
    if code == 1 or code == 2:
        return (code, where, phi_s, p_s, m_floor, data, best, done, fuel, bound, rates,
                objective)
    if code == 3:
        done = True
    elif warm_data.shape[1] == n and args[A_EPS_GAP] > 0.0:
        plan = np.empty(n)
        w = np.empty(n)
        # The surplus spread over the steps above their rate floor, then (when that plan is
        # not certified) over every step inside its power bounds: in the bench's noisy loops
        # each rule alone left warm steps iterating that the other certifies.
        for floor_aware in (True, False):
            respread(data[6], data[4], pb_lo, pb_up, phi_lo, e0, delta, data[3, n - 1],
                     floor_aware, plan)
            w[:] = data[W_ROW]
            if not math.isfinite(w[0]):
                energy_weights(args[A_SIGMA3], data[9], delta, w)
            done, fuel, bound = warm_certificate(model, plan, w, pb_lo, pb_up, phi_lo, phi_up,
                                                 m0, e0, e_lo, e_up, step, delta,
                                                 args[A_EPS_GAP], args[A_FEAS_KG_S],
                                                 data[3, n - 1], best)
            if done:
                break
        for i in range(n):
            objective += step * data[1, i]
        # The next warm start's first bound: this certificate's weights, or (after
        # iterations, which refresh the multipliers) the ADMM's own.
        if done:
            data[W_ROW, :] = w
        else:
            data[W_ROW, :] = np.nan
    if done:
        rates = finish(model, best[0], best[2], pb_lo, pb_up, phi_up, best[1], e0, e_lo, e_up,
                       delta, energy, split, violation)
    return code, where, phi_s, p_s, m_floor, data, best, done, fuel, bound, rates, objective
