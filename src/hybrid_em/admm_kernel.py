"""Compiled inner loop of the ADMM solver (numba): element-wise f_phi, tridiagonal solves and
the iteration itself. :mod:`hybrid_em.admm` drives it and owns stopping, penalties and results.

``fphi_terms`` mirrors :meth:`hybrid_em.program.HorizonProgram.fuel_rate_terms` element by
element (a test keeps the two equal); the model is passed as a tuple of coefficient arrays.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .program import HorizonProgram

PARALLEL = 0
SERIES = 1


def model_arrays(program: HorizonProgram) -> tuple:
    """The coefficients f_phi needs, as plain arrays and floats for the compiled code."""
    p = program
    f64 = np.float64
    return (
        PARALLEL if p.architecture == "parallel" else SERIES,
        np.ascontiguousarray(p.drive.eta2_mw_per_kg2, dtype=f64),
        np.ascontiguousarray(p.drive.eta1_mw_per_kg, dtype=f64),
        np.ascontiguousarray(p.drive.eta0_mw, dtype=f64),
        np.ascontiguousarray(p.bounds.floor_drive_power, dtype=np.bool_),
        1.0 / (p.voltage_v**2 / p.resistance_ohm * 1e-6),
        np.ascontiguousarray(p.motor_map.c0, dtype=f64),
        np.ascontiguousarray(p.motor_map.c1, dtype=f64),
        np.ascontiguousarray(p.motor_map.c2, dtype=f64),
        float(np.asarray(p.generator_map.c0)), float(np.asarray(p.generator_map.c1)),
        float(np.asarray(p.generator_map.c2)),
        float(np.asarray(p.fuel_map.c0)), float(np.asarray(p.fuel_map.c1)),
        float(np.asarray(p.fuel_map.c2)),
    )


@njit(cache=True, inline="always")
def _monotone(c0, c1, c2, x):  # type: ignore[no-untyped-def]
    if c2 > 0.0:
        xv = -c1 / (2.0 * c2)
        if x < xv:
            x = xv
    return c0 + (c1 + c2 * x) * x, c1 + 2.0 * c2 * x, 2.0 * c2


@njit(cache=True, inline="always")
def fphi_terms(model, i, m, pb):  # type: ignore[no-untyped-def]
    """(f, f_m, f_mm, f_p, f_pp) of step i at (m, P_b)."""
    (arch, eta2, eta1, eta0, floor, a_bat, k0, k1, k2, nu0, nu1, nu2, b0, b1, b2) = model
    d = (eta2[i] * m + eta1[i]) * m + eta0[i]
    d1 = 2.0 * eta2[i] * m + eta1[i]
    d2 = 2.0 * eta2[i]
    if floor[i] and d < 0.0:
        d = 0.0
        d1 = 0.0
        d2 = 0.0
    c = pb - a_bat * pb * pb
    c1 = 1.0 - 2.0 * a_bat * pb
    c2 = -2.0 * a_bat
    if arch == PARALLEL:
        if k2[i] > 0.0:
            disc = k1[i] * k1[i] - 4.0 * k2[i] * (k0[i] - c)
            if disc < 0.0:
                disc = 0.0
            u = 2.0 * (c - k0[i]) / (k1[i] + math.sqrt(disc))
        else:
            u = (c - k0[i]) / k1[i]
        der = k1[i] + 2.0 * k2[i] * u
        if der < 1e-12:
            der = 1e-12
        u1 = 1.0 / der
        u2 = -2.0 * k2[i] / (der * der * der)
        y = d - u
        ym = d1
        ymm = d2
        yp = -u1 * c1
        ypp = -(u2 * c1 * c1 + u1 * c2)
        g0, g1, g2 = _monotone(b0, b1, b2, y)
    else:
        e0, e1, e2 = _monotone(k0[i], k1[i], k2[i], d)
        y = e0 - c
        ym = e1 * d1
        ymm = e2 * d1 * d1 + e1 * d2
        yp = -c1
        ypp = -c2
        h0, h1, h2 = _monotone(nu0, nu1, nu2, y)
        f0, f1, f2 = _monotone(b0, b1, b2, h0)
        g0 = f0
        g1 = f1 * h1
        g2 = f2 * h1 * h1 + f1 * h2
    return g0, g1 * ym, g2 * ym * ym + g1 * ymm, g1 * yp, g2 * yp * yp + g1 * ypp


@njit(cache=True, inline="always")
def fphi(model, i, m, pb):  # type: ignore[no-untyped-def]
    return fphi_terms(model, i, m, pb)[0]


# ------------------------------------------------------------------------ structured solves


@njit(cache=True)
def tridiagonal_factor(a, b, strict, n):  # type: ignore[no-untyped-def]
    """Cholesky factor (diagonal, sub-diagonal) of T = a*D^T D + b*S, S = I or diag(1..1, 0)."""
    ld = np.empty(n)
    le = np.zeros(n)
    for i in range(n):
        di = (2.0 * a if i < n - 1 else a) + (0.0 if (strict and i == n - 1) else b)
        if i > 0:
            le[i] = -a / ld[i - 1]
            di -= le[i] * le[i]
        ld[i] = math.sqrt(di)
    return ld, le


@njit(cache=True)
def structured_solve(ld, le, c, out):  # type: ignore[no-untyped-def]
    """x = D T^-1 D^T c for the factor (ld, le) of T; written into out."""
    n = c.shape[0]
    y = np.empty(n)
    for i in range(n):
        w = c[i] - (c[i + 1] if i < n - 1 else 0.0)
        if i > 0:
            w -= le[i] * y[i - 1]
        y[i] = w / ld[i]
    for i in range(n - 1, -1, -1):
        v = y[i]
        if i < n - 1:
            v -= le[i + 1] * y[i + 1]
        y[i] = v / ld[i]
    prev = 0.0
    for i in range(n):
        out[i] = y[i] - prev
        prev = y[i]


# ------------------------------------------------------------------------ iterations


@njit(cache=True, inline="always")
def _scalar_newton(model, i, m, pb, a, s1, s2, target, lo, hi, wrt_mass, steps,
                   terms):  # type: ignore[no-untyped-def]
    """Safeguarded Newton on s1/2 (a + f)^2 + s2/2 (x - target)^2 over x = m or P_b.

    ``terms`` are f_phi's (f, f_m, f_mm, f_p, f_pp) at (m, P_b); returns the new x and the terms
    there, so that every evaluation serves both the line search and the next step.
    """
    x = m if wrt_mass else pb
    for _ in range(steps):
        f = terms[0]
        g = terms[1] if wrt_mass else terms[3]
        gg = terms[2] if wrt_mass else terms[4]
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
            if wrt_mass:
                trial = fphi_terms(model, i, cand, pb)
            else:
                trial = fphi_terms(model, i, m, cand)
            q1 = 0.5 * s1 * (a + trial[0]) ** 2 + 0.5 * s2 * (cand - target) ** 2
            if q1 <= q0 + 1e-15 * abs(q0):
                x = cand
                terms = trial
                accepted = True
                break
            t *= 0.5
        if not accepted:
            break
        if wrt_mass:
            m = x
        else:
            pb = x
    return x, terms


@njit(cache=True)
def iterate(model, iters, chi, xi, zeta, energy, phi, mass, pb, lam1, lam2, lam3, lam4, lam5,
            sigma, fac_xi_d, fac_xi_e, fac_zeta_d, fac_zeta_e, m0, e0, e_lo, e_up, pb_lo, pb_up,
            phi_lo, phi_up, step, delta, alpha, newton_steps, m_floor, out):  # type: ignore
    """Run ``iters`` ADMM iterations in place. On return ``out`` rows hold, for the last
    iteration: r1..r5 (rows 0-4), s_m, s_p (rows 5-6), f, f_m, f_p (rows 7-9), burnt, used
    (rows 10-11)."""
    n = xi.shape[0]
    s1, s2, s3, s4, s5 = sigma[0], sigma[1], sigma[2], sigma[3], sigma[4]
    f = np.empty(n)
    fm = np.empty(n)
    fmm = np.empty(n)
    fp = np.empty(n)
    fpp = np.empty(n)
    rhs = np.empty(n)
    burnt = np.empty(n)
    used = np.empty(n)
    prev_slack = np.empty(n)
    prev_burnt = np.empty(n)
    prev_zeta = np.empty(n)
    for i in range(n):
        f[i], fm[i], fmm[i], fp[i], fpp[i] = fphi_terms(model, i, mass[i], pb[i])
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
        structured_solve(fac_xi_d, fac_xi_e, rhs, xi)
        acc = 0.0
        for i in range(n - 1, -1, -1):
            acc += energy[i] - e0 + lam3[i]
            rhs[i] = -s3 * delta * acc + s5 * (pb[i] - lam5[i])
        structured_solve(fac_zeta_d, fac_zeta_e, rhs, zeta)
        acc_b = 0.0
        acc_u = 0.0
        for i in range(n):
            burnt[i] = acc_b
            acc_b += step * xi[i]
            acc_u += delta * zeta[i]
            used[i] = acc_u
        for i in range(n):
            if alpha != 1.0:
                burnt_r = alpha * burnt[i] + (1.0 - alpha) * (m0 - mass[i])
                used_r = alpha * used[i] + (1.0 - alpha) * (e0 - energy[i])
                zeta_r = alpha * zeta[i] + (1.0 - alpha) * pb[i]
                xi_r = alpha * xi[i] + (1.0 - alpha) * phi[i]
            else:
                burnt_r = burnt[i]
                used_r = used[i]
                zeta_r = zeta[i]
                xi_r = xi[i]
            e = e0 - used_r - lam3[i]
            energy[i] = e_lo if e < e_lo else (e_up if e > e_up else e)
            a = chi[i] - xi[i] + lam1[i]
            terms = (f[i], fm[i], fmm[i], fp[i], fpp[i])
            pb[i], terms = _scalar_newton(model, i, mass[i], pb[i], a, s1, s5, zeta_r + lam5[i],
                                          pb_lo[i], pb_up[i], False, newton_steps, terms)
            v = xi_r + lam4[i]
            phi[i] = phi_lo[i] if v < phi_lo[i] else (phi_up[i] if v > phi_up[i] else v)
            c_m = m0 - burnt_r - lam2[i]
            mass[i], terms = _scalar_newton(model, i, mass[i], pb[i], a, s1, s2, c_m, m_floor,
                                            1e300, True, newton_steps, terms)
            f[i], fm[i], fmm[i], fp[i], fpp[i] = terms
            r1 = chi[i] - xi[i] + f[i]
            r2 = mass[i] - m0 + burnt_r
            r3 = energy[i] - e0 + used_r
            r4 = xi_r - phi[i]
            r5 = zeta_r - pb[i]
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


@njit(cache=True)
def repaired_fuel(model, pb, pb_lo, pb_up, phi_lo, m0, e0, e_lo, e_up, step, delta):  # type: ignore
    """Fuel of the repaired plan flown forward (the figure the stall test watches)."""
    n = pb.shape[0]
    energy = e0
    m = m0
    fuel = 0.0
    for i in range(n):
        p = pb[i]
        p = pb_lo[i] if p < pb_lo[i] else (pb_up[i] if p > pb_up[i] else p)
        nxt = energy - delta * p
        if nxt < e_lo:
            p = max((energy - e_lo) / delta, pb_lo[i])
        elif nxt > e_up:
            p = min((energy - e_up) / delta, pb_up[i])
        energy -= delta * p
        rate = fphi(model, i, m, p)
        if rate < phi_lo[i]:
            rate = phi_lo[i]
        fuel += step * rate
        m -= step * rate
    return fuel
