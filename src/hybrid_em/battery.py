"""Battery equivalent circuit (eq. 7): chemical power P_b = g(P_c) and its inverse.

Powers in MW; U in V and R in ohm, so U^2/R is in W and is converted to MW.
"""

from __future__ import annotations

import numpy as np


def _u2_over_r_mw(voltage_v: float, resistance_ohm: float) -> float:
    return voltage_v**2 / resistance_ohm * 1e-6


def max_output_power_mw(voltage_v: float, resistance_ohm: float) -> float:
    """U^2/(4R): the largest electrical power the circuit can deliver (g real-valued below)."""
    return 0.25 * _u2_over_r_mw(voltage_v, resistance_ohm)


def max_chemical_power_mw(voltage_v: float, resistance_ohm: float) -> float:
    """U^2/(2R): the chemical power at which the output power peaks."""
    return 0.5 * _u2_over_r_mw(voltage_v, resistance_ohm)


def chemical_power_mw(output_power_mw: np.ndarray | float, voltage_v: float,
                      resistance_ohm: float) -> np.ndarray:
    """g(P_c) = U^2/(2R) * (1 - sqrt(1 - 4R P_c / U^2)); convex and increasing in P_c."""
    k = _u2_over_r_mw(voltage_v, resistance_ohm)
    pc = np.asarray(output_power_mw, dtype=float)
    disc = 1.0 - 4.0 * pc / k
    if np.any(disc < -1e-12):
        raise ValueError(
            f"battery output power {float(np.max(pc)):.6g} MW exceeds U^2/4R = {k / 4:.6g} MW")
    # Rationalised form, exact and free of cancellation for small P_c.
    return 2.0 * pc / (1.0 + np.sqrt(np.maximum(disc, 0.0)))


def output_power_mw(chemical_power: np.ndarray | float, voltage_v: float,
                    resistance_ohm: float) -> np.ndarray:
    """g^{-1}(P_b) = P_b - R P_b^2 / U^2 (concave); valid for P_b <= U^2/(2R)."""
    a = 1.0 / _u2_over_r_mw(voltage_v, resistance_ohm)
    pb = np.asarray(chemical_power, dtype=float)
    return pb - a * pb * pb


def output_power_derivatives(chemical_power: np.ndarray, voltage_v: float,
                             resistance_ohm: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """g^{-1}(P_b) and its first and second derivatives."""
    a = 1.0 / _u2_over_r_mw(voltage_v, resistance_ohm)
    pb = np.asarray(chemical_power, dtype=float)
    return pb - a * pb * pb, 1.0 - 2.0 * a * pb, np.full_like(pb, -2.0 * a)
