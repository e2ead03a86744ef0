"""The certificate of the compiled ADMM: a Lagrangian lower bound on the optimum of (30) at
multipliers built from a plan, the fit of its energy weights to the plan (segments between
the steps where E touches a bound, merged pool-adjacent-violators style, each value found by
a safeguarded Newton search that brackets and bisects where the sum of the minimisers jumps),
and the level plan (the Lagrangian's minimisers at those weights moved by one constant found
by regula falsi), which polishes a warm start.

Arrays by their layout names (:mod:`.layout`): ``plan`` a flown plan (PLAN_* rows), ``bnd``
the bounds, ``prob`` the problem's scalars.
"""
from __future__ import annotations

import math

import numpy as np

from ...jit import kernel
from .layout import (
    B_PB_LO,
    B_PB_UP,
    B_PHI_LO,
    B_PHI_UP,
    O_BOUND,
    O_FUEL,
    P_DELTA,
    P_E0,
    P_E_LO,
    P_E_UP,
    P_M0,
    P_STEP,
    PLAN_ENERGY,
    PLAN_MASS,
    PLAN_PB,
    PLAN_PHI,
)
from .model import C_LIN_AP, LINEAR, S_A_BAT, S_ARCH, power_at_rate, row, scalars, terms

CHECK_PASSES = 2
"""Bound evaluations per check (ADMM's weights, one refit) while the plan still moves."""
FINAL_PASSES = 3
"""Bound evaluations once the plan has settled (a second refit: where a segment's steps sit
at their ranges' ends the fit needs it, and without it a settled plan within eps_gap waited
for the stall rule, 2000 iterations), and for the bound reported when the solve ends without
a certificate."""


@kernel()
def certified(fuel, bound, eps_gap):  # type: ignore[no-untyped-def]
    """fuel - bound <= eps_gap * bound with a finite fuel (a feasible plan) and a bound > 0."""
    if not math.isfinite(fuel) or bound <= 0.0:
        return False
    return fuel - bound <= eps_gap * bound


@kernel(inline="always")
def energy_weights(sigma3, lam3, delta, w):  # type: ignore[no-untyped-def]
    """The bound's energy weights from ADMM's energy multipliers (row 3's, scaled): w_k is
    delta times the sum of sigma_3 lambda_3 from step k on."""
    acc = 0.0
    for k in range(w.shape[0] - 1, -1, -1):
        acc += sigma3 * lam3[k]
        w[k] = delta * acc


@kernel(inline="always")
def _argmin_power(r, sc, m, y1, w, p, lo, hi):  # type: ignore[no-untyped-def]
    """P_b minimising y1 f_phi(m, P_b) + w P_b over [lo, hi] for the step whose coefficients
    are r (Newton from p; closed form for linear maps, whose f_phi is quadratic in P_b)."""
    if y1 <= 0.0:
        return lo if w > 0.0 else hi
    if sc[S_ARCH] == LINEAR:  # -y1 a_p (1 - 2 a_bat P) + w = 0
        ab = sc[S_A_BAT]
        if ab <= 0.0:
            return lo if w > y1 * r[C_LIN_AP] else hi
        q = (1.0 - w / (y1 * r[C_LIN_AP])) / (2.0 * ab)
        return lo if q < lo else (hi if q > hi else q)
    return _argmin_power_newton(r, sc, m, y1, w, p, lo, hi)


@kernel()
def _argmin_power_newton(r, sc, m, y1, w, p, lo, hi):  # type: ignore[no-untyped-def]
    """_argmin_power's Newton search for maps that are not all linear, compiled once (not
    inlined at each of _argmin_power's sites)."""
    for _ in range(6):
        t = terms(r, sc, m, p)
        g = y1 * t[3] + w
        h = y1 * t[4]
        if h <= 0.0:
            return lo if g > 0.0 else hi
        q = p - g / h
        q = lo if q < lo else (hi if q > hi else q)
        if abs(q - p) <= 1e-13 * (1.0 + abs(p)):
            return q
        p = q
    return p


@kernel()
def lower_bound(model, w, plan, bnd, prob, omega, weight):  # type: ignore[no-untyped-def]
    """A lower bound on the optimum of (30): the Lagrangian dual function at multipliers built
    from a plan (pb, mass) and the energy weights w_k = delta * sum_{i>=k} y3_i.

    Multipliers: the objective's weight on step k's fuel, c_k = n delta (1 + sum_{i>k} y2_i),
    goes to y1_k (the fuel-rate row) unless the fuel-rate bounds make another value better for
    the dual (then y1_k balances the battery's marginal value w_k at the bound); y2_k =
    -y1_k df/dm makes the mass rows stationary; xi and zeta are stationary by construction. Each
    step's (m, P_b) term is minimised at the plan's m and the best P_b, and any inexactness is
    covered by the gradient's worst case over the box, so the value is a valid bound for any
    w and any plan (convexity of f_phi), tight at the optimum.

    ``omega`` receives c_k (-df/dP_b) at the plan, the battery's marginal value at each step,
    and ``weight`` c_k, the weight of the step's fuel rate in the objective (what
    :func:`fit_weights` fits the next w with, and the warm start's polish plans with).
    """
    pb, mass = plan[PLAN_PB], plan[PLAN_MASS]
    pb_lo, pb_up, phi_lo, phi_up = bnd[B_PB_LO], bnd[B_PB_UP], bnd[B_PHI_LO], bnd[B_PHI_UP]
    m0, e0, e_lo, e_up = prob[P_M0], prob[P_E0], prob[P_E_LO], prob[P_E_UP]
    step, delta = prob[P_STEP], prob[P_DELTA]
    n = pb.shape[0]
    sc = scalars(model)
    total = 0.0
    big_y = 0.0  # sum_{i>k} y2_i
    for k in range(n - 1, -1, -1):
        c = step * (1.0 + big_y)
        rk = row(model, k)
        m = mass[k]
        wk = w[k]
        lo = pb_lo[k]
        hi = pb_up[k]
        y1 = c
        p = _argmin_power(rk, sc, m, y1, wk, pb[k], lo, hi)
        t = terms(rk, sc, m, p)
        if t[0] < phi_lo[k] or t[0] > phi_up[k]:
            target = phi_lo[k] if t[0] < phi_lo[k] else phi_up[k]
            q = power_at_rate(rk, sc, m, target, p, lo, hi)
            tq = terms(rk, sc, m, q)
            y = wk / -tq[3] if tq[3] < 0.0 else 0.0
            if t[0] < phi_lo[k]:  # noqa: SIM108 - two clamps read better apart
                y1 = 0.0 if y < 0.0 else (c if y > c else y)
            else:
                y1 = c if y < c else y
            p = _argmin_power(rk, sc, m, y1, wk, q, lo, hi)
            t = terms(rk, sc, m, p)
        y2 = -y1 * t[1]
        omega[k] = -c * terms(rk, sc, m, pb[k])[3]
        weight[k] = c
        g = y1 * t[3] + wk
        slack = min(g * (lo - p), g * (hi - p))
        val = y1 * t[0] + y2 * m + wk * p + (slack if slack < 0.0 else 0.0)
        val += (c - y1) * (phi_lo[k] if c >= y1 else phi_up[k])
        total += val
        big_y += y2
    for k in range(n):
        y3 = (w[k] - (w[k + 1] if k < n - 1 else 0.0)) / delta
        total += min(y3 * e_lo, y3 * e_up) - e0 * y3
    return total - m0 * big_y


@kernel()
def rate_ranges(model, plan, bnd, bottom, top):  # type: ignore[no-untyped-def]
    """Each step's battery powers at the plan's mass that keep its fuel rate within its
    bounds (f_phi falls as P_b rises), into ``bottom`` and ``top``: beyond the power where the
    rate meets its floor the battery saves no fuel, so no minimiser goes past it."""
    pb, mass = plan[PLAN_PB], plan[PLAN_MASS]
    pb_lo, pb_up, phi_lo, phi_up = bnd[B_PB_LO], bnd[B_PB_UP], bnd[B_PHI_LO], bnd[B_PHI_UP]
    sc = scalars(model)
    for k in range(pb.shape[0]):
        r = row(model, k)
        m = mass[k]
        lo = pb_lo[k]
        hi = pb_up[k]
        b = lo
        t = hi
        if terms(r, sc, m, hi)[0] < phi_lo[k]:
            t = power_at_rate(r, sc, m, phi_lo[k], pb[k], lo, hi)
        if terms(r, sc, m, lo)[0] > phi_up[k]:
            b = power_at_rate(r, sc, m, phi_up[k], pb[k], lo, hi)
        bottom[k] = b
        top[k] = t if t > b else b


@kernel()
def _segment_weight(model, weight, pb, mass, bottom, top, start, stop, target,
                    v):  # type: ignore[no-untyped-def]
    """The constant w over steps start..stop-1 at which the per-step minimisers of
    c_k f_phi + w P_b within [bottom, top] (:func:`rate_ranges`) use exactly ``target`` (sum
    of P_b): the dual's best value for the segment. Safeguarded Newton from v (the sum falls
    as w rises); where the minimisers sit at their ranges' ends (a bang-bang segment, the
    fuel rate at its floor) the sum is flat or jumps: then the value is bracketed and
    bisected to the jump. Returns the value with the sum and its slope there (for merging
    segments)."""
    sc = scalars(model)
    lo_v = -np.inf
    hi_v = np.inf
    reach = 1e-3 * (1.0 + abs(v))
    far = 1e3 * (1.0 + abs(v))  # no bracket within this of the start: keep the nearest value
    total = 0.0
    slope = 0.0
    for _ in range(60):
        total = 0.0
        slope = 0.0
        for k in range(start, stop):
            rk = row(model, k)
            p = _argmin_power(rk, sc, mass[k], weight[k], v, pb[k], bottom[k], top[k])
            total += p
            if weight[k] > 0.0 and p > bottom[k] and p < top[k]:
                h = weight[k] * terms(rk, sc, mass[k], p)[4]
                if h > 0.0:
                    slope -= 1.0 / h
        g = total - target
        if abs(g) <= 1e-10 * (stop - start + abs(target)):
            return v, total, slope
        if g > 0.0:
            lo_v = max(lo_v, v)
        else:
            hi_v = min(hi_v, v)
        if hi_v - lo_v <= 1e-13 * (1.0 + abs(v)):
            return v, total, slope
        nxt = v - g / slope if slope < 0.0 else np.nan
        if not (nxt > lo_v and nxt < hi_v):
            if math.isfinite(lo_v) and math.isfinite(hi_v):
                nxt = 0.5 * (lo_v + hi_v)
            elif reach > far:
                return v, total, slope
            elif math.isfinite(lo_v):  # the sum is still too large: a larger w
                nxt = v + reach
                reach *= 4.0
            else:
                nxt = v - reach
                reach *= 4.0
        v = nxt
    return v, total, slope


@kernel()
def _is_free(pb, phi, pb_lo, pb_up, phi_lo, phi_up):  # type: ignore[no-untyped-def]
    """P_b and phi strictly inside their bounds (scalars: see row)."""
    span = pb_up - pb_lo
    if pb <= pb_lo + 1e-6 * span or pb >= pb_up - 1e-6 * span:
        return False
    return not (phi <= phi_lo * (1.0 + 1e-7) or phi >= phi_up * (1.0 - 1e-7))


@kernel()
def _mean_free(omega, pb, phi, pb_lo, pb_up, phi_lo, phi_up, start, stop,
               default):  # type: ignore[no-untyped-def]
    """Mean of omega over the free steps of start..stop-1 (default if none): the start of
    the segment's Newton iteration."""
    total = 0.0
    n_free = 0
    for j in range(start, stop):
        if _is_free(pb[j], phi[j], pb_lo[j], pb_up[j], phi_lo[j], phi_up[j]):
            total += omega[j]
            n_free += 1
    return total / n_free if n_free > 0 else default


@kernel()
def fit_weights(model, weight, omega, plan, bnd, prob, w):  # type: ignore[no-untyped-def]
    """Energy weights w fitted to a plan.

    w is constant between the steps where E touches a bound; each segment's value is the one
    at which the per-step minimisers, within the powers that keep each fuel rate within its
    bounds, spend the segment's energy (from the mean marginal value ``omega`` of its free
    steps; ``weight``: lower_bound's fuel weights c_k). Across a touch of E_low w may only
    fall, across one of E_up only rise (the sign of that step's energy multiplier): adjacent
    segments that break this are merged and refitted (pool-adjacent-violators), and after the
    last touch, when E ends inside its bounds, w is 0 (the energy left has no value).
    """
    pb, mass, phi, energy = plan[PLAN_PB], plan[PLAN_MASS], plan[PLAN_PHI], plan[PLAN_ENERGY]
    pb_lo, pb_up, phi_lo, phi_up = bnd[B_PB_LO], bnd[B_PB_UP], bnd[B_PHI_LO], bnd[B_PHI_UP]
    e0, e_lo, e_up, delta = prob[P_E0], prob[P_E_LO], prob[P_E_UP], prob[P_DELTA]
    n = pb.shape[0]
    tol = 1e-6 * (e_up - e_lo) + 1e-9
    bottom = np.empty(n)
    top_p = np.empty(n)
    rate_ranges(model, plan, bnd, bottom, top_p)
    # Stack of segments: start, stop, energy to spend (MJ/delta), value, the sum of P_b* and
    # its slope at that value, end kind, and whether it was merged (then refitted at the end).
    seg_start = np.empty(n, dtype=np.int64)
    seg_stop = np.empty(n, dtype=np.int64)
    seg_use = np.empty(n)
    seg_v = np.empty(n)
    seg_sum = np.empty(n)
    seg_slope = np.empty(n)
    seg_kind = np.empty(n, dtype=np.int64)  # +1 ends at E_low, -1 at E_up, 0 free end
    seg_merged = np.zeros(n, dtype=np.bool_)
    top = 0
    start = np.int64(0)  # not a literal 0, which compiled the callees a second time
    e_start = e0
    for k in range(n):
        kind = 1 if abs(energy[k] - e_lo) <= tol else (-1 if abs(energy[k] - e_up) <= tol
                                                       else 0)
        if kind == 0 and k < n - 1:
            continue
        use = (e_start - energy[k]) / delta
        stop = k + 1
        total = 0.0
        slope = 0.0
        if kind == 0:
            v = 0.0
        else:
            v0 = _mean_free(omega, pb, phi, pb_lo, pb_up, phi_lo, phi_up, start, stop,
                            seg_v[top - 1] if top > 0 else omega[k])
            v, total, slope = _segment_weight(model, weight, pb, mass, bottom, top_p, start,
                                              stop, use, v0)
        merged = False
        while top > 0 and ((seg_kind[top - 1] == 1 and seg_v[top - 1] < v)
                           or (seg_kind[top - 1] == -1 and seg_v[top - 1] > v)):
            # Merge with the segment below, its value from the sums' linear models (O(1));
            # the merged segment is refitted exactly once the stack is final.
            top -= 1
            merged = True
            start = seg_start[top]
            use += seg_use[top]
            if kind != 0:
                s_all = slope + seg_slope[top]
                rest = total + seg_sum[top] - slope * v - seg_slope[top] * seg_v[top]
                v = (use - rest) / s_all if s_all < 0.0 else 0.5 * (v + seg_v[top])
                total = use
                slope = s_all
        seg_start[top] = start
        seg_stop[top] = stop
        seg_use[top] = use
        seg_v[top] = v
        seg_sum[top] = total
        seg_slope[top] = slope
        seg_kind[top] = kind
        seg_merged[top] = merged
        top += 1
        start = stop
        e_start = energy[k]
    for j in range(top):
        if seg_merged[j] and seg_kind[j] != 0:
            seg_v[j] = _segment_weight(model, weight, pb, mass, bottom, top_p, seg_start[j],
                                       seg_stop[j], seg_use[j], seg_v[j])[0]
    for j in range(top):
        for k in range(seg_start[j], seg_stop[j]):
            w[k] = seg_v[j]


@kernel()
def _bound_of(model, sigma3, lam3, plan, bnd, prob, w, enough,
              passes):  # type: ignore[no-untyped-def]
    """The best of the bounds with ADMM's energy multipliers and with weights refitted to the
    plan's marginal values, ``passes`` evaluations in all; the refits stop once a bound
    reaches ``enough``."""
    n = plan.shape[1]
    energy_weights(sigma3, lam3, prob[P_DELTA], w)
    omega = np.empty(n)
    weight = np.empty(n)
    best = -np.inf
    for _ in range(passes):
        bound = lower_bound(model, w, plan, bnd, prob, omega, weight)
        best = max(best, bound)
        if best >= enough:
            break
        fit_weights(model, weight, omega, plan, bnd, prob, w)
    return best


@kernel()
def closing_bound(model, sigma, lam3, best, bnd, prob, eps_gap,
                  info):  # type: ignore[no-untyped-def]
    """The bound reported at the plan returned by a solve that ended without a certificate
    (its limit, a stall, a deadline): raises info[O_BOUND] when it is tighter."""
    best_fuel = info[O_FUEL]
    if not math.isfinite(best_fuel):
        return
    # The passes as an int64, as run passes them: one compile of _bound_of, not two.
    bound = _bound_of(model, sigma[2], lam3, best, bnd, prob, np.empty(best.shape[1]),
                      best_fuel / (1.0 + eps_gap), np.int64(FINAL_PASSES))
    if bound > info[O_BOUND]:
        info[O_BOUND] = bound


@kernel()
def _minimisers(model, weight, w, shift, pb, mass, bottom, top,
                plan):  # type: ignore[no-untyped-def]
    """Each step's P_b in [bottom, top] minimising weight f_phi + (w + shift) P_b at the
    plan's mass, into ``plan``; returns their sum."""
    sc = scalars(model)
    total = 0.0
    for k in range(pb.shape[0]):
        plan[k] = _argmin_power(row(model, k), sc, mass[k], weight[k], w[k] + shift, pb[k],
                                bottom[k], top[k])
        total += plan[k]
    return total


@kernel()
def level_plan(model, weight, w, flown, bnd, least, plan):  # type: ignore[no-untyped-def]
    """The Lagrangian's minimisers at the energy weights w moved by one constant that spend
    the plan's energy (sum of P_b) or ``least``, whichever is more (what the previous plan
    meant to spend: a plan that left energy over is not levelled at its shortfall), into
    ``plan``: each step's P_b minimises c_k f_phi + w P_b
    (``weight``: the bound's fuel weights c_k) within the powers that keep its fuel rate in
    its bounds (:func:`rate_ranges`: past its floor the battery saves no fuel). Where the
    plan is at its bounds (a bang-bang segment) the weights say which steps should draw the
    battery, and the repair after it cuts the one step where the energy runs out. The
    constant is found by regula falsi (Illinois) on the bracketed, falling sum."""
    pb, mass = flown[PLAN_PB], flown[PLAN_MASS]
    n = pb.shape[0]
    bottom = np.empty(n)
    top = np.empty(n)
    rate_ranges(model, flown, bnd, bottom, top)
    target = 0.0
    for k in range(n):
        target += pb[k]
    target = max(target, least)
    tol = 1e-10 * (1.0 + abs(target))
    g_a = _minimisers(model, weight, w, 0.0, pb, mass, bottom, top, plan) - target
    if abs(g_a) <= tol:
        return
    largest = 0.0
    for k in range(n):
        largest = max(largest, abs(w[k]))
    reach = 1e-3 * (1.0 + largest)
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
