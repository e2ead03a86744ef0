"""International Standard Atmosphere: air density at altitude."""

from __future__ import annotations

import numpy as np

P0_PA = 101325.0
T0_K = 288.15
LAPSE_K_PER_M = 0.0065
GAS_CONSTANT_J_PER_MOL_K = 8.31446
MOLAR_MASS_KG_PER_MOL = 0.0289652
G0_M_S2 = 9.80665
TROPOPAUSE_M = 11000.0
STRATOSPHERE_TOP_M = 20000.0


def troposphere_density_kg_m3(altitude_m: float | np.ndarray) -> np.ndarray:
    """Tropospheric ISA formula, applied at any altitude (the authors' reference evaluation).

    Above 11 km this formula is no longer the ISA; the authors nevertheless evaluate it once at
    the 12750 m cruise altitude (about 0.2893 kg/m^3), which is what the reference set reproduces.
    """
    h = np.asarray(altitude_m, dtype=float)
    exponent = G0_M_S2 * MOLAR_MASS_KG_PER_MOL / (GAS_CONSTANT_J_PER_MOL_K * LAPSE_K_PER_M) - 1.0
    base = P0_PA * MOLAR_MASS_KG_PER_MOL / (GAS_CONSTANT_J_PER_MOL_K * T0_K)
    return base * (1.0 - LAPSE_K_PER_M * h / T0_K) ** exponent


def isa_temperature_k(altitude_m: float | np.ndarray) -> np.ndarray:
    """ISA temperature: linear lapse in the troposphere, isothermal lower stratosphere."""
    h = np.clip(np.asarray(altitude_m, dtype=float), None, STRATOSPHERE_TOP_M)
    return np.where(h <= TROPOPAUSE_M, T0_K - LAPSE_K_PER_M * h,
                    T0_K - LAPSE_K_PER_M * TROPOPAUSE_M)


def isa_density_kg_m3(altitude_m: float | np.ndarray) -> np.ndarray:
    """Faithful ISA density: troposphere to 11 km, isothermal lower stratosphere to 20 km."""
    h = np.clip(np.asarray(altitude_m, dtype=float), None, STRATOSPHERE_TOP_M)
    r_specific = GAS_CONSTANT_J_PER_MOL_K / MOLAR_MASS_KG_PER_MOL
    t_trop = T0_K - LAPSE_K_PER_M * TROPOPAUSE_M
    p_trop = P0_PA * (t_trop / T0_K) ** (G0_M_S2 / (r_specific * LAPSE_K_PER_M))
    t = isa_temperature_k(h)
    p_low = P0_PA * (t / T0_K) ** (G0_M_S2 / (r_specific * LAPSE_K_PER_M))
    p_high = p_trop * np.exp(-G0_M_S2 * (h - TROPOPAUSE_M) / (r_specific * t_trop))
    p = np.where(h <= TROPOPAUSE_M, p_low, p_high)
    return p / (r_specific * t)
