"""The point-mass plant's step compiled (numba): the parallel architecture with one air density
and no normal thrust term, every operation in the order of :meth:`PointMassPlant._rhs` and its
RK4 loop, so that it gives the same numbers. Imported only when a plant asks for it
(``PlantSettings.compiled``): the plant_sim node's start-up does not load numba."""

from __future__ import annotations

import math

import numpy as np

from ..jit import kernel
from ..units import W_PER_MW

# Indices into the parameter vector.
P_G, P_NSYS, P_DRAG, P_KV, P_KG, P_RHO, P_S, P_B0, P_B1, P_A0, P_A1, P_A2 = range(12)
P_MOTOR, P_FLOORED, P_GT_LO, P_GT_UP, P_F0, P_F1, P_F2, P_PHI_LO, P_FUEL_ERR = range(12, 21)
P_ALPHA_LO, P_ALPHA_UP = 21, 22
N_PARAMS = 23


@kernel()
def _rhs(v, gamma, m, v_ref, v_rate, g_ref, g_rate, w, p, out):  # type: ignore[no-untyped-def]
    """Derivatives (v, gamma, h, m) into out[0:4], integrands (P_drv, P_gt, motor, P_gen,
    shortfall) into out[4:9], alpha into out[9]."""
    g = p[P_G]
    n_sys = p[P_NSYS]
    a_v = v_rate + p[P_KV] * (v_ref - v)
    a_g = g_rate + p[P_KG] * (g_ref - gamma)
    q_s = 0.5 * p[P_RHO] * p[P_S] * v * v
    sin_g, cos_g = math.sin(gamma), math.cos(gamma)
    normal = m * (v * a_g + g * cos_g)
    tangential = m * (a_v + g * sin_g)
    b0, b1 = p[P_B0], p[P_B1]
    a0, a1, a2 = p[P_A0], p[P_A1], p[P_A2]
    alpha = (normal / q_s - b0) / b1
    drag = q_s * p[P_DRAG] * (a0 + (a1 + a2 * alpha) * alpha)
    force = tangential + drag
    drive_mw = force * v * (1.0 + w) / (n_sys * W_PER_MW)
    demand = max(drive_mw, 0.0) if p[P_FLOORED] != 0.0 else drive_mw
    motor = p[P_MOTOR]
    gt_lo, gt_up = p[P_GT_LO], p[P_GT_UP]
    p_gt = demand - motor
    shortfall = max(p_gt - gt_up, 0.0)
    deficit = shortfall
    p_gt = min(max(p_gt, gt_lo), gt_up)
    c0, c1, c2 = p[P_F0], p[P_F1], p[P_F2]
    x = p_gt
    if c2 > 0.0:
        x = max(x, -c1 / (2.0 * c2))
    phi = max(c0 + (c1 + c2 * x) * x, p[P_PHI_LO])
    phi *= 1.0 + p[P_FUEL_ERR]
    if deficit > 0.0:
        force -= deficit * n_sys * W_PER_MW / v
    lift = q_s * (b0 + b1 * alpha)
    out[0] = (force - drag) / m - g * sin_g
    out[1] = (lift - m * g * cos_g) / (m * v)
    out[2] = v * sin_g
    out[3] = -n_sys * phi
    out[4] = drive_mw
    out[5] = p_gt
    out[6] = motor
    out[7] = 0.0
    out[8] = shortfall
    out[9] = alpha


@kernel()
def integrate(x0, refs, disturbance, dt, p, err):  # type: ignore[no-untyped-def]
    """RK4 over len(disturbance) sub-steps of dt from x0 = (v, gamma, h, m); refs: the guidance
    at the 2 n + 1 half sub-steps (v, vdot, gamma, gammadot per row); err: (|v - v_ref| max,
    |gamma - gamma_ref| max, time outside the alpha range) so far, updated in place. Returns the
    state (4), the integrals (5) and the last alpha."""
    x = x0.copy()
    acc = np.zeros(5)
    k1 = np.empty(10)
    k2 = np.empty(10)
    k3 = np.empty(10)
    k4 = np.empty(10)
    xa = np.empty(4)
    alpha = math.nan
    for j in range(disturbance.shape[0]):
        w = disturbance[j]
        r0, r1, r2 = 2 * j, 2 * j + 1, 2 * j + 2
        _rhs(x[0], x[1], x[3], refs[r0, 0], refs[r0, 1], refs[r0, 2], refs[r0, 3], w, p, k1)
        for i in range(4):
            xa[i] = x[i] + 0.5 * dt * k1[i]
        _rhs(xa[0], xa[1], xa[3], refs[r1, 0], refs[r1, 1], refs[r1, 2], refs[r1, 3], w, p, k2)
        for i in range(4):
            xa[i] = x[i] + 0.5 * dt * k2[i]
        _rhs(xa[0], xa[1], xa[3], refs[r1, 0], refs[r1, 1], refs[r1, 2], refs[r1, 3], w, p, k3)
        for i in range(4):
            xa[i] = x[i] + dt * k3[i]
        _rhs(xa[0], xa[1], xa[3], refs[r2, 0], refs[r2, 1], refs[r2, 2], refs[r2, 3], w, p, k4)
        for i in range(4):
            x[i] = x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        for i in range(5):
            acc[i] += dt / 6.0 * (k1[4 + i] + 2.0 * k2[4 + i] + 2.0 * k3[4 + i] + k4[4 + i])
        alpha = k4[9]
        if not p[P_ALPHA_LO] <= k1[9] <= p[P_ALPHA_UP]:
            err[2] += dt
        err[0] = max(err[0], abs(x[0] - refs[r2, 0]))
        err[1] = max(err[1], abs(x[1] - refs[r2, 2]))
    return x, acc, alpha


@kernel()
def ou_path(w, a, kick, normals, out):  # type: ignore[no-untyped-def]
    """PowerDisturbance.draw's recursion: out[j] = w_j, w_{j+1} = a w_j + kick normals[j];
    returns the value after the last."""
    for j in range(normals.shape[0]):
        out[j] = w
        w = a * w + kick * normals[j]
    return w
