"""Plans of the compiled ADMM: the necessary feasibility conditions and the O(N) repair of a
battery plan (from :mod:`hybrid_em.solvers.plan_kernel`), the start, a plan's flight, and the
figures a result reports of a flown plan.

Arrays by their layout names (:mod:`.layout`): ``bnd`` the bounds (B_* rows), ``prob`` the
problem's scalars (P_*), ``plan`` a flown plan (PLAN_* rows), ``state`` a solver state.
"""
from __future__ import annotations

import math

from ...jit import kernel
from ..plan_kernel import energy_check, repair_plan  # noqa: F401 - part of the repair
from .layout import (
    B_PB_LO,
    B_PB_UP,
    B_PHI_LO,
    B_PHI_UP,
    CHI,
    ENERGY,
    MASS,
    P_DELTA,
    P_E0,
    P_E_LO,
    P_E_UP,
    P_M0,
    P_STEP,
    PB,
    PHI,
    PLAN_ENERGY,
    PLAN_MASS,
    PLAN_PB,
    PLAN_PHI,
    XI,
    ZETA,
)
from .model import (
    C_K0,
    C_K1,
    C_K2,
    S_A_BAT,
    S_NU0,
    S_NU1,
    S_NU2,
    S_SERIES,
    drive_at,
    fphi,
    power_at_rate,
    row,
    scalars,
)


@kernel()
def copy_rows(src, dst):  # type: ignore[no-untyped-def]
    """dst[k, i] = src[k, i] for two arrays of one 2-D shape, as a loop: numba's array
    assignment checks the shapes with an error message whose formatting compiles with each
    kernel that assigns (a tenth of the first compile)."""
    for k in range(dst.shape[0]):
        for i in range(dst.shape[1]):
            dst[k, i] = src[k, i]


@kernel()
def copy_row(src, dst):  # type: ignore[no-untyped-def]
    """dst[i] = src[i] (see copy_rows)."""
    for i in range(dst.shape[0]):
        dst[i] = src[i]


@kernel()
def simulate_plan(model, pb_in, bnd, prob, plan):  # type: ignore[no-untyped-def]
    """Repair a battery plan (:func:`repair_plan`) and fly it (as
    :meth:`HorizonProgram.simulate`) into ``plan`` (PLAN_* rows: the plan, the mass at the
    start of each step, the fuel rates and E_1..E_N); returns (fuel, final mass, largest
    fuel-rate excess over its upper bound).

    A step whose fuel rate at the flown mass is above its upper bound draws the battery power
    that brings it down to the bound, within its power bound and the energy left above E_low
    (a plan at an optimum that holds the gas turbine at its limit misses it by the mass its
    own errors leave, however small); a later step then gives up that energy where it runs
    out. A plan within its fuel-rate bounds flies unchanged."""
    n = pb_in.shape[0]
    phi_lo, phi_up, pb_lo, pb_up = bnd[B_PHI_LO], bnd[B_PHI_UP], bnd[B_PB_LO], bnd[B_PB_UP]
    e0, e_lo, step, delta = prob[P_E0], prob[P_E_LO], prob[P_STEP], prob[P_DELTA]
    pb, mass, phi, energy = plan[PLAN_PB], plan[PLAN_MASS], plan[PLAN_PHI], plan[PLAN_ENERGY]
    repair_plan(pb_in, pb_lo, pb_up, e0, e_lo, prob[P_E_UP], delta, pb)
    sc = scalars(model)
    e = e0
    m = prob[P_M0]
    fuel = 0.0
    excess = 0.0
    for i in range(n):
        p = pb[i]
        if e - delta * p < e_lo:  # an earlier step drew more than the repair left it
            p = max((e - e_lo) / delta, pb_lo[i])
        rate = fphi(model, i, m, p)
        if rate > phi_up[i]:
            most = min(pb_up[i], (e - e_lo) / delta)
            if most > p:
                q = power_at_rate(row(model, i), sc, m, phi_up[i], p, p, most)
                if q > p:
                    p = q
                    rate = fphi(model, i, m, p)
        pb[i] = p
        e -= delta * p
        if rate < phi_lo[i]:
            rate = phi_lo[i]
        if rate - phi_up[i] > excess:
            excess = rate - phi_up[i]
        mass[i] = m
        phi[i] = rate
        energy[i] = e
        fuel += step * rate
        m -= step * rate
    return fuel, m, excess


@kernel()
def start_values(model, bnd, prob, cold, state):  # type: ignore[no-untyped-def]
    """The magnitudes the penalties are scaled by (the mean fuel rate of the conventional
    flight at the initial mass, P_b = 0, and the battery power that would spend the usable
    energy evenly) and the floor of the mass sub-problem: (phi_s, p_s, m_floor). With
    ``cold`` the solver state receives Section V's start (the battery at its upper bound, the
    fuel rate at its lower bound), otherwise (a warm start) its P_b and phi are clipped to
    this problem's bounds."""
    phi_lo, phi_up, pb_lo, pb_up = bnd[B_PHI_LO], bnd[B_PHI_UP], bnd[B_PB_LO], bnd[B_PB_UP]
    m0, e0, e_lo, e_up = prob[P_M0], prob[P_E0], prob[P_E_LO], prob[P_E_UP]
    step, delta = prob[P_STEP], prob[P_DELTA]
    n = pb_up.shape[0]
    rate = 0.0
    spread = 0.0
    burn = 0.0
    for i in range(n):
        rate += max(fphi(model, i, m0, 0.0), phi_lo[i])
        spread += abs(pb_up[i])
        burn += phi_up[i]
    phi_s = max(rate / n, 1e-6)
    p_s = max(max(e0 - e_lo, 0.0) / (n * delta), 0.1 * spread / n, 1e-3)
    if cold:
        m = m0
        e = e0
        for i in range(n):
            p = pb_up[i]
            e -= delta * p
            state[XI, i] = phi_lo[i]
            state[ZETA, i] = p
            state[ENERGY, i] = min(max(e, e_lo), e_up)
            state[PHI, i] = phi_lo[i]
            state[MASS, i] = m
            state[PB, i] = p
            state[CHI, i] = max(phi_lo[i] - fphi(model, i, m, p), 0.0)
            m -= step * phi_lo[i]
    else:
        for i in range(n):
            state[PB, i] = min(max(state[PB, i], pb_lo[i]), pb_up[i])
            state[PHI, i] = min(max(state[PHI, i], phi_lo[i]), phi_up[i])
    return phi_s, p_s, m0 - step * burn - 1.0


# The rows of finish's power split and the entries of its violations.
SPLIT_DRIVE, SPLIT_BATTERY_OUT, SPLIT_MOTOR, SPLIT_GAS_TURBINE, SPLIT_GENERATOR, \
    SPLIT_ELECTRICAL = range(6)
V_E_LO, V_E_UP, V_PB_LO, V_PB_UP, V_PHI_UP = range(5)


@kernel()
def finish(model, plan, bnd, prob, energy, split, violation):  # type: ignore[no-untyped-def]
    """What a result reports of a flown plan: E_1..E_N, the power split (SPLIT_* rows, as
    HorizonProgram.power_split) and the largest violation of each bound (V_* entries, as
    HorizonProgram.trajectory); returns the plan's fuel per unit n*delta (the sum of the fuel
    rates)."""
    coef, scal = model
    pb, phi, mass = plan[PLAN_PB], plan[PLAN_PHI], plan[PLAN_MASS]
    pb_lo, pb_up, phi_up = bnd[B_PB_LO], bnd[B_PB_UP], bnd[B_PHI_UP]
    e0, e_lo, e_up, delta = prob[P_E0], prob[P_E_LO], prob[P_E_UP], prob[P_DELTA]
    n = pb.shape[0]
    ab = scal[S_A_BAT]
    for k in range(5):
        violation[k] = 0.0
    e = e0
    acc = 0.0
    rates = 0.0
    for i in range(n):
        rates += phi[i]
        acc += pb[i]
        e = e0 - delta * acc
        energy[i] = e
        violation[V_E_LO] = max(violation[V_E_LO], e_lo - e)
        violation[V_E_UP] = max(violation[V_E_UP], e - e_up)
        violation[V_PB_LO] = max(violation[V_PB_LO], pb_lo[i] - pb[i])
        violation[V_PB_UP] = max(violation[V_PB_UP], pb[i] - pb_up[i])
        violation[V_PHI_UP] = max(violation[V_PHI_UP], phi[i] - phi_up[i])
        d = drive_at(coef, i, mass[i])[0]
        pc = pb[i] - ab * pb[i] * pb[i]
        k0, k1, k2 = coef[C_K0, i], coef[C_K1, i], coef[C_K2, i]
        split[SPLIT_DRIVE, i] = d
        split[SPLIT_BATTERY_OUT, i] = pc
        if scal[S_SERIES] == 0.0:
            if k2 > 0.0:
                disc = max(k1 * k1 - 4.0 * k2 * (k0 - pc), 0.0)
                em = 2.0 * (pc - k0) / (k1 + math.sqrt(disc))
            else:
                em = (pc - k0) / k1
            split[SPLIT_MOTOR, i] = em
            split[SPLIT_GAS_TURBINE, i] = d - em
            split[SPLIT_GENERATOR, i] = 0.0
            split[SPLIT_ELECTRICAL, i] = 0.0
        else:
            el = k0 + (k1 + k2 * d) * d
            gen = el - pc
            split[SPLIT_MOTOR, i] = d
            split[SPLIT_GAS_TURBINE, i] = scal[S_NU0] + (scal[S_NU1] + scal[S_NU2] * gen) * gen
            split[SPLIT_GENERATOR, i] = gen
            split[SPLIT_ELECTRICAL, i] = el
    return rates
