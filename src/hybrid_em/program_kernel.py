"""Compiled state-dependent part of a shrinking-horizon program (``HorizonProgram.tail``).

At each MPC step only the initial state changes; what depends on it is the prior drive power
(the drive power at the measured mass), hence the battery-power bounds (the drive-power-prior
cap, the windmilling steps) and the demand check of ``HorizonProgram._validate_state``. Here
they are one O(N) pass, element by element the same floating-point operations, in the same
order, as the NumPy code of ``HorizonProgram.bounds`` and ``fuel_rate`` (tests compare the two
field for field), so that a step's program costs microseconds instead of a few hundred.
"""

from __future__ import annotations

import math

import numpy as np

from . import fuel_rate as _fuel_rate
from .jit import kernel
from .propulsor import usable_drive_power_mw as _usable_drive_power_mw

drive_power = kernel(inline="always")(_fuel_rate.drive_power)
"""fuel_rate.drive_power compiled (every compiled loop of the core calls this one)."""
fuel_rate_terms = kernel(inline="always")(_fuel_rate.fuel_rate_terms)
"""fuel_rate.fuel_rate_terms compiled (every compiled loop of the core calls this one)."""
usable_drive_power_mw = kernel(inline="always")(_usable_drive_power_mw)
"""propulsor.usable_drive_power_mw compiled."""

# Entries of the constants array (the state-independent scalars of a program).
(K_GT_LO, K_PHI_UP, K_EM_LO, K_EM_UP, K_PC_LIMIT, K_U2R, K_GEN_LO, K_GEN_UP, K_F0, K_F1,
 K_F2, K_FV, K_N0, K_N1, K_N2, K_NV, K_WIND_EFF, K_SERIES, K_PRIOR_CAP,
 K_WINDMILLING, K_PROPULSOR, K_STEP_FUEL_LO, K_STEP_FUEL_UP) = range(23)
N_CONSTANTS = 23


@kernel()
def _chemical(pc, pc_limit, u2r):  # type: ignore[no-untyped-def]
    """battery.chemical_power_mw(min(pc, U^2/4R)) as HorizonProgram.bounds' g."""
    pc = min(pc, pc_limit)
    disc = 1.0 - 4.0 * pc / u2r
    return 2.0 * pc / (1.0 + math.sqrt(max(disc, 0.0)))


@kernel()
def _quad(c0, c1, c2, x):  # type: ignore[no-untyped-def]
    return c0 + (c1 + c2 * x) * x


@kernel()
def _inverse(c0, c1, c2, y):  # type: ignore[no-untyped-def]
    """QuadraticMap.inverse at one element."""
    if c2 > 0.0:
        disc = max(c1 * c1 - 4.0 * c2 * (c0 - y), 0.0)
        return 2.0 * (y - c0) / (c1 + math.sqrt(disc))
    return (y - c0) / c1


@kernel()
def _vertex(c1, c2):  # type: ignore[no-untyped-def]
    return -c1 / (2.0 * c2) if c2 > 0.0 else -np.inf


@kernel()
def state_bounds(eta2, eta1, eta0, end2, end1, end0, k0, k1, k2, m0, const, prior, pb_lo,
                 pb_up, fixed):  # type: ignore[no-untyped-def]
    """Fill the prior drive power, the battery-power bounds and the windmilling steps of the
    program at initial mass m0 (as HorizonProgram.prior_drive_power_mw and .bounds; end*: the
    drive-power coefficients at each step's end, HorizonProgram.end_drive); returns
    (worst, phi_min): the step where the least fuel rate reachable (battery at its upper
    bound) most exceeds the fuel-rate upper bound, and that fuel rate (the demand check)."""
    n = eta0.shape[0]
    gt_lo = const[K_GT_LO]
    em_lo, em_up = const[K_EM_LO], const[K_EM_UP]
    pc_limit, u2r = const[K_PC_LIMIT], const[K_U2R]
    a_bat = 1.0 / u2r
    f0, f1, f2 = const[K_F0], const[K_F1], const[K_F2]
    n0, n1, n2 = const[K_N0], const[K_N1], const[K_N2]
    series = const[K_SERIES] != 0.0
    prior_cap = const[K_PRIOR_CAP] != 0.0
    propulsor = const[K_PROPULSOR] != 0.0
    fuel_lo, fuel_up = const[K_STEP_FUEL_LO], const[K_STEP_FUEL_UP]
    windmilling = const[K_WINDMILLING] != 0.0
    phi_up = const[K_PHI_UP]
    worst = 0
    worst_excess = -np.inf
    worst_phi = 0.0
    for i in range(n):
        c0, c1, c2 = k0[i], k1[i], k2[i]
        d = drive_power(eta2[i], eta1[i], eta0[i], False, m0)[0]
        prior[i] = d
        pos = max(d, 0.0)
        usable = 0.0
        if propulsor:
            usable = max(usable_drive_power_mw(eta2[i], eta1[i], eta0[i], end2[i], end1[i],
                                               end0[i], m0 - i * fuel_up, m0 - i * fuel_lo), 0.0)
        if not series:
            lo_em = max(em_lo, _vertex(c1, c2)) * 1.0
            up_em = min(em_up, _inverse(c0, c1, c2, pc_limit))
            if prior_cap:
                up_em = min(up_em, pos - gt_lo)
            elif propulsor:
                up_em = min(up_em, usable - gt_lo)
            up_em = max(up_em, lo_em)
            lo = _chemical(_quad(c0, c1, c2, lo_em), pc_limit, u2r)
            up = _chemical(_quad(c0, c1, c2, up_em), pc_limit, u2r)
        else:
            lo = _chemical(_quad(c0, c1, c2, max(em_lo, 0.0)) - const[K_GEN_UP], pc_limit, u2r)
            demand = _quad(c0, c1, c2, min(pos, em_up) if prior_cap
                           else min(usable, em_up) if propulsor else em_up)
            up = max(_chemical(demand - const[K_GEN_LO], pc_limit, u2r), lo)
        fix = windmilling and d < 0.0
        if fix:
            recovered = max(const[K_WIND_EFF] * d, -em_up)
            lo = up = _chemical(_quad(c0, c1, c2, recovered), pc_limit, u2r)
        fixed[i] = fix
        pb_lo[i] = lo
        pb_up[i] = up
        # f_phi(m0, P_b up) as HorizonProgram.fuel_rate: the drive power floored at zero on
        # the steps that are not windmilling.
        d, d1, d2 = drive_power(eta2[i], eta1[i], eta0[i], not fix, m0)
        rate = fuel_rate_terms(series, d, d1, d2, up, a_bat, c0, c1, c2, n0, n1, n2, f0, f1,
                               f2)[0]
        excess = rate - phi_up
        if excess > worst_excess or (math.isnan(excess) and not math.isnan(worst_excess)):
            worst, worst_excess, worst_phi = i, excess, rate
    return worst, worst_phi
