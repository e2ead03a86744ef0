"""The iteration of the compiled ADMM: the structured x-block solves, the stages of one
iteration (over-relaxation and projections, the z sub-problems, the multipliers), the adaptive
penalty rules (:func:`adapt_rows`, each row against its own dual residual, and Section V's
:func:`adapt`), and :func:`run`, the whole solve with its stopping rules.

Arrays by their layout names (:mod:`.layout`): ``state`` the solver state, ``bnd`` the
bounds, ``prob`` the problem's scalars, ``sigma`` the penalties (SIG_* rows), ``out`` and
``scratch`` iterate's report and workspace.
"""
from __future__ import annotations

import math

import numpy as np

from ...jit import kernel
from .certificate import CHECK_PASSES, FINAL_PASSES, _bound_of, certified, closing_bound
from .layout import (
    B_PB_LO,
    B_PB_UP,
    B_PHI_LO,
    B_PHI_UP,
    CHI,
    ENERGY,
    F_ALPHA,
    F_EPS_ABS,
    F_EPS_GAP,
    F_EPS_REL,
    F_FEAS_TOL,
    F_MU,
    F_STALL_TOL,
    F_TAU_MAX,
    I_CHECK,
    I_GAP,
    I_MAX_ITER,
    I_NEWTON,
    I_PENALTY,
    I_RULE,
    I_STALL,
    I_USE_GAP,
    LAM1,
    LAM2,
    LAM3,
    LAM4,
    LAM5,
    MASS,
    O_BEST_ITER,
    O_BOUND,
    O_CHANGES,
    O_FUEL,
    O_ITER,
    O_LAST_FUEL,
    O_OBJECTIVE,
    O_R,
    O_S,
    O_STALL_FUEL,
    O_STALL_ITER,
    OUT_BURNT,
    OUT_F,
    OUT_FM,
    OUT_FP,
    OUT_ROWS,
    OUT_USED,
    P_DELTA,
    P_E0,
    P_E_LO,
    P_E_UP,
    P_M0,
    P_M_FLOOR,
    P_STEP,
    PB,
    PHI,
    PLAN_ROWS,
    R_CHI,
    R_ENERGY,
    R_MASS,
    R_PB,
    R_PHI,
    RULE_ROWS,
    S_MASS,
    S_PB,
    SIG_ALLOW,
    SIG_HI,
    SIG_LAST,
    SIG_LO,
    SIG_NOW,
    STOP_GAP,
    STOP_MAX_ITERATIONS,
    STOP_NON_FINITE,
    STOP_PAUSED,
    STOP_RESIDUALS,
    STOP_STALL,
    SW_A,
    SW_BURNT,
    SW_TARGET_M,
    SW_TARGET_P,
    SW_USED,
    SW_XI,
    SW_ZETA,
    T_BURNT,
    T_F,
    T_FM,
    T_FMM,
    T_FP,
    T_FPP,
    T_PREV_BURNT,
    T_PREV_ENERGY,
    T_PREV_F,
    T_PREV_MASS,
    T_PREV_PB,
    T_PREV_PHI,
    T_PREV_SLACK,
    T_PREV_ZETA,
    T_RHS,
    T_RHS_ZETA,
    T_SWEEP,
    T_USED,
    T_WORK,
    T_WORK_ZETA,
    XI,
    ZETA,
)
from .model import (
    C_LIN_AM,
    C_LIN_AP,
    C_LIN_K,
    LINEAR,
    S_A_BAT,
    S_ARCH,
    drive_at,
    row,
    scalars,
    terms,
)
from .repair import copy_rows, simulate_plan

# ------------------------------------------------------------------------ structured solves


@kernel()
def tridiagonal_factor(a, b, strict, n):  # type: ignore[no-untyped-def]
    """Cholesky factor of T = a*D^T D + b*S, S = I or diag(1..1, 0): the reciprocals of its
    diagonal and its sub-diagonal (solves multiply rather than divide)."""
    inv_d = np.empty(n)
    le = np.zeros(n)
    prev = 1.0
    for i in range(n):
        di = (2.0 * a if i < n - 1 else a) + (0.0 if (strict and i == n - 1) else b)
        if i > 0:
            le[i] = -a * prev
            di -= le[i] * le[i]
        prev = 1.0 / math.sqrt(di)
        inv_d[i] = prev
    return inv_d, le


@kernel()
def structured_solves(inv_d, le, c, out, y, inv_d2, le2, c2, out2,
                      y2):  # type: ignore[no-untyped-def]
    """x = D T^-1 D^T c for the factor (inv_d, le) of T, into out (y workspace), and the same
    for a second system (inv_d2, le2, c2, out2, y2). Two passes: forward substitution of D^T c,
    then back substitution fused with applying D; each pass does both systems, whose
    recurrences are independent, so that the core overlaps their latency chains."""
    n = c.shape[0]
    prev = 0.0
    prev2 = 0.0
    for i in range(n):
        v = c[i] - (c[i + 1] if i < n - 1 else 0.0) - le[i] * prev
        v2 = c2[i] - (c2[i + 1] if i < n - 1 else 0.0) - le2[i] * prev2
        prev = v * inv_d[i]
        prev2 = v2 * inv_d2[i]
        y[i] = prev
        y2[i] = prev2
    nxt = 0.0
    nxt2 = 0.0
    for i in range(n - 1, -1, -1):
        v = y[i]
        v2 = y2[i]
        if i < n - 1:
            v -= le[i + 1] * nxt
            v2 -= le2[i + 1] * nxt2
            v *= inv_d[i]
            v2 *= inv_d2[i]
            out[i + 1] = nxt - v
            out2[i + 1] = nxt2 - v2
        else:
            v *= inv_d[i]
            v2 *= inv_d2[i]
        nxt = v
        nxt2 = v2
    out[0] = nxt
    out2[0] = nxt2


@kernel()
def factors(sigma, prob, n):  # type: ignore[no-untyped-def]
    """The tridiagonal factors of the xi and zeta systems at the current penalties."""
    s1, s2, s3, s4, s5 = sigma[0], sigma[1], sigma[2], sigma[3], sigma[4]
    step, delta = prob[P_STEP], prob[P_DELTA]
    fx_d, fx_e = tridiagonal_factor(s1 + s4, s2 * step * step, True, n)
    fz_d, fz_e = tridiagonal_factor(s5, s3 * delta * delta, False, n)
    return fx_d, fx_e, fz_d, fz_e


# ------------------------------------------------------------------------ the z sub-problems


@kernel()
def _scalar_newtons(r, sc, m, pb, a, s1, s2, s5, target_p, target_m, lo_p, hi_p, m_floor,
                    steps, now):  # type: ignore[no-untyped-def]
    """One step's P_b sub-problem, then its m sub-problem, for maps that are not linear
    (:func:`_scalar_newton` each); returns the new m, P_b and f_phi's terms there. Both in one
    call: its arguments (the step's coefficients, the model's scalars, the terms) are passed
    once. Not inlined into iterate (inlined, it doubled iterate's compile)."""
    pb, now = _scalar_newton(r, sc, m, pb, a, s1, s5, target_p, lo_p, hi_p, False, steps, now)
    m, now = _scalar_newton(r, sc, m, pb, a, s1, s2, target_m, m_floor, 1e300, True, steps,
                            now)
    return m, pb, now


@kernel(inline="always")
def _scalar_newton(r, sc, m, pb, a, s1, s2, target, lo, hi, wrt_mass, steps,
                   now):  # type: ignore[no-untyped-def]
    """Safeguarded Newton on s1/2 (a + f)^2 + s2/2 (x - target)^2 over x = m or P_b.

    ``now`` are f_phi's (f, f_m, f_mm, f_p, f_pp) at (m, P_b); returns the new x and the terms
    there, so that every evaluation serves both the line search and the next step.
    """
    x = m if wrt_mass else pb
    for _ in range(steps):
        f = now[0]
        g = now[1] if wrt_mass else now[3]
        gg = now[2] if wrt_mass else now[4]
        resid = a + f
        q0 = 0.5 * s1 * resid * resid + 0.5 * s2 * (x - target) ** 2
        grad = s1 * resid * g + s2 * (x - target)
        hess = s1 * (g * g + (resid if resid > 0.0 else 0.0) * gg) + s2
        step = -grad / hess
        accepted = False
        t = 1.0
        for _ in range(9):
            cand = x + t * step
            if cand < lo:
                cand = lo
            elif cand > hi:
                cand = hi
            trial = terms(r, sc, cand, pb) if wrt_mass else terms(r, sc, m, cand)
            q1 = 0.5 * s1 * (a + trial[0]) ** 2 + 0.5 * s2 * (cand - target) ** 2
            if q1 <= q0 + 1e-15 * abs(q0):
                x = cand
                now = trial
                accepted = True
                break
            t *= 0.5
        if not accepted:
            break
        if wrt_mass:
            m = x
        else:
            pb = x
    return x, now


# The z-updates and multipliers of an iteration run as stages over the horizon: each loop is
# short, branch-free (selects) and without loop-carried dependencies, so the core overlaps the
# latency chains of many steps and the linear-map loops vectorise. The stages' rows of the
# scratch (SW_*): a = chi - xi + lam1, the sub-problems' targets, the relaxed x-block values.


@kernel()
def _relax_stage(state, burnt, used, bnd, prob, alpha, work):  # type: ignore[no-untyped-def]
    """Over-relaxed x-block values (rows 2-5), E and phi (projections), sub-problem data."""
    chi, xi, zeta, energy = state[CHI], state[XI], state[ZETA], state[ENERGY]
    phi, mass, pb = state[PHI], state[MASS], state[PB]
    lam1, lam2, lam3 = state[LAM1], state[LAM2], state[LAM3]
    lam4, lam5 = state[LAM4], state[LAM5]
    phi_lo, phi_up = bnd[B_PHI_LO], bnd[B_PHI_UP]
    m0, e0, e_lo, e_up = prob[P_M0], prob[P_E0], prob[P_E_LO], prob[P_E_UP]
    keep = 1.0 - alpha
    for i in range(xi.shape[0]):
        br = alpha * burnt[i] + keep * (m0 - mass[i])
        ur = alpha * used[i] + keep * (e0 - energy[i])
        zr = alpha * zeta[i] + keep * pb[i]
        xr = alpha * xi[i] + keep * phi[i]
        e = e0 - ur - lam3[i]
        e = e_lo if e < e_lo else e
        energy[i] = e_up if e > e_up else e
        v = xr + lam4[i]
        v = phi_lo[i] if v < phi_lo[i] else v
        phi[i] = phi_up[i] if v > phi_up[i] else v
        work[SW_A, i] = chi[i] - xi[i] + lam1[i]
        work[SW_TARGET_P, i] = zr + lam5[i]
        work[SW_TARGET_M, i] = m0 - br - lam2[i]
        work[SW_BURNT, i] = br
        work[SW_USED, i] = ur
        work[SW_ZETA, i] = zr
        work[SW_XI, i] = xr


LINEAR_NEWTON_STEPS = 2
"""The Newton steps per sub-problem of the linear-map loops (AdmmSettings.newton_steps'
default); other counts take the per-step path of the maps that are not all linear."""


@kernel()
def _linear_z_stage(coef, ab, state, scratch, sigma, bnd, m_floor,
                    work):  # type: ignore[no-untyped-def]
    """The P_b and m sub-problems for linear maps and f_phi's terms at the result
    (:func:`_linear_z`), LINEAR_NEWTON_STEPS Newton steps each. The count is a constant: LLVM
    then unrolls the steps, and the loops over the horizon become innermost and vectorise.
    Other counts take the per-step path (the same sub-problems), so that these loops are
    compiled once (each copy ~2.5 s of the first compile's critical path)."""
    _linear_z(coef, ab, state, scratch, sigma, bnd, m_floor, LINEAR_NEWTON_STEPS, work)


@kernel(inline="always")
def _linear_z(coef, ab, state, scratch, sigma, bnd, m_floor, steps,
              work):  # type: ignore[no-untyped-def]
    """The P_b and m sub-problems for linear maps and f_phi's terms at the result: ``steps``
    projected Gauss-Newton steps each (curvature kept positive), each result kept only if it
    lowers its sub-problem's objective."""
    mass, pb = state[MASS], state[PB]
    f, fm, fmm, fp, fpp = scratch[T_F], scratch[T_FM], scratch[T_FMM], scratch[T_FP], \
        scratch[T_FPP]
    s1, s2, s5 = sigma[0], sigma[1], sigma[4]
    pb_lo, pb_up = bnd[B_PB_LO], bnd[B_PB_UP]
    n = pb.shape[0]
    for i in range(n):  # P_b: min s1/2 (base - a_p c(P))^2 + s5/2 (P - t)^2
        d = drive_at(coef, i, mass[i])[0]
        ap = coef[C_LIN_AP, i]
        base = work[SW_A, i] + coef[C_LIN_K, i] + coef[C_LIN_AM, i] * d
        t = work[SW_TARGET_P, i]
        lo = pb_lo[i]
        hi = pb_up[i]
        p = pb[i]
        curv = 2.0 * ab * ap
        r = base - ap * (p - ab * p * p)
        q0 = 0.5 * s1 * r * r + 0.5 * s5 * (p - t) * (p - t)
        x = p
        for _ in range(steps):
            r = base - ap * (x - ab * x * x)
            r1 = -ap * (1.0 - 2.0 * ab * x)
            h = s1 * (r1 * r1 + (r * curv if r > 0.0 else 0.0)) + s5
            x -= (s1 * r * r1 + s5 * (x - t)) / h
            x = lo if x < lo else x
            x = hi if x > hi else x
        r = base - ap * (x - ab * x * x)
        q1 = 0.5 * s1 * r * r + 0.5 * s5 * (x - t) * (x - t)
        pb[i] = x if q1 <= q0 else p
    for i in range(n):  # m: min s1/2 (base + a_m P_drv(m))^2 + s2/2 (m - c)^2
        p = pb[i]
        am = coef[C_LIN_AM, i]
        base = work[SW_A, i] + coef[C_LIN_K, i] - coef[C_LIN_AP, i] * (p - ab * p * p)
        t = work[SW_TARGET_M, i]
        m = mass[i]
        r = base + am * drive_at(coef, i, m)[0]
        q0 = 0.5 * s1 * r * r + 0.5 * s2 * (m - t) * (m - t)
        x = m
        for _ in range(steps):
            d, d1, d2 = drive_at(coef, i, x)
            r = base + am * d
            r1 = am * d1
            h = s1 * (r1 * r1 + (r * am * d2 if r > 0.0 else 0.0)) + s2
            x -= (s1 * r * r1 + s2 * (x - t)) / h
            x = m_floor if x < m_floor else x
        r = base + am * drive_at(coef, i, x)[0]
        q1 = 0.5 * s1 * r * r + 0.5 * s2 * (x - t) * (x - t)
        mass[i] = x if q1 <= q0 else m
    for i in range(n):  # f_phi's terms at the new (m, P_b)
        p = pb[i]
        d, d1, d2 = drive_at(coef, i, mass[i])
        am = coef[C_LIN_AM, i]
        ap = coef[C_LIN_AP, i]
        f[i] = coef[C_LIN_K, i] + am * d - ap * (p - ab * p * p)
        fm[i] = am * d1
        fmm[i] = am * d2
        fp[i] = -ap * (1.0 - 2.0 * ab * p)
        fpp[i] = 2.0 * ap * ab


@kernel()
def _multiplier_stage(state, f, prob, out, last, work):  # type: ignore[no-untyped-def]
    """Residuals of the five rows at the new iterate and the scaled multiplier steps (the
    residuals into out's R_* rows on the last iteration of a batch)."""
    chi, xi, energy, phi = state[CHI], state[XI], state[ENERGY], state[PHI]
    mass, pb = state[MASS], state[PB]
    lam1, lam2, lam3 = state[LAM1], state[LAM2], state[LAM3]
    lam4, lam5 = state[LAM4], state[LAM5]
    m0, e0 = prob[P_M0], prob[P_E0]
    for i in range(xi.shape[0]):
        r1 = chi[i] - xi[i] + f[i]
        r2 = mass[i] - m0 + work[SW_BURNT, i]
        r3 = energy[i] - e0 + work[SW_USED, i]
        r4 = work[SW_XI, i] - phi[i]
        r5 = work[SW_ZETA, i] - pb[i]
        lam1[i] += r1
        lam2[i] += r2
        lam3[i] += r3
        lam4[i] += r4
        lam5[i] += r5
        if last:
            out[R_CHI, i] = r1
            out[R_MASS, i] = r2
            out[R_ENERGY, i] = r3
            out[R_PHI, i] = r4
            out[R_PB, i] = r5


# ------------------------------------------------------------------------ one batch


@kernel()
def fill_terms(model, state, scratch):  # type: ignore[no-untyped-def]
    """f_phi's terms at (m, P_b) into scratch's T_F..T_FPP rows (before the first iterate)."""
    sc = scalars(model)
    mass, pb = state[MASS], state[PB]
    for i in range(mass.shape[0]):
        t = terms(row(model, i), sc, mass[i], pb[i])
        for k in range(5):
            scratch[T_F + k, i] = t[k]


@kernel()
def iterate(model, iters, state, sigma, facs, bnd, prob, alpha, newton_steps, out,
            scratch):  # type: ignore[no-untyped-def]
    """Run ``iters`` ADMM iterations in place (``facs``: :func:`factors` at ``sigma``). On
    return ``out`` holds, for the last iteration, the residuals (R_* rows), the dual residual
    (S_*), and f_phi, its derivatives, the mass burnt and the energy used (OUT_*).
    ``scratch`` (SCRATCH_ROWS x N, kept by the caller across calls) holds f_phi's terms at
    the current (m, P_b) in its T_F..T_FPP rows (see :func:`fill_terms`)."""
    chi, xi, zeta, energy = state[CHI], state[XI], state[ZETA], state[ENERGY]
    phi, mass, pb = state[PHI], state[MASS], state[PB]
    lam1, lam2, lam3 = state[LAM1], state[LAM2], state[LAM3]
    lam4, lam5 = state[LAM4], state[LAM5]
    fac_xi_d, fac_xi_e, fac_zeta_d, fac_zeta_e = facs
    pb_lo, pb_up = bnd[B_PB_LO], bnd[B_PB_UP]
    m0, e0, step, delta = prob[P_M0], prob[P_E0], prob[P_STEP], prob[P_DELTA]
    m_floor = prob[P_M_FLOOR]
    n = xi.shape[0]
    sc = scalars(model)
    linear = sc[S_ARCH] == LINEAR
    ab = sc[S_A_BAT]
    s1, s2, s3, s4, s5 = sigma[0], sigma[1], sigma[2], sigma[3], sigma[4]
    f, fm, fmm, fp, fpp = scratch[T_F], scratch[T_FM], scratch[T_FMM], scratch[T_FP], \
        scratch[T_FPP]
    rhs, work, burnt, used = scratch[T_RHS], scratch[T_WORK], scratch[T_BURNT], scratch[T_USED]
    rhs_z, work_z = scratch[T_RHS_ZETA], scratch[T_WORK_ZETA]
    prev_slack, prev_burnt = scratch[T_PREV_SLACK], scratch[T_PREV_BURNT]
    prev_zeta = scratch[T_PREV_ZETA]
    prev_mass, prev_pb, prev_energy = scratch[T_PREV_MASS], scratch[T_PREV_PB], \
        scratch[T_PREV_ENERGY]
    prev_phi, prev_f = scratch[T_PREV_PHI], scratch[T_PREV_F]
    sweep = scratch[T_SWEEP:]
    for it in range(iters):
        last = it == iters - 1
        if last:
            # Bx of the previous iteration, for the dual residual.
            acc = 0.0
            for i in range(n):
                prev_slack[i] = chi[i] - xi[i]
                prev_burnt[i] = acc
                acc += step * xi[i]
                prev_zeta[i] = zeta[i]
                prev_mass[i] = mass[i]
                prev_pb[i] = pb[i]
                prev_energy[i] = energy[i]
                prev_phi[i] = phi[i]
                prev_f[i] = f[i]
        # chi, then the right-hand sides of the xi system, -grad + s1 (chi + f + lam1)
        # - s2 A^T (m - m0 + lam2) + s4 (phi - lam4), and of the zeta system,
        # -s3 delta A^T (E - E0 + lam3) + s5 (P_b - lam5), in one backward pass (its two
        # running sums are independent chains), then both systems' solves at once.
        acc = 0.0
        acc_z = 0.0
        for i in range(n - 1, -1, -1):
            v = xi[i] - f[i] - lam1[i]
            chi[i] = v if v > 0.0 else 0.0
            rhs[i] = (-step + s1 * (chi[i] + f[i] + lam1[i]) - s2 * step * acc
                      + s4 * (phi[i] - lam4[i]))
            acc += mass[i] - m0 + lam2[i]
            acc_z += energy[i] - e0 + lam3[i]
            rhs_z[i] = -s3 * delta * acc_z + s5 * (pb[i] - lam5[i])
        structured_solves(fac_xi_d, fac_xi_e, rhs, xi, work, fac_zeta_d, fac_zeta_e, rhs_z,
                          zeta, work_z)
        acc_b = 0.0
        acc_u = 0.0
        for i in range(n):
            burnt[i] = acc_b
            acc_b += step * xi[i]
            acc_u += delta * zeta[i]
            used[i] = acc_u
        _relax_stage(state, burnt, used, bnd, prob, alpha, sweep)
        if linear and newton_steps == LINEAR_NEWTON_STEPS:
            _linear_z_stage(model[0], ab, state, scratch, sigma, bnd, m_floor, sweep)
        else:
            for i in range(n):
                now = (f[i], fm[i], fmm[i], fp[i], fpp[i])
                mass[i], pb[i], now = _scalar_newtons(
                    row(model, i), sc, mass[i], pb[i], sweep[SW_A, i], s1, s2, s5,
                    sweep[SW_TARGET_P, i], sweep[SW_TARGET_M, i], pb_lo[i], pb_up[i], m_floor,
                    newton_steps, now)
                f[i], fm[i], fmm[i], fp[i], fpp[i] = now
        _multiplier_stage(state, f, prob, out, last, sweep)
    # Dual residual and the quantities the stopping rule normalises by.
    for i in range(n):
        d_slack = (chi[i] - xi[i]) - prev_slack[i]
        d_burnt = burnt[i] - prev_burnt[i]
        d_zeta = zeta[i] - prev_zeta[i]
        out[S_MASS, i] = s1 * fm[i] * d_slack + s2 * d_burnt
        out[S_PB, i] = s1 * fp[i] * d_slack - s5 * d_zeta
        out[OUT_F, i] = f[i]
        out[OUT_FM, i] = fm[i]
        out[OUT_FP, i] = fp[i]
        out[OUT_BURNT, i] = burnt[i]
        out[OUT_USED, i] = used[i]


# ------------------------------------------------------------------------ the whole solve


@kernel(inline="always")
def _norm(x):  # type: ignore[no-untyped-def]
    acc = 0.0
    for v in x:
        acc += v * v
    return math.sqrt(acc)


@kernel()
def run(model, state, penalties, bnd, prob, fset, iset, best, info, scratch,
        chunk_end):  # type: ignore[no-untyped-def]
    """The ADMM solve: iterations, residuals, the certified stop, the stall and residual
    fall-backs and the adaptive penalties; returns a STOP_* code.

    ``state`` and the penalties (``penalties[SIG_NOW]``, adapted within SIG_LO..SIG_HI) are
    updated in place (warm starts); ``best`` (PLAN_ROWS x N) receives the best feasible
    repaired plan seen (repair.simulate_plan, which brings a fuel rate the iterate leaves a
    little over its bound down to it: at an optimum that holds the gas turbine at its limit
    every iterate's plan is over it otherwise) and ``info`` (from layout.fresh_info) the
    figures named by O_*. The call returns STOP_PAUSED once the solve reaches ``chunk_end``
    iterations (before the limit): called again with the same arrays (``scratch``:
    SCRATCH_ROWS x N) it goes on as if it had not paused, which is how a caller keeps a
    wall-clock deadline (numba has no clock). Pauses at multiples of the check interval
    leave the iterates exactly those of one uninterrupted call.
    """
    chi, xi, zeta, energy = state[CHI], state[XI], state[ZETA], state[ENERGY]
    phi, mass, pb = state[PHI], state[MASS], state[PB]
    lam1, lam2, lam3 = state[LAM1], state[LAM2], state[LAM3]
    lam5 = state[LAM5]
    sigma = penalties[SIG_NOW]
    m0, e0 = prob[P_M0], prob[P_E0]
    n = xi.shape[0]
    max_iter = iset[I_MAX_ITER]
    check = iset[I_CHECK]
    gap_every = iset[I_GAP]
    penalty_every = iset[I_PENALTY]
    rule = iset[I_RULE]
    rel_r = np.empty(5)
    rel_d = np.empty(5)
    stall_window = iset[I_STALL]
    eps_abs = fset[F_EPS_ABS]
    eps_rel = fset[F_EPS_REL]
    eps_gap = fset[F_EPS_GAP]
    out = np.zeros((OUT_ROWS, n))
    iteration = int(info[O_ITER])
    if iteration == 0:
        fill_terms(model, state, scratch)
    trial = np.empty((PLAN_ROWS, n))
    w = np.empty(n)
    r_blocks = np.empty(5)
    eps_p = np.empty(5)
    root = math.sqrt(n)
    best_fuel = info[O_FUEL]
    best_bound = info[O_BOUND]
    best_iter = int(info[O_BEST_ITER])
    stall_fuel = info[O_STALL_FUEL]
    stall_iter = int(info[O_STALL_ITER])
    last_fuel = info[O_LAST_FUEL]
    changes = int(info[O_CHANGES])
    status = STOP_MAX_ITERATIONS
    r_norm = info[O_R]
    s_norm = info[O_S]
    until = min(max_iter, chunk_end)
    facs = factors(sigma, prob, n)
    while iteration < until:
        batch = min(check, until - iteration)
        iterate(model, batch, state, sigma, facs, bnd, prob, fset[F_ALPHA], iset[I_NEWTON],
                out, scratch)
        iteration += batch
        r2 = 0.0
        for k in range(5):
            r_blocks[k] = _norm(out[R_CHI + k])
            r2 += r_blocks[k] * r_blocks[k]
        r_norm = math.sqrt(r2)
        s_norm = math.hypot(_norm(out[S_MASS]), _norm(out[S_PB]))
        if not (math.isfinite(r_norm) and math.isfinite(s_norm) and math.isfinite(_norm(pb))
                and math.isfinite(_norm(mass))):
            status = STOP_NON_FINITE
            break
        fuel, _, excess = simulate_plan(model, pb, bnd, prob, trial)
        if excess <= fset[F_FEAS_TOL] and fuel < best_fuel:
            best_fuel = fuel
            best_iter = iteration
            copy_rows(trial, best)
        # The bound costs a few iterations: evaluate it at the first check (a warm start may
        # be certified at once), every gap_every iterations, and at every check once the
        # repaired plan's fuel has settled (moved by less than 10 eps_gap since the last
        # check), when a certificate is likely.
        settled = abs(fuel - last_fuel) <= 10.0 * eps_gap * abs(fuel)
        last_fuel = fuel
        if iset[I_USE_GAP] and (iteration <= check or settled or iteration % gap_every < batch):
            enough = best_fuel / (1.0 + eps_gap) if math.isfinite(best_fuel) else np.inf
            bound = _bound_of(model, sigma[2], lam3, trial, bnd, prob, w, enough,
                              FINAL_PASSES if settled else CHECK_PASSES)
            if bound > best_bound:
                best_bound = bound
            # Relative to the bound (<= the optimum), so that the error is within eps_gap of
            # the optimum itself; only once a feasible plan exists (best_fuel is finite).
            if certified(best_fuel, best_bound, eps_gap):
                status = STOP_GAP
                break
        # Residual rule: per-block primal tolerances, per-term dual normaliser.
        f = out[OUT_F]
        scale = max(_norm(f), _norm(chi - xi))
        eps_p[0] = root * eps_abs + eps_rel * scale
        eps_p[1] = root * eps_abs + eps_rel * max(_norm(mass), _norm(out[OUT_BURNT]), m0 * root)
        eps_p[2] = root * eps_abs + eps_rel * max(_norm(energy), _norm(out[OUT_USED]), e0 * root)
        eps_p[3] = root * eps_abs + eps_rel * max(_norm(xi), _norm(phi))
        eps_p[4] = root * eps_abs + eps_rel * max(_norm(zeta), _norm(pb))
        y1 = sigma[0] * lam1
        scale_d = max(_norm(out[OUT_FM] * y1), sigma[1] * _norm(lam2), _norm(out[OUT_FP] * y1),
                      sigma[4] * _norm(lam5))
        eps_d = math.sqrt(2.0 * n) * eps_abs + eps_rel * scale_d
        done = s_norm <= eps_d
        for k in range(5):
            if r_blocks[k] > eps_p[k]:
                done = False
        if done:
            status = STOP_RESIDUALS
            break
        if stall_window > 0:
            if fuel < stall_fuel * (1.0 - fset[F_STALL_TOL]):
                stall_fuel = fuel
                stall_iter = iteration
            elif iteration - stall_iter >= stall_window:
                status = STOP_STALL
                break
        if penalty_every > 0 and iteration % penalty_every < batch and rule == RULE_ROWS:
            _own_duals(state, scratch, sigma, eps_p, root * eps_abs, eps_rel, rel_r, rel_d,
                       r_blocks)
            worst = 0.0
            for k in range(5):
                worst = max(worst, rel_r[k], rel_d[k])
            if worst > 10.0 and adapt_rows(penalties, rel_r, rel_d, fset[F_TAU_MAX],
                                           fset[F_MU], state):
                changes += 1
                facs = factors(sigma, prob, n)
        elif penalty_every > 0 and iteration % penalty_every < batch:
            rel_s = s_norm / max(eps_d, 1e-300)
            r_tot = 0.0
            worst = rel_s
            for k in range(5):
                rel = r_blocks[k] / max(eps_p[k], 1e-300)
                r_tot += rel * rel
                worst = max(worst, rel)
            if worst > 10.0 and adapt(penalties, r_blocks, eps_p, rel_s, math.sqrt(r_tot),
                                      fset[F_TAU_MAX], fset[F_MU], state):
                changes += 1
                facs = factors(sigma, prob, n)
    if status == STOP_MAX_ITERATIONS and iteration < max_iter:
        status = STOP_PAUSED
    obj = 0.0
    step = prob[P_STEP]
    for i in range(n):
        obj += step * xi[i]
    (info[O_ITER], info[O_R], info[O_S], info[O_FUEL], info[O_BOUND], info[O_CHANGES],
     info[O_OBJECTIVE], info[O_BEST_ITER], info[O_STALL_FUEL], info[O_STALL_ITER],
     info[O_LAST_FUEL]) = (iteration, r_norm, s_norm, best_fuel, best_bound, changes, obj,
                           best_iter, stall_fuel, stall_iter, last_fuel)
    if status != STOP_NON_FINITE and status != STOP_GAP and status != STOP_PAUSED:
        closing_bound(model, sigma, lam3, best, bnd, prob, eps_gap, info)
    return status


@kernel()
def adapt(penalties, r_blocks, eps_p, s_rel, r_tot, tau_max, mu,
          state):  # type: ignore[no-untyped-def]
    """Section V's penalty rule on normalised residuals (the blocks have different units),
    bounded, with the scaled multipliers rescaled by sigma_old / sigma_new; True if changed.

    ``r_blocks`` and ``eps_p``: each row's primal residual norm and tolerance; ``s_rel`` the
    dual residual over its tolerance, ``r_tot`` the norm of the rows' relative residuals; a
    row whose relative residual exceeds mu times the dual's has its penalty multiplied by
    tau (sqrt(r_tot / s_rel) within [1/tau_max, tau_max], else tau_max), one whose dual
    exceeds mu times its own divided by tau; ``penalties``' SIG_NOW row changes in place,
    bounded to SIG_LO..SIG_HI, and the state's multiplier rows LAM1..LAM5 are rescaled."""
    sigma = penalties[SIG_NOW]
    sig_lo = penalties[SIG_LO]
    sig_hi = penalties[SIG_HI]
    gamma = math.sqrt(r_tot / s_rel) if s_rel > 0.0 and r_tot > 0.0 else tau_max
    if 1.0 <= gamma < tau_max:
        tau = gamma
    elif gamma > 1.0 / tau_max and gamma < 1.0:
        tau = 1.0 / gamma
    else:
        tau = tau_max
    changed = False
    for k in range(5):
        rel = r_blocks[k] / max(eps_p[k], 1e-300)
        new = sigma[k]
        if rel > mu * s_rel:
            new = sigma[k] * tau
        elif s_rel > mu * rel:
            new = sigma[k] / tau
        if _set_penalty(state, sigma, k, new, sig_lo[k], sig_hi[k]):
            changed = True
    return changed


@kernel()
def _own_duals(state, scratch, sigma, eps_p, abs_part, eps_rel, rel_r, rel_d,
               r_blocks):  # type: ignore[no-untyped-def]
    """Each row's primal residual over its tolerance (rel_r) and its own dual residual over
    its own (rel_d): sigma_k times the change over the last iteration of the row's second
    block (f_phi, m, E, phi, P_b), against sigma_k times the larger of its scaled
    multiplier and its values' scale (eps_p's relative part over eps_rel)."""
    n = state.shape[1]
    now = (scratch[T_F], state[MASS], state[ENERGY], state[PHI], state[PB])
    before = (scratch[T_PREV_F], scratch[T_PREV_MASS], scratch[T_PREV_ENERGY],
              scratch[T_PREV_PHI], scratch[T_PREV_PB])
    for k in range(5):
        a, b = now[k], before[k]
        acc = 0.0
        lam = 0.0
        lk = state[LAM1 + k]
        for i in range(n):
            d = a[i] - b[i]
            acc += d * d
            lam += lk[i] * lk[i]
        scale = max(math.sqrt(lam), (eps_p[k] - abs_part) / max(eps_rel, 1e-300))
        rel_r[k] = r_blocks[k] / max(eps_p[k], 1e-300)
        rel_d[k] = math.sqrt(acc) / max(abs_part / sigma[k] + eps_rel * scale, 1e-300)


@kernel()
def adapt_rows(penalties, rel_r, rel_d, tau_max, mu, state):  # type: ignore[no-untyped-def]
    """The penalty rule row by row: a row whose relative primal residual exceeds mu times its
    own relative dual residual has its penalty multiplied by sqrt(rel_r / rel_d), one whose
    dual exceeds mu times its primal divided by sqrt(rel_d / rel_r); each factor at most the
    row's allowance (tau_max at first, its square root after every reversal of direction, so
    that a row which swings back and forth settles); bounded to SIG_LO..SIG_HI, the scaled
    multipliers rescaled by sigma_old / sigma_new; True if a penalty changed."""
    sigma = penalties[SIG_NOW]
    sig_lo = penalties[SIG_LO]
    sig_hi = penalties[SIG_HI]
    allow = penalties[SIG_ALLOW]
    last = penalties[SIG_LAST]
    changed = False
    for k in range(5):
        r, d = rel_r[k], rel_d[k]
        if r > mu * d:
            way = 1.0
        elif d > mu * r:
            way = -1.0
        else:
            continue
        if way * last[k] < 0.0:
            allow[k] = math.sqrt(min(allow[k], tau_max))
        last[k] = way
        top = min(allow[k], tau_max)
        if way > 0.0:
            new = sigma[k] * (min(math.sqrt(r / d), top) if d > 0.0 else top)
        else:
            new = sigma[k] / (min(math.sqrt(d / r), top) if r > 0.0 else top)
        if _set_penalty(state, sigma, k, new, sig_lo[k], sig_hi[k]):
            changed = True
    return changed


@kernel(inline="always")
def _set_penalty(state, sigma, k, new, lo, hi):  # type: ignore[no-untyped-def]
    """Row k's penalty set to ``new`` bounded to [lo, hi], its scaled multipliers rescaled by
    sigma_old / sigma_new; True if it changed."""
    new = min(max(new, lo), hi)
    if new == sigma[k]:
        return False
    _rescale(state[LAM1 + k], sigma[k] / new)
    sigma[k] = new
    return True


@kernel(inline="always")
def _rescale(a, ratio):  # type: ignore[no-untyped-def]
    for i in range(a.shape[0]):
        a[i] *= ratio
