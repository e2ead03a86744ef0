"""f_phi and the drive power, defined once: the scalar form the compiled code calls (numba
compiles these plain functions where it needs them: :mod:`hybrid_em.program_kernel`) and,
next to each, its vectorised twin for the NumPy path (:class:`hybrid_em.program.HorizonProgram`),
the same floating-point operations element by element.

This module imports no numba, so that a process that needs only the NumPy path (the plant)
never loads it.

f_phi(m, P_b) is the fuel rate that balances the drive power at mass m with battery power P_b:
parallel f(P_drv(m) - h^-1(g^-1(P_b))), series f(h_gen(h(P_drv(m)) - g^-1(P_b))), with the
motor, generator and fuel maps extended monotonically left of their vertices.
"""

from __future__ import annotations

import math

import numpy as np

from . import battery
from .powertrain import QuadraticMap


def drive_power(eta2: float, eta1: float, eta0: float, floor: bool,
                m: float) -> tuple[float, float, float]:
    """P_drv(m) = (eta2 m + eta1) m + eta0 per system and its first two derivatives in m;
    with ``floor``, all three 0 where it is negative (no free energy from descent). Selects,
    not branches, so that loops over the horizon vectorise."""
    d = (eta2 * m + eta1) * m + eta0
    off = floor & (d < 0.0)
    return (0.0 if off else d, 0.0 if off else 2.0 * eta2 * m + eta1,
            0.0 if off else 2.0 * eta2)


def drive_power_array(eta2: np.ndarray, eta1: np.ndarray, eta0: np.ndarray,
                      floor: np.ndarray, m: np.ndarray | float
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`drive_power` over the horizon."""
    m = np.asarray(m, dtype=float)
    d = (eta2 * m + eta1) * m + eta0
    d1 = 2.0 * eta2 * m + eta1
    d2 = 2.0 * eta2 * np.ones_like(d)
    off = floor & (d < 0.0)
    if np.any(off):
        d = np.where(off, 0.0, d)
        d1 = np.where(off, 0.0, d1)
        d2 = np.where(off, 0.0, d2)
    return d, d1, d2


def fuel_rate_terms(series: bool, d: float, d1: float, d2: float, pb: float, a_bat: float,
                    k0: float, k1: float, k2: float, nu0: float, nu1: float, nu2: float,
                    b0: float, b1: float, b2: float) -> tuple[float, float, float, float, float]:
    """(f, f_m, f_mm, f_p, f_pp) of f_phi at one step, from the drive power and its
    derivatives (:func:`drive_power`), P_b, the battery's a = R/U^2 (MW^-1), the motor map
    (k), the generator map (nu, series) and the fuel map (b). Each map's monotone extension
    is written out (the compiled code cannot call a helper that is not compiled itself)."""
    c = pb - a_bat * pb * pb
    c1 = 1.0 - 2.0 * a_bat * pb
    c2 = -2.0 * a_bat
    if not series:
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
        if b2 > 0.0 and y < -b1 / (2.0 * b2):
            y = -b1 / (2.0 * b2)
        g0 = b0 + (b1 + b2 * y) * y
        g1 = b1 + 2.0 * b2 * y
        g2 = 2.0 * b2
    else:
        x = d
        if k2 > 0.0 and x < -k1 / (2.0 * k2):
            x = -k1 / (2.0 * k2)
        e0 = k0 + (k1 + k2 * x) * x
        e1 = k1 + 2.0 * k2 * x
        e2 = 2.0 * k2
        y = e0 - c
        ym = e1 * d1
        ymm = e2 * d1 * d1 + e1 * d2
        yp = -c1
        ypp = -c2
        if nu2 > 0.0 and y < -nu1 / (2.0 * nu2):
            y = -nu1 / (2.0 * nu2)
        h0 = nu0 + (nu1 + nu2 * y) * y
        h1 = nu1 + 2.0 * nu2 * y
        h2 = 2.0 * nu2
        z = h0
        if b2 > 0.0 and z < -b1 / (2.0 * b2):
            z = -b1 / (2.0 * b2)
        f0 = b0 + (b1 + b2 * z) * z
        f1 = b1 + 2.0 * b2 * z
        f2 = 2.0 * b2
        g0 = f0
        g1 = f1 * h1
        g2 = f2 * h1 * h1 + f1 * h2
    return g0, g1 * ym, g2 * ym * ym + g1 * ymm, g1 * yp, g2 * yp * yp + g1 * ypp


def fuel_rate_terms_array(series: bool, d: np.ndarray, d1: np.ndarray, d2: np.ndarray,
                          pb: np.ndarray, voltage_v: float, resistance_ohm: float,
                          motor: QuadraticMap, generator: QuadraticMap, fuel: QuadraticMap
                          ) -> tuple[np.ndarray, ...]:
    """:func:`fuel_rate_terms` over the horizon, the maps as QuadraticMaps."""
    c, c1, c2 = battery.output_power_derivatives(pb, voltage_v, resistance_ohm)
    if not series:
        u, u1, u2 = motor.inverse_derivatives(c)
        y, y_m, y_mm = d - u, d1, d2
        y_p, y_pp = -u1 * c1, -(u2 * c1 * c1 + u1 * c2)
        g0, g1, g2 = fuel.monotone(y)
    else:
        e, e1, e2 = motor.monotone(d)
        y, y_m, y_mm = e - c, e1 * d1, e2 * d1 * d1 + e1 * d2
        y_p, y_pp = -c1, -c2
        h0, h1, h2 = generator.monotone(y)
        f0, f1, f2 = fuel.monotone(h0)
        g0, g1, g2 = f0, f1 * h1, f2 * h1 * h1 + f1 * h2
    return (g0, g1 * y_m, g2 * y_m * y_m + g1 * y_mm, g1 * y_p, g2 * y_p * y_p + g1 * y_pp)
