"""Point-mass aircraft: drive power as a quadratic in mass (eq. 26) and the angle of attack."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .atmosphere import isa_density_kg_m3, troposphere_density_kg_m3
from .params import AircraftParams, ModelOptions
from .profile import SampledProfile


@dataclass(frozen=True)
class DrivePowerCoefficients:
    """P_drv,i = eta2_i*m^2 + eta1_i*m + eta0_i per system in MW, m in kg (whole aircraft)."""

    eta2_mw_per_kg2: np.ndarray
    eta1_mw_per_kg: np.ndarray
    eta0_mw: np.ndarray

    def power_mw(self, mass_kg: np.ndarray | float) -> np.ndarray:
        m = np.asarray(mass_kg, dtype=float)
        return (self.eta2_mw_per_kg2 * m + self.eta1_mw_per_kg) * m + self.eta0_mw

    def derivative_mw_per_kg(self, mass_kg: np.ndarray | float) -> np.ndarray:
        return 2.0 * self.eta2_mw_per_kg2 * np.asarray(mass_kg, dtype=float) + self.eta1_mw_per_kg

    def __getitem__(self, index: slice) -> DrivePowerCoefficients:
        return DrivePowerCoefficients(
            self.eta2_mw_per_kg2[index], self.eta1_mw_per_kg[index], self.eta0_mw[index])


def air_density_kg_m3(profile: SampledProfile, options: ModelOptions) -> np.ndarray:
    """Density at each step: one reference value (the authors') or the faithful ISA."""
    if options.atmosphere == "isa":
        return isa_density_kg_m3(profile.altitude_m)
    rho = float(troposphere_density_kg_m3(options.reference_altitude_m))
    return np.full_like(profile.altitude_m, rho)


def kinetic_rate_m2_s3(profile: SampledProfile, options: ModelOptions) -> np.ndarray:
    """Specific kinetic power: the paper's 1/2*Delta(v^2) or the code's v*Delta(v)."""
    if options.kinetic_term == "v_delta_v":
        return profile.airspeed_m_s * profile.airspeed_rate_m_s2
    return 0.5 * profile.airspeed_sq_rate_m2_s3


def drive_power_coefficients(aircraft: AircraftParams, options: ModelOptions,
                             profile: SampledProfile) -> DrivePowerCoefficients:
    """Eq. (26): eliminate alpha between the lift balance (T sin(alpha) neglected) and (12).

    The paper's total-power expression is divided by n and by 1e6 (per system, MW).
    """
    v = profile.airspeed_m_s
    gamma = profile.flight_path_angle_rad
    rho = air_density_kg_m3(profile, options)
    s = aircraft.wing_area_m2
    a0, a1, a2 = aircraft.drag_a0, aircraft.drag_a1_per_deg, aircraft.drag_a2_per_deg2
    b0, b1 = aircraft.lift_b0, aircraft.lift_b1_per_deg
    q = v * profile.flight_path_angle_rate_rad_s + aircraft.gravity_m_s2 * np.cos(gamma)
    eta2 = 2.0 * a2 * q**2 / (b1**2 * rho * s * v)
    eta1 = (kinetic_rate_m2_s3(profile, options)
            + aircraft.gravity_m_s2 * np.sin(gamma) * v
            - 2.0 * a2 * b0 * q * v / b1**2
            + a1 / b1 * q * v)
    eta0 = 0.5 * rho * s * v**3 * (a2 * b0**2 / b1**2 - a1 * b0 / b1 + a0)
    scale = 1.0 / (aircraft.n_systems * 1e6)
    return DrivePowerCoefficients(eta2 * scale, eta1 * scale, eta0 * scale)


def angle_of_attack_deg(aircraft: AircraftParams, options: ModelOptions,
                        profile: SampledProfile, mass_kg: np.ndarray | float) -> np.ndarray:
    """Angle of attack from the lift balance (thrust's vertical component neglected)."""
    v = profile.airspeed_m_s
    rho = air_density_kg_m3(profile, options)
    q = v * profile.flight_path_angle_rate_rad_s + aircraft.gravity_m_s2 * np.cos(
        profile.flight_path_angle_rad)
    c_l = 2.0 * np.asarray(mass_kg, dtype=float) * q / (rho * aircraft.wing_area_m2 * v**2)
    return (c_l - aircraft.lift_b0) / aircraft.lift_b1_per_deg
