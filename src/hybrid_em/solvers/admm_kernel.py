"""The compiled ADMM solve (numba): f_phi per step, the structured solves, the iteration stages,
the certificate (a Lagrangian lower bound and the fit of its energy weights), and the set-up and
result figures around them. :mod:`hybrid_em.solvers.admm` calls :func:`run` once per solve and
builds the result.

``fphi_terms`` mirrors :meth:`hybrid_em.program.HorizonProgram.fuel_rate_terms` element by
element (a test keeps the two equal); the model is a per-step coefficient table and a table of
scalars (:func:`model_arrays`).
"""
from __future__ import annotations

import math

import numpy as np

from ..jit import kernel
from ..program import HorizonProgram

PARALLEL = 0
SERIES = 1
LINEAR = 2
"""Either architecture with linear motor, generator and fuel maps (kappa2 = nu2 = beta2 = 0):
f_phi = K + a_m * P_drv(m) - a_p * g^-1(P_b), separable in m and P_b (the Table I instances)."""


# Columns of the per-step coefficient table and entries of the scalar table of a model.
C_ETA2, C_ETA1, C_ETA0, C_FLOOR, C_K0, C_K1, C_K2, C_LIN_K, C_LIN_AM, C_LIN_AP = range(10)
S_ARCH, S_A_BAT, S_NU0, S_NU1, S_NU2, S_B0, S_B1, S_B2, S_SERIES = range(9)


def model_arrays(program: HorizonProgram) -> tuple[np.ndarray, np.ndarray]:
    """The coefficients f_phi needs for the compiled code: a per-step table (10 x N, each
    coefficient contiguous over the horizon, so that the linear-map loops vectorise) and a
    table of scalars. Two arrays rather than a long tuple: LLVM keeps a small argument list
    in registers."""
    p = program
    nu0, nu1, nu2 = (float(c) for c in (p.generator_map.c0, p.generator_map.c1,
                                        p.generator_map.c2))
    b0, b1, b2 = (float(c) for c in (p.fuel_map.c0, p.fuel_map.c1, p.fuel_map.c2))
    series = p.architecture == "series"
    scal = np.array([PARALLEL, 1.0 / (p.voltage_v**2 / p.resistance_ohm * 1e-6), nu0, nu1,
                     nu2, b0, b1, b2, float(series)])
    d = p.drive
    motor = p.motor_map  # arrays of the horizon's length (HorizonProgram makes them so)
    coef = _table(d.eta2_mw_per_kg2, d.eta1_mw_per_kg, d.eta0_mw, p.bounds.floor_drive_power,
                  motor.c0, motor.c1, motor.c2, scal)
    return coef, scal


def linear_maps(program: HorizonProgram) -> bool:
    """Whether the kernel takes its linear-map path for this program."""
    return bool(model_arrays(program)[1][S_ARCH] == LINEAR)


@kernel()
def _table(eta2, eta1, eta0, floor, k0, k1, k2, scal):  # type: ignore[no-untyped-def]
    """The per-step table of model_arrays; sets scal's architecture code (LINEAR when the
    motor, generator and fuel maps are all linear)."""
    n = eta0.shape[0]
    nu0, nu1, b0, b1 = scal[S_NU0], scal[S_NU1], scal[S_B0], scal[S_B1]
    series = scal[S_SERIES] != 0.0
    linear = scal[S_B2] == 0.0 and (not series or scal[S_NU2] == 0.0)
    coef = np.empty((10, n))
    for i in range(n):
        linear = linear and k2[i] == 0.0
        coef[C_ETA2, i] = eta2[i]
        coef[C_ETA1, i] = eta1[i]
        coef[C_ETA0, i] = eta0[i]
        coef[C_FLOOR, i] = 1.0 if floor[i] else 0.0
        coef[C_K0, i] = k0[i]
        coef[C_K1, i] = k1[i]
        coef[C_K2, i] = k2[i]
        if series:
            coef[C_LIN_K, i] = b0 + b1 * nu0 + b1 * nu1 * k0[i]
            coef[C_LIN_AM, i] = b1 * nu1 * k1[i]
            coef[C_LIN_AP, i] = b1 * nu1
        else:
            coef[C_LIN_K, i] = b0 + b1 * k0[i] / k1[i]
            coef[C_LIN_AM, i] = b1
            coef[C_LIN_AP, i] = b1 / k1[i]
    scal[S_ARCH] = LINEAR if linear else (SERIES if series else PARALLEL)
    return coef


@kernel(inline="always")
def _monotone(c0, c1, c2, x):  # type: ignore[no-untyped-def]
    if c2 > 0.0:
        xv = -c1 / (2.0 * c2)
        if x < xv:
            x = xv
    return c0 + (c1 + c2 * x) * x, c1 + 2.0 * c2 * x, 2.0 * c2


@kernel(inline="always")
def row(model, i):  # type: ignore[no-untyped-def]
    """Step i's coefficients as a tuple of floats. Hot helpers take this and scalars() rather
    than arrays: numba reference-counts array arguments of a helper with branches on every
    call (~90 ns here), which dominated the inner loops."""
    c = model[0]
    return (c[0, i], c[1, i], c[2, i], c[3, i], c[4, i], c[5, i], c[6, i], c[7, i], c[8, i],
            c[9, i])


@kernel(inline="always")
def scalars(model):  # type: ignore[no-untyped-def]
    """The model's scalar table as a tuple of floats (see row)."""
    s = model[1]
    return (s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8])


@kernel(inline="always")
def terms(r, sc, m, pb):  # type: ignore[no-untyped-def]
    """(f, f_m, f_mm, f_p, f_pp) at (m, P_b) of the step whose coefficients are r = row(...)."""
    a_bat = sc[S_A_BAT]
    eta2 = r[C_ETA2]
    d = (eta2 * m + r[C_ETA1]) * m + r[C_ETA0]
    d1 = 2.0 * eta2 * m + r[C_ETA1]
    d2 = 2.0 * eta2
    if r[C_FLOOR] != 0.0 and d < 0.0:
        d = 0.0
        d1 = 0.0
        d2 = 0.0
    c = pb - a_bat * pb * pb
    c1 = 1.0 - 2.0 * a_bat * pb
    c2 = -2.0 * a_bat
    arch = sc[S_ARCH]
    if arch == LINEAR:
        am = r[C_LIN_AM]
        ap = r[C_LIN_AP]
        return r[C_LIN_K] + am * d - ap * c, am * d1, am * d2, -ap * c1, -ap * c2
    k0 = r[C_K0]
    k1 = r[C_K1]
    k2 = r[C_K2]
    b0, b1, b2 = sc[S_B0], sc[S_B1], sc[S_B2]
    if arch == PARALLEL:
        if k2 > 0.0:
            disc = k1 * k1 - 4.0 * k2 * (k0 - c)
            if disc < 0.0:
                disc = 0.0
            u = 2.0 * (c - k0) / (k1 + math.sqrt(disc))
        else:
            u = (c - k0) / k1
        der = k1 + 2.0 * k2 * u
        if der < 1e-12:
            der = 1e-12
        u1 = 1.0 / der
        u2 = -2.0 * k2 / (der * der * der)
        y = d - u
        ym = d1
        ymm = d2
        yp = -u1 * c1
        ypp = -(u2 * c1 * c1 + u1 * c2)
        g0, g1, g2 = _monotone(b0, b1, b2, y)
    else:
        e0, e1, e2 = _monotone(k0, k1, k2, d)
        y = e0 - c
        ym = e1 * d1
        ymm = e2 * d1 * d1 + e1 * d2
        yp = -c1
        ypp = -c2
        h0, h1, h2 = _monotone(sc[S_NU0], sc[S_NU1], sc[S_NU2], y)
        f0, f1, f2 = _monotone(b0, b1, b2, h0)
        g0 = f0
        g1 = f1 * h1
        g2 = f2 * h1 * h1 + f1 * h2
    return g0, g1 * ym, g2 * ym * ym + g1 * ymm, g1 * yp, g2 * yp * yp + g1 * ypp


@kernel(inline="always")
def fphi_terms(model, i, m, pb):  # type: ignore[no-untyped-def]
    """(f, f_m, f_mm, f_p, f_pp) of step i at (m, P_b)."""
    return terms(row(model, i), scalars(model), m, pb)


@kernel(inline="always")
def fphi(model, i, m, pb):  # type: ignore[no-untyped-def]
    return fphi_terms(model, i, m, pb)[0]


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
def structured_solve(inv_d, le, c, out, y):  # type: ignore[no-untyped-def]
    """x = D T^-1 D^T c for the factor (inv_d, le) of T, into out; y is workspace. Two passes:
    forward substitution of D^T c, then back substitution fused with applying D."""
    n = c.shape[0]
    prev = 0.0
    for i in range(n):
        v = c[i] - (c[i + 1] if i < n - 1 else 0.0) - le[i] * prev
        prev = v * inv_d[i]
        y[i] = prev
    nxt = 0.0
    for i in range(n - 1, -1, -1):
        v = y[i]
        if i < n - 1:
            v -= le[i + 1] * nxt
            v *= inv_d[i]
            out[i + 1] = nxt - v
        else:
            v *= inv_d[i]
        nxt = v
    out[0] = nxt


# ------------------------------------------------------------------------ iterations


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
# latency chains of many steps and the linear-map loops vectorise. Rows of the work array:
# a = chi - xi + lam1, the P_b and m sub-problems' targets, and the relaxed x-block values.
W_A, W_TARGET_P, W_TARGET_M, W_BURNT, W_USED, W_ZETA, W_XI = range(7)


@kernel()
def _relax_stage(chi, xi, zeta, energy, phi, mass, pb, lam1, lam2, lam3, lam4, lam5, burnt,
                 used, m0, e0, e_lo, e_up, phi_lo, phi_up, alpha,
                 work):  # type: ignore[no-untyped-def]
    """Over-relaxed x-block values (rows 2-5), E and phi (projections), sub-problem data."""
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
        work[W_A, i] = chi[i] - xi[i] + lam1[i]
        work[W_TARGET_P, i] = zr + lam5[i]
        work[W_TARGET_M, i] = m0 - br - lam2[i]
        work[W_BURNT, i] = br
        work[W_USED, i] = ur
        work[W_ZETA, i] = zr
        work[W_XI, i] = xr


@kernel()
def _linear_z_stage(coef, ab, mass, pb, f, fm, fmm, fp, fpp, s1, s2, s5, pb_lo, pb_up, m_floor,
                    work):  # type: ignore[no-untyped-def]
    """The P_b and m sub-problems for linear maps and f_phi's terms at the result: two
    projected Gauss-Newton steps each (curvature kept positive), each result kept only if it
    lowers its sub-problem's objective."""
    n = pb.shape[0]
    for i in range(n):  # P_b: min s1/2 (base - a_p c(P))^2 + s5/2 (P - t)^2
        m = mass[i]
        d = (coef[C_ETA2, i] * m + coef[C_ETA1, i]) * m + coef[C_ETA0, i]
        d = 0.0 if (coef[C_FLOOR, i] != 0.0) & (d < 0.0) else d
        ap = coef[C_LIN_AP, i]
        base = work[W_A, i] + coef[C_LIN_K, i] + coef[C_LIN_AM, i] * d
        t = work[W_TARGET_P, i]
        lo = pb_lo[i]
        hi = pb_up[i]
        p = pb[i]
        curv = 2.0 * ab * ap
        r = base - ap * (p - ab * p * p)
        q0 = 0.5 * s1 * r * r + 0.5 * s5 * (p - t) * (p - t)
        x = p
        for _ in range(2):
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
        e2 = coef[C_ETA2, i]
        e1 = coef[C_ETA1, i]
        e0_ = coef[C_ETA0, i]
        fl = coef[C_FLOOR, i] != 0.0
        base = work[W_A, i] + coef[C_LIN_K, i] - coef[C_LIN_AP, i] * (p - ab * p * p)
        t = work[W_TARGET_M, i]
        m = mass[i]
        d = (e2 * m + e1) * m + e0_
        d = 0.0 if fl & (d < 0.0) else d
        r = base + am * d
        q0 = 0.5 * s1 * r * r + 0.5 * s2 * (m - t) * (m - t)
        x = m
        for _ in range(2):
            d = (e2 * x + e1) * x + e0_
            off = fl & (d < 0.0)
            d = 0.0 if off else d
            d1 = 0.0 if off else 2.0 * e2 * x + e1
            d2 = 0.0 if off else 2.0 * e2
            r = base + am * d
            r1 = am * d1
            h = s1 * (r1 * r1 + (r * am * d2 if r > 0.0 else 0.0)) + s2
            x -= (s1 * r * r1 + s2 * (x - t)) / h
            x = m_floor if x < m_floor else x
        d = (e2 * x + e1) * x + e0_
        d = 0.0 if fl & (d < 0.0) else d
        r = base + am * d
        q1 = 0.5 * s1 * r * r + 0.5 * s2 * (x - t) * (x - t)
        mass[i] = x if q1 <= q0 else m
    for i in range(n):  # f_phi's terms at the new (m, P_b)
        m = mass[i]
        p = pb[i]
        e2 = coef[C_ETA2, i]
        d = (e2 * m + coef[C_ETA1, i]) * m + coef[C_ETA0, i]
        off = (coef[C_FLOOR, i] != 0.0) & (d < 0.0)
        am = coef[C_LIN_AM, i]
        ap = coef[C_LIN_AP, i]
        f[i] = coef[C_LIN_K, i] + am * (0.0 if off else d) - ap * (p - ab * p * p)
        fm[i] = 0.0 if off else am * (2.0 * e2 * m + coef[C_ETA1, i])
        fmm[i] = 0.0 if off else am * 2.0 * e2
        fp[i] = -ap * (1.0 - 2.0 * ab * p)
        fpp[i] = 2.0 * ap * ab


@kernel()
def _multiplier_stage(chi, xi, energy, phi, mass, pb, f, lam1, lam2, lam3, lam4, lam5, m0, e0,
                      out, last, work):  # type: ignore[no-untyped-def]
    """Residuals of the five rows at the new iterate and the scaled multiplier steps (the
    residuals into out's rows 0-4 on the last iteration of a batch)."""
    for i in range(xi.shape[0]):
        r1 = chi[i] - xi[i] + f[i]
        r2 = mass[i] - m0 + work[W_BURNT, i]
        r3 = energy[i] - e0 + work[W_USED, i]
        r4 = work[W_XI, i] - phi[i]
        r5 = work[W_ZETA, i] - pb[i]
        lam1[i] += r1
        lam2[i] += r2
        lam3[i] += r3
        lam4[i] += r4
        lam5[i] += r5
        if last:
            out[0, i] = r1
            out[1, i] = r2
            out[2, i] = r3
            out[3, i] = r4
            out[4, i] = r5


SCRATCH_ROWS = 19
"""Rows of iterate's scratch: f_phi's five terms, the right-hand side and work row of the
structured solves, mass burnt and energy used, the previous iteration's Bx (3), the stages' 7."""


@kernel()
def fill_terms(model, mass, pb, scratch):  # type: ignore[no-untyped-def]
    """f_phi's terms at (m, P_b) into scratch's first five rows (before the first iterate)."""
    sc = scalars(model)
    for i in range(mass.shape[0]):
        t = terms(row(model, i), sc, mass[i], pb[i])
        for k in range(5):
            scratch[k, i] = t[k]


@kernel()
def iterate(model, iters, chi, xi, zeta, energy, phi, mass, pb, lam1, lam2, lam3, lam4, lam5,
            sigma, fac_xi_d, fac_xi_e, fac_zeta_d, fac_zeta_e, m0, e0, e_lo, e_up, pb_lo, pb_up,
            phi_lo, phi_up, step, delta, alpha, newton_steps, m_floor, out,
            scratch):  # type: ignore
    """Run ``iters`` ADMM iterations in place. On return ``out`` rows hold, for the last
    iteration: r1..r5 (rows 0-4), s_m, s_p (rows 5-6), f, f_m, f_p (rows 7-9), burnt, used
    (rows 10-11). ``scratch`` (SCRATCH_ROWS x N, kept by the caller across calls) holds f_phi's
    terms at the current (m, P_b) in its first five rows (see :func:`fill_terms`)."""
    n = xi.shape[0]
    sc = scalars(model)
    linear = sc[S_ARCH] == LINEAR
    ab = sc[S_A_BAT]
    s1, s2, s3, s4, s5 = sigma[0], sigma[1], sigma[2], sigma[3], sigma[4]
    f, fm, fmm, fp, fpp = scratch[0], scratch[1], scratch[2], scratch[3], scratch[4]
    rhs, work, burnt, used = scratch[5], scratch[6], scratch[7], scratch[8]
    prev_slack, prev_burnt, prev_zeta = scratch[9], scratch[10], scratch[11]
    sweep = scratch[12:]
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
        for i in range(n):
            v = xi[i] - f[i] - lam1[i]
            chi[i] = v if v > 0.0 else 0.0
        # xi system rhs: -grad + s1 (chi + f + lam1) - s2 A^T (m - m0 + lam2) + s4 (phi - lam4)
        acc = 0.0
        for i in range(n - 1, -1, -1):
            rhs[i] = (-step + s1 * (chi[i] + f[i] + lam1[i]) - s2 * step * acc
                      + s4 * (phi[i] - lam4[i]))
            acc += mass[i] - m0 + lam2[i]
        structured_solve(fac_xi_d, fac_xi_e, rhs, xi, work)
        acc = 0.0
        for i in range(n - 1, -1, -1):
            acc += energy[i] - e0 + lam3[i]
            rhs[i] = -s3 * delta * acc + s5 * (pb[i] - lam5[i])
        structured_solve(fac_zeta_d, fac_zeta_e, rhs, zeta, work)
        acc_b = 0.0
        acc_u = 0.0
        for i in range(n):
            burnt[i] = acc_b
            acc_b += step * xi[i]
            acc_u += delta * zeta[i]
            used[i] = acc_u
        _relax_stage(chi, xi, zeta, energy, phi, mass, pb, lam1, lam2, lam3, lam4, lam5, burnt,
                     used, m0, e0, e_lo, e_up, phi_lo, phi_up, alpha, sweep)
        if linear:
            _linear_z_stage(model[0], ab, mass, pb, f, fm, fmm, fp, fpp, s1, s2, s5, pb_lo,
                            pb_up, m_floor, sweep)
        else:
            for i in range(n):
                rw = row(model, i)
                now = (f[i], fm[i], fmm[i], fp[i], fpp[i])
                pb[i], now = _scalar_newton(rw, sc, mass[i], pb[i], sweep[0, i], s1, s5,
                                            sweep[1, i], pb_lo[i], pb_up[i], False,
                                            newton_steps, now)
                mass[i], now = _scalar_newton(rw, sc, mass[i], pb[i], sweep[0, i], s1, s2,
                                              sweep[2, i], m_floor, 1e300, True, newton_steps,
                                              now)
                f[i], fm[i], fmm[i], fp[i], fpp[i] = now
        _multiplier_stage(chi, xi, energy, phi, mass, pb, f, lam1, lam2, lam3, lam4, lam5, m0,
                          e0, out, last, sweep)
    # Dual residual and the quantities the stopping rule normalises by.
    for i in range(n):
        d_slack = (chi[i] - xi[i]) - prev_slack[i]
        d_burnt = burnt[i] - prev_burnt[i]
        d_zeta = zeta[i] - prev_zeta[i]
        out[5, i] = s1 * fm[i] * d_slack + s2 * d_burnt
        out[6, i] = s1 * fp[i] * d_slack - s5 * d_zeta
        out[7, i] = f[i]
        out[8, i] = fm[i]
        out[9, i] = fp[i]
        out[10, i] = burnt[i]
        out[11, i] = used[i]


@kernel()
def repair_plan(pb_in, pb_lo, pb_up, e0, e_lo, e_up, delta, pb):  # type: ignore[no-untyped-def]
    """O(N) repair into pb: clip P_b to its bounds, then lower (raise) it wherever the energy
    would cross E_low (E_up), walking forward so every later state sees the corrected energy."""
    e = e0
    for i in range(pb_in.shape[0]):
        p = pb_in[i]
        p = pb_lo[i] if p < pb_lo[i] else (pb_up[i] if p > pb_up[i] else p)
        nxt = e - delta * p
        if nxt < e_lo:
            p = max((e - e_lo) / delta, pb_lo[i])
        elif nxt > e_up:
            p = min((e - e_up) / delta, pb_up[i])
        e -= delta * p
        pb[i] = p


@kernel()
def simulate_plan(model, pb_in, pb_lo, pb_up, phi_lo, phi_up, m0, e0, e_lo, e_up, step, delta,
                  pb, mass, phi, energy):  # type: ignore[no-untyped-def]
    """Repair a battery plan (:func:`repair_plan`) and fly it (as
    :meth:`HorizonProgram.simulate`).

    Writes the plan, the mass at the start of each step, the fuel rates and E_1..E_N; returns
    (fuel, final mass, largest fuel-rate excess over its upper bound).
    """
    n = pb_in.shape[0]
    repair_plan(pb_in, pb_lo, pb_up, e0, e_lo, e_up, delta, pb)
    e = e0
    m = m0
    fuel = 0.0
    excess = 0.0
    for i in range(n):
        p = pb[i]
        e -= delta * p
        rate = fphi(model, i, m, p)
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


# ------------------------------------------------------------------------ set-up and results


@kernel()
def energy_check(pb_lo, pb_up, e0, e_lo, e_up, delta, tol):  # type: ignore[no-untyped-def]
    """Necessary feasibility conditions and Section V's shortcut in one pass: (code, step).

    code 1: E falls below E_low (by more than tol) at that step even with P_b at its lower
    bound; 2: E rises above E_up at that step even with P_b at its upper bound; 3: P_b at its
    upper bound throughout keeps E within its bounds (the trivial plan); 0: none of these.
    """
    n = pb_lo.shape[0]
    low = 0.0
    high = 0.0
    trivial = True
    for i in range(n):
        low += pb_lo[i]
        high += pb_up[i]
        if e0 - delta * low < e_lo - tol:
            return 1, i
        e = e0 - delta * high
        if e > e_up + tol:
            return 2, i
        if e < e_lo - 1e-12 or e > e_up + 1e-12:
            trivial = False
    return (3, -1) if trivial else (0, -1)


@kernel()
def start_values(model, m0, e0, e_lo, e_up, pb_lo, pb_up, phi_lo, phi_up, step, delta, cold,
                 state):  # type: ignore[no-untyped-def]
    """The magnitudes the penalties are scaled by (the mean fuel rate of the conventional
    flight at the initial mass, P_b = 0, and the battery power that would spend the usable
    energy evenly) and the floor of the mass sub-problem. ``state`` is a solver state (rows
    chi, xi, zeta, E, phi, m, P_b, then the multipliers): with ``cold`` it receives Section V's
    start (the battery at its upper bound, the fuel rate at its lower bound), otherwise (a warm
    start) its P_b and phi are clipped to this problem's bounds."""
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
            state[1, i] = phi_lo[i]
            state[2, i] = p
            state[3, i] = min(max(e, e_lo), e_up)
            state[4, i] = phi_lo[i]
            state[5, i] = m
            state[6, i] = p
            state[0, i] = max(phi_lo[i] - fphi(model, i, m, p), 0.0)
            m -= step * phi_lo[i]
    else:
        for i in range(n):
            state[6, i] = min(max(state[6, i], pb_lo[i]), pb_up[i])
            state[4, i] = min(max(state[4, i], phi_lo[i]), phi_up[i])
    return phi_s, p_s, m0 - step * burn - 1.0


@kernel()
def finish(model, pb, phi, pb_lo, pb_up, phi_up, mass, e0, e_lo, e_up, delta, energy, split,
           violation):  # type: ignore[no-untyped-def]
    """What a result reports of a flown plan: E_1..E_N, the power split (rows: drive, battery
    output, motor, gas turbine, generator, electrical; as HorizonProgram.power_split) and the
    largest violation of each bound (as HorizonProgram.trajectory); returns the plan's fuel
    per unit n*delta (the sum of the fuel rates)."""
    coef, scal = model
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
        violation[0] = max(violation[0], e_lo - e)
        violation[1] = max(violation[1], e - e_up)
        violation[2] = max(violation[2], pb_lo[i] - pb[i])
        violation[3] = max(violation[3], pb[i] - pb_up[i])
        violation[4] = max(violation[4], phi[i] - phi_up[i])
        m = mass[i]
        d = (coef[C_ETA2, i] * m + coef[C_ETA1, i]) * m + coef[C_ETA0, i]
        if coef[C_FLOOR, i] != 0.0 and d < 0.0:
            d = 0.0
        pc = pb[i] - ab * pb[i] * pb[i]
        k0, k1, k2 = coef[C_K0, i], coef[C_K1, i], coef[C_K2, i]
        split[0, i] = d
        split[1, i] = pc
        if scal[S_SERIES] == 0.0:
            if k2 > 0.0:
                disc = max(k1 * k1 - 4.0 * k2 * (k0 - pc), 0.0)
                em = 2.0 * (pc - k0) / (k1 + math.sqrt(disc))
            else:
                em = (pc - k0) / k1
            split[2, i] = em
            split[3, i] = d - em
            split[4, i] = 0.0
            split[5, i] = 0.0
        else:
            el = k0 + (k1 + k2 * d) * d
            gen = el - pc
            split[2, i] = d
            split[3, i] = scal[S_NU0] + (scal[S_NU1] + scal[S_NU2] * gen) * gen
            split[4, i] = gen
            split[5, i] = el
    return rates


# ------------------------------------------------------------------------ certificate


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


@kernel(inline="always")
def _power_at_rate(r, sc, m, target, p, lo, hi):  # type: ignore[no-untyped-def]
    """P_b in [lo, hi] with f_phi(m, P_b) = target (f_phi decreasing in P_b), Newton from p."""
    if sc[S_ARCH] == LINEAR:  # a_p (P - a_bat P^2) = f(m, 0) - target, the root below the peak
        ab = sc[S_A_BAT]
        rhs = (terms(r, sc, m, 0.0)[0] - target) / r[C_LIN_AP]
        disc = 1.0 - 4.0 * ab * rhs
        q = 2.0 * rhs / (1.0 + math.sqrt(disc)) if disc > 0.0 else 0.5 / ab
        return lo if q < lo else (hi if q > hi else q)
    for _ in range(8):
        t = terms(r, sc, m, p)
        if t[3] >= 0.0:
            break
        q = p - (t[0] - target) / t[3]
        q = lo if q < lo else (hi if q > hi else q)
        if abs(q - p) <= 1e-13 * (1.0 + abs(p)):
            return q
        p = q
    return p


@kernel()
def lower_bound(model, w, pb, mass, pb_lo, pb_up, phi_lo, phi_up, m0, e0, e_lo, e_up, step,
                delta, omega, weight):  # type: ignore[no-untyped-def]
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
    n = pb.shape[0]
    sc = scalars(model)
    total = 0.0
    sum_y2 = 0.0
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
            q = _power_at_rate(rk, sc, m, target, p, lo, hi)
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
        sum_y2 += y2
        big_y += y2
    for k in range(n):
        y3 = (w[k] - (w[k + 1] if k < n - 1 else 0.0)) / delta
        total += min(y3 * e_lo, y3 * e_up) - e0 * y3
    return total - m0 * sum_y2


@kernel()
def rate_ranges(model, pb, mass, pb_lo, pb_up, phi_lo, phi_up, bottom,
                top):  # type: ignore[no-untyped-def]
    """Each step's battery powers at the plan's mass that keep its fuel rate within its
    bounds (f_phi falls as P_b rises), into ``bottom`` and ``top``: beyond the power where the
    rate meets its floor the battery saves no fuel, so no minimiser goes past it."""
    sc = scalars(model)
    for k in range(pb.shape[0]):
        r = row(model, k)
        m = mass[k]
        lo = pb_lo[k]
        hi = pb_up[k]
        b = lo
        t = hi
        if terms(r, sc, m, hi)[0] < phi_lo[k]:
            t = _power_at_rate(r, sc, m, phi_lo[k], pb[k], lo, hi)
        if terms(r, sc, m, lo)[0] > phi_up[k]:
            b = _power_at_rate(r, sc, m, phi_up[k], pb[k], lo, hi)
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


@kernel(inline="always")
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
def fit_weights(model, weight, omega, pb, mass, phi, energy, pb_lo, pb_up, phi_lo, phi_up, e0,
                e_lo, e_up, delta, w):  # type: ignore[no-untyped-def]
    """Energy weights w fitted to a plan.

    w is constant between the steps where E touches a bound; each segment's value is the one
    at which the per-step minimisers, within the powers that keep each fuel rate within its
    bounds, spend the segment's energy (from the mean marginal value ``omega`` of its free
    steps; ``weight``: lower_bound's fuel weights c_k). Across a touch of E_low w may only
    fall, across one of E_up only rise (the sign of that step's energy multiplier): adjacent
    segments that break this are merged and refitted (pool-adjacent-violators), and after the
    last touch, when E ends inside its bounds, w is 0 (the energy left has no value).
    """
    n = pb.shape[0]
    tol = 1e-6 * (e_up - e_lo) + 1e-9
    bottom = np.empty(n)
    top_p = np.empty(n)
    rate_ranges(model, pb, mass, pb_lo, pb_up, phi_lo, phi_up, bottom, top_p)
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
    start = 0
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


# ------------------------------------------------------------------------ the whole solve

CHECK_PASSES = 2
"""Bound evaluations per check (ADMM's weights, one refit) while the plan still moves."""
FINAL_PASSES = 3
"""Bound evaluations once the plan has settled (a second refit: where a segment's steps sit
at their ranges' ends the fit needs it, and without it a settled plan within eps_gap waited
for the stall rule, 2000 iterations), and for the bound reported when the solve ends without
a certificate."""

STOP_GAP = 0
STOP_RESIDUALS = 1
STOP_MAX_ITERATIONS = 2
STOP_STALL = 3
STOP_NON_FINITE = 4
STOP_PAUSED = 5
"""Not stopped: the iterations asked for in this call (``chunk_end``) are done; calling
:func:`run` again with the same arrays resumes the solve exactly where it left off."""

# Layout of the settings arrays of :func:`run` (hybrid_em.solvers.admm fills them).
F_EPS_ABS, F_EPS_REL, F_EPS_GAP, F_ALPHA, F_TAU_MAX, F_MU, F_STALL_TOL, F_FEAS_TOL = range(8)
I_MAX_ITER, I_CHECK, I_GAP, I_PENALTY, I_NEWTON, I_STALL, I_USE_GAP = range(7)
# Layout of its info array, which also carries the solve's running figures from one call of
# :func:`run` to the next (see :func:`fresh_info`).
(O_ITER, O_R, O_S, O_FUEL, O_BOUND, O_CHANGES, O_OBJECTIVE, O_BEST_ITER, O_STALL_FUEL,
 O_STALL_ITER, O_LAST_FUEL) = range(11)


def fresh_info() -> np.ndarray:
    """The info array of a solve that has not started: no iteration, no plan, no bound."""
    info = np.zeros(11)
    info[[O_R, O_S]] = np.nan
    info[[O_FUEL, O_STALL_FUEL, O_LAST_FUEL]] = np.inf
    info[O_BOUND] = -np.inf
    return info


@kernel(inline="always")
def certified(fuel, bound, eps_gap):  # type: ignore[no-untyped-def]
    """fuel - bound <= eps_gap * bound with a finite fuel (a feasible plan) and a bound > 0."""
    if not math.isfinite(fuel) or bound <= 0.0:
        return False
    return fuel - bound <= eps_gap * bound


@kernel(inline="always")
def _norm(x):  # type: ignore[no-untyped-def]
    acc = 0.0
    for v in x:
        acc += v * v
    return math.sqrt(acc)


@kernel(inline="always")
def energy_weights(sigma3, lam3, delta, w):  # type: ignore[no-untyped-def]
    """The bound's energy weights from ADMM's energy multipliers (row 3's, scaled): w_k is
    delta times the sum of sigma_3 lambda_3 from step k on."""
    acc = 0.0
    for k in range(w.shape[0] - 1, -1, -1):
        acc += sigma3 * lam3[k]
        w[k] = delta * acc


@kernel()
def _bound_of(model, sigma3, lam3, pb, mass, phi, energy, pb_lo, pb_up, phi_lo, phi_up, m0, e0,
              e_lo, e_up, step, delta, w, enough, passes):  # type: ignore[no-untyped-def]
    """The best of the bounds with ADMM's energy multipliers and with weights refitted to the
    plan's marginal values, ``passes`` evaluations in all; the refits stop once a bound
    reaches ``enough``."""
    n = pb.shape[0]
    energy_weights(sigma3, lam3, delta, w)
    omega = np.empty(n)
    weight = np.empty(n)
    best = -np.inf
    for _ in range(passes):
        bound = lower_bound(model, w, pb, mass, pb_lo, pb_up, phi_lo, phi_up, m0, e0, e_lo,
                            e_up, step, delta, omega, weight)
        best = max(best, bound)
        if best >= enough:
            break
        fit_weights(model, weight, omega, pb, mass, phi, energy, pb_lo, pb_up, phi_lo, phi_up,
                    e0, e_lo, e_up, delta, w)
    return best


@kernel()
def run(model, chi, xi, zeta, energy, phi, mass, pb, lam1, lam2, lam3, lam4, lam5, sigma,
        sig_lo, sig_hi, m0, e0, e_lo, e_up, pb_lo, pb_up, phi_lo, phi_up, step, delta, m_floor,
        fset, iset, best, info, scratch, chunk_end):  # type: ignore[no-untyped-def]
    """The ADMM solve: iterations, residuals, the certified stop, the stall and residual
    fall-backs and the adaptive penalties; returns a STOP_* code.

    The state arrays, ``sigma`` and the multipliers are updated in place (warm starts);
    ``best`` (4 x N) receives the best feasible repaired plan seen (P_b, m, phi, E) and
    ``info`` (from :func:`fresh_info`) the figures named by O_*. The call returns STOP_PAUSED
    once the solve reaches ``chunk_end`` iterations (before the limit): called again with the
    same arrays (``scratch``: SCRATCH_ROWS x N) it goes on as if it had not paused, which is
    how a caller keeps a wall-clock deadline (numba has no clock). Pauses at multiples of the
    check interval leave the iterates exactly those of one uninterrupted call.
    """
    n = xi.shape[0]
    max_iter = iset[I_MAX_ITER]
    check = iset[I_CHECK]
    gap_every = iset[I_GAP]
    penalty_every = iset[I_PENALTY]
    stall_window = iset[I_STALL]
    eps_abs = fset[F_EPS_ABS]
    eps_rel = fset[F_EPS_REL]
    eps_gap = fset[F_EPS_GAP]
    out = np.zeros((12, n))
    iteration = int(info[O_ITER])
    if iteration == 0:
        fill_terms(model, mass, pb, scratch)
    trial = np.empty((4, n))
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
    s1, s2, s3, s4, s5 = sigma[0], sigma[1], sigma[2], sigma[3], sigma[4]
    fx_d, fx_e = tridiagonal_factor(s1 + s4, s2 * step * step, True, n)
    fz_d, fz_e = tridiagonal_factor(s5, s3 * delta * delta, False, n)
    while iteration < until:
        batch = min(check, until - iteration)
        iterate(model, batch, chi, xi, zeta, energy, phi, mass, pb, lam1, lam2, lam3, lam4,
                lam5, sigma, fx_d, fx_e, fz_d, fz_e, m0, e0, e_lo, e_up, pb_lo, pb_up, phi_lo,
                phi_up, step, delta, fset[F_ALPHA], iset[I_NEWTON], m_floor, out, scratch)
        iteration += batch
        r2 = 0.0
        for k in range(5):
            r_blocks[k] = _norm(out[k])
            r2 += r_blocks[k] * r_blocks[k]
        r_norm = math.sqrt(r2)
        s_norm = math.hypot(_norm(out[5]), _norm(out[6]))
        if not (math.isfinite(r_norm) and math.isfinite(s_norm) and math.isfinite(_norm(pb))
                and math.isfinite(_norm(mass))):
            status = STOP_NON_FINITE
            break
        fuel, _, excess = simulate_plan(model, pb, pb_lo, pb_up, phi_lo, phi_up, m0, e0, e_lo,
                                        e_up, step, delta, trial[0], trial[1], trial[2],
                                        trial[3])
        if excess <= fset[F_FEAS_TOL] and fuel < best_fuel:
            best_fuel = fuel
            best_iter = iteration
            best[:, :] = trial
        # The bound costs a few iterations: evaluate it at the first check (a warm start may
        # be certified at once), every gap_every iterations, and at every check once the
        # repaired plan's fuel has settled (moved by less than 10 eps_gap since the last
        # check), when a certificate is likely.
        settled = abs(fuel - last_fuel) <= 10.0 * eps_gap * abs(fuel)
        last_fuel = fuel
        if iset[I_USE_GAP] and (iteration <= check or settled or iteration % gap_every < batch):
            bound = _bound_of(model, sigma[2], lam3, trial[0], trial[1], trial[2], trial[3],
                              pb_lo, pb_up, phi_lo, phi_up, m0, e0, e_lo, e_up, step, delta, w,
                              best_fuel / (1.0 + eps_gap) if math.isfinite(best_fuel) else np.inf,
                              FINAL_PASSES if settled else CHECK_PASSES)
            if bound > best_bound:
                best_bound = bound
            # Relative to the bound (<= the optimum), so that the error is within eps_gap of
            # the optimum itself; only once a feasible plan exists (best_fuel is finite).
            if certified(best_fuel, best_bound, eps_gap):
                status = STOP_GAP
                break
        # Residual rule: per-block primal tolerances, per-term dual normaliser.
        f = out[7]
        scale = max(_norm(f), _norm(chi - xi))
        eps_p[0] = root * eps_abs + eps_rel * scale
        eps_p[1] = root * eps_abs + eps_rel * max(_norm(mass), _norm(out[10]), m0 * root)
        eps_p[2] = root * eps_abs + eps_rel * max(_norm(energy), _norm(out[11]), e0 * root)
        eps_p[3] = root * eps_abs + eps_rel * max(_norm(xi), _norm(phi))
        eps_p[4] = root * eps_abs + eps_rel * max(_norm(zeta), _norm(pb))
        y1 = sigma[0] * lam1
        scale_d = max(_norm(out[8] * y1), sigma[1] * _norm(lam2), _norm(out[9] * y1),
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
        if penalty_every > 0 and iteration % penalty_every < batch:
            rel_s = s_norm / max(eps_d, 1e-300)
            r_tot = 0.0
            worst = rel_s
            for k in range(5):
                rel = r_blocks[k] / max(eps_p[k], 1e-300)
                r_tot += rel * rel
                worst = max(worst, rel)
            if worst > 10.0 and _adapt(sigma, r_blocks, eps_p, rel_s, math.sqrt(r_tot),
                                       fset[F_TAU_MAX], fset[F_MU], sig_lo, sig_hi,
                                       lam1, lam2, lam3, lam4, lam5):
                changes += 1
                s1, s2, s3, s4, s5 = sigma[0], sigma[1], sigma[2], sigma[3], sigma[4]
                fx_d, fx_e = tridiagonal_factor(s1 + s4, s2 * step * step, True, n)
                fz_d, fz_e = tridiagonal_factor(s5, s3 * delta * delta, False, n)
    if status == STOP_MAX_ITERATIONS and iteration < max_iter:
        status = STOP_PAUSED
    obj = 0.0
    for i in range(n):
        obj += step * xi[i]
    (info[O_ITER], info[O_R], info[O_S], info[O_FUEL], info[O_BOUND], info[O_CHANGES],
     info[O_OBJECTIVE], info[O_BEST_ITER], info[O_STALL_FUEL], info[O_STALL_ITER],
     info[O_LAST_FUEL]) = (iteration, r_norm, s_norm, best_fuel, best_bound, changes, obj,
                           best_iter, stall_fuel, stall_iter, last_fuel)
    if status != STOP_NON_FINITE and status != STOP_GAP and status != STOP_PAUSED:
        closing_bound(model, sigma, lam3, best, pb_lo, pb_up, phi_lo, phi_up, m0, e0, e_lo,
                      e_up, step, delta, eps_gap, info)
    return status


@kernel()
def closing_bound(model, sigma, lam3, best, pb_lo, pb_up, phi_lo, phi_up, m0, e0, e_lo, e_up,
                  step, delta, eps_gap, info):  # type: ignore[no-untyped-def]
    """The bound reported at the plan returned by a solve that ended without a certificate
    (its limit, a stall, a deadline): raises info[O_BOUND] when it is tighter."""
    best_fuel = info[O_FUEL]
    if not math.isfinite(best_fuel):
        return
    bound = _bound_of(model, sigma[2], lam3, best[0], best[1], best[2], best[3], pb_lo,
                      pb_up, phi_lo, phi_up, m0, e0, e_lo, e_up, step, delta,
                      np.empty(best.shape[1]), best_fuel / (1.0 + eps_gap), FINAL_PASSES)
    if bound > info[O_BOUND]:
        info[O_BOUND] = bound


@kernel()
def _adapt(sigma, r_blocks, eps_p, s_rel, r_tot, tau_max, mu, sig_lo, sig_hi, lam1, lam2, lam3,
           lam4, lam5):  # type: ignore[no-untyped-def]
    """Section V's penalty rule on normalised residuals (the blocks have different units),
    bounded, with the scaled multipliers rescaled by sigma_old / sigma_new; True if changed."""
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
        new = min(max(new, sig_lo[k]), sig_hi[k])
        if new != sigma[k]:
            ratio = sigma[k] / new
            if k == 0:
                _rescale(lam1, ratio)
            elif k == 1:
                _rescale(lam2, ratio)
            elif k == 2:
                _rescale(lam3, ratio)
            elif k == 3:
                _rescale(lam4, ratio)
            else:
                _rescale(lam5, ratio)
            sigma[k] = new
            changed = True
    return changed


@kernel(inline="always")
def _rescale(a, ratio):  # type: ignore[no-untyped-def]
    for i in range(a.shape[0]):
        a[i] *= ratio
