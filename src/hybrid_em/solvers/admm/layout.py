"""The names of the rows and entries of the arrays the compiled ADMM passes around.

Numba compiles loops over rows of 2-D arrays as fast as over separate arrays, and a call from
Python checks each argument's type (a few hundred ns per array): so the solver state, the
bounds, the problem's scalars and the settings travel as a few arrays whose rows and entries
are named here, and every module indexes them by these names only.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np

from ..plan_kernel import (  # noqa: F401 - the energy check's codes, where the check is
    CHECK_ABOVE_UP,
    CHECK_BELOW_LOW,
    CHECK_OPEN,
    CHECK_TRIVIAL,
    EnergyCheck,
)

# ---------------------------------------------------------------- the solver state (K x N)
# Primal blocks, the five scaled multipliers and the certificate's energy weights.
CHI, XI, ZETA, ENERGY, PHI, MASS, PB = range(7)
LAM1, LAM2, LAM3, LAM4, LAM5 = range(7, 12)
CERT_WEIGHTS = 12
"""The energy weights of the certificate that ended the last solve (NaN when it iterated: the
ADMM's multipliers are fresher then); the next warm start bounds with them first."""
STATE_ROWS = 13

# ---------------------------------------------------------------- a flown plan (4 x N)
# The best repaired plan a solve keeps, as simulate_plan writes it.
PLAN_PB, PLAN_MASS, PLAN_PHI, PLAN_ENERGY = range(4)
PLAN_ROWS = 4

# ---------------------------------------------------------------- the bounds (4 x N)
# HorizonProgram.bounds_rows.
B_PHI_LO, B_PHI_UP, B_PB_LO, B_PB_UP = range(4)

# ---------------------------------------------------------------- the problem's scalars
(P_M0, P_E0, P_E_LO, P_E_UP, P_STEP, P_DELTA, P_M_FLOOR, P_TOL_MJ, P_EPS_GAP, P_FEAS_KG_S,
 P_SIGMA3, P_DUAL_PASSES) = range(12)
"""m0, E0, E_low, E_up, n*delta, delta, the mass sub-problem's floor, the energy check's
tolerance, eps_gap, the fuel-rate feasibility tolerance, the warm state's sigma_3, and the
passes of the dual's search that warm.begin may make before the iterations."""
PROBLEM_SCALARS = 12

# ---------------------------------------------------------------- the penalties (5 x 5)
SIG_NOW, SIG_LO, SIG_HI, SIG_ALLOW, SIG_LAST = range(5)
"""Rows of the penalty array: the current sigma_1..5, the bounds of the adaptive rule, and the
row-by-row rule's memory: the largest factor a row's next update may take (inf: tau_max) and
the direction of its last update (+1 up, -1 down, 0 none yet)."""
PENALTY_ROWS = 5


def fresh_penalties(sigma: np.ndarray, sigma0: np.ndarray, sigma_range: float) -> np.ndarray:
    """The penalty array of a solve starting at ``sigma``, adapted within
    [sigma0 / sigma_range, sigma0 * sigma_range], no update made yet."""
    penalties = np.empty((PENALTY_ROWS, 5))
    penalties[SIG_NOW] = sigma
    penalties[SIG_LO] = sigma0 / sigma_range
    penalties[SIG_HI] = sigma0 * sigma_range
    penalties[SIG_ALLOW] = np.inf
    penalties[SIG_LAST] = 0.0
    return penalties


# ---------------------------------------------------------------- the settings
F_EPS_ABS, F_EPS_REL, F_EPS_GAP, F_ALPHA, F_TAU_MAX, F_MU, F_STALL_TOL, F_FEAS_TOL = range(8)
F_ENTRIES = 8
I_MAX_ITER, I_CHECK, I_GAP, I_PENALTY, I_NEWTON, I_STALL, I_USE_GAP, I_RULE = range(8)
I_ENTRIES = 8
RULE_SHARED, RULE_ROWS = range(2)
"""I_RULE's penalty rules (iteration.adapt): every row's primal residual against the one dual
residual of (m, P_b) (RULE_SHARED), or against the row's own dual residual (RULE_ROWS)."""

# ---------------------------------------------------------------- the running figures
(O_ITER, O_R, O_S, O_FUEL, O_BOUND, O_CHANGES, O_OBJECTIVE, O_BEST_ITER, O_STALL_FUEL,
 O_STALL_ITER, O_LAST_FUEL) = range(11)
"""The solve's info array, which also carries its running figures from one call of
iteration.run to the next (see :func:`fresh_info`): iterations, primal and dual residual
norms, the best plan's fuel, the best bound, penalty updates, the iterate's objective, the
best plan's iteration, and the stall rule's and the settle test's last fuel."""
INFO_ENTRIES = 11


def fresh_info() -> np.ndarray:
    """The info array of a solve that has not started: no iteration, no plan, no bound."""
    info = np.zeros(INFO_ENTRIES)
    info[[O_R, O_S]] = np.nan
    info[[O_FUEL, O_STALL_FUEL, O_LAST_FUEL]] = np.inf
    info[O_BOUND] = -np.inf
    return info


# ---------------------------------------------------------------- iterate's report (12 x N)
R_CHI, R_MASS, R_ENERGY, R_PHI, R_PB = range(5)
"""The residuals of rows 1-5 at the last iteration of a batch."""
S_MASS, S_PB = 5, 6
"""The dual residual's mass and battery-power components."""
OUT_F, OUT_FM, OUT_FP, OUT_BURNT, OUT_USED = range(7, 12)
"""f_phi, df/dm, df/dP_b, the mass burnt and the energy used at the last iterate."""
OUT_ROWS = 12

# ---------------------------------------------------------------- iterate's scratch
T_F, T_FM, T_FMM, T_FP, T_FPP = range(5)
"""f_phi's terms at the current (m, P_b), kept across calls."""
T_RHS, T_WORK, T_BURNT, T_USED, T_PREV_SLACK, T_PREV_BURNT, T_PREV_ZETA = range(5, 12)
"""The xi system's right-hand side and work row, the running sums, and the previous
iteration's Bx (for the dual residual)."""
T_PREV_MASS, T_PREV_PB, T_PREV_ENERGY, T_PREV_PHI, T_PREV_F = range(12, 17)
"""m, P_b, E, phi and f_phi before the last iteration of a batch (the rows' own dual
residuals)."""
T_RHS_ZETA, T_WORK_ZETA = 17, 18
"""The zeta system's right-hand side and work row (T_RHS and T_WORK are the xi system's)."""
T_SWEEP = 19
"""The first of the stages' rows (SW_*)."""
SW_A, SW_TARGET_P, SW_TARGET_M, SW_BURNT, SW_USED, SW_ZETA, SW_XI = range(7)
"""The stages' rows: a = chi - xi + lambda_1, the P_b and m sub-problems' targets, and the
over-relaxed x-block values."""
SCRATCH_ROWS = T_SWEEP + 7


# ---------------------------------------------------------------- codes

class Stop(IntEnum):
    """Why iteration.run returned."""

    GAP = 0
    """Certified: the best plan's fuel within eps_gap of the lower bound."""
    RESIDUALS = 1
    MAX_ITERATIONS = 2
    STALL = 3
    NON_FINITE = 4
    PAUSED = 5
    """Not stopped: the iterations asked for in this call are done; calling run again with
    the same arrays resumes the solve exactly where it left off."""


STOP_GAP = int(Stop.GAP)
STOP_RESIDUALS = int(Stop.RESIDUALS)
STOP_MAX_ITERATIONS = int(Stop.MAX_ITERATIONS)
STOP_STALL = int(Stop.STALL)
STOP_NON_FINITE = int(Stop.NON_FINITE)
STOP_PAUSED = int(Stop.PAUSED)
