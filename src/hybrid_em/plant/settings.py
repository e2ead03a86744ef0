"""How a plant flies a mission: its physics, model mismatch and sensor noise."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from ..params import ConfigError

Physics = Literal["prediction_model", "point_mass"]
PHYSICS = ("prediction_model", "point_mass")
ATMOSPHERES = ("cruise_reference", "isa")


@dataclass(frozen=True)
class PlantSettings:
    """How the plant flies a mission: its physics, model mismatch and sensor noise.

    The defaults are the prediction model without noise (a perfect-model plant). The mismatch
    options (``atmosphere``, ``thrust_term``, ``drag_error``, ``fuel_map_error``) exist only for
    the point-mass physics; setting one with ``physics='prediction_model'`` is an error.
    """

    physics: Physics = "prediction_model"
    """'prediction_model': the MPC's own discrete model; 'point_mass': Section II-A integrated."""
    integration_step_s: float = 1.0
    """Fixed sub-step of the point-mass integration (s); each sample interval is split into
    ceil(delta / integration_step_s) equal sub-steps."""
    atmosphere: str | None = None
    """Air density of the point-mass plant: None for the scenario's own model, or an override,
    'cruise_reference' (one density, the authors') or 'isa' (rho(h), the faithful atmosphere)."""
    thrust_term: bool = False
    """Include the thrust's normal component T sin(alpha) in the lift balance (the prediction
    model neglects it, Section IV-B)."""
    drag_error: float = 0.0
    """Fractional bias on the drag coefficient: the plant flies C_D * (1 + drag_error)."""
    fuel_map_error: float = 0.0
    """Fractional bias on the fuel flow: the plant burns phi * (1 + fuel_map_error)."""
    mass_noise_std_kg: float = 0.0
    """Standard deviation of the Gaussian noise on the measured mass (and fuel mass), kg."""
    energy_noise_std_mj: float = 0.0
    """Standard deviation of the Gaussian noise on the measured battery energy, MJ per system."""
    fuel_rate_noise_std_kg_s: float = 0.0
    """Standard deviation of the Gaussian noise on the reported fuel flow (kg/s per system)."""
    drive_power_noise_std_mw: float = 0.0
    """Standard deviation of the Gaussian noise on the reported shaft powers (drive and gas
    turbine, MW per system)."""
    battery_power_noise_std_mw: float = 0.0
    """Standard deviation of the Gaussian noise on the reported battery power (MW per system)."""
    power_disturbance_std: float = 0.0
    """Stationary standard deviation of the power-demand disturbance (point mass): the drive
    power the aircraft needs is P_drv (1 + w(t)), w a seeded Ornstein-Uhlenbeck process
    (0.03 in the disturbed-flights study; 0: none)."""
    power_disturbance_time_s: float = 120.0
    """Correlation time of the power-demand disturbance (s)."""
    seed: int = 0
    """Seed of the sensor noise (numpy default_rng); reset() restarts the sequence. The noise,
    of either physics, is :class:`hybrid_em.plant.noise.MeasuredPlant` (make_plant adds it)."""
    compiled: bool = False
    """Point mass: integrate each step with the compiled kernel
    (:mod:`hybrid_em.plant.point_mass_kernel`; parallel, one air density, no normal thrust
    term: elsewhere the NumPy-free Python loop); the same numbers, several times faster."""
    speed_gain_per_s: float = 0.1
    """Inner loop: proportional correction of the airspeed error (1/s)."""
    path_angle_gain_per_s: float = 0.2
    """Inner loop: proportional correction of the flight-path-angle error (1/s)."""

    def __post_init__(self) -> None:
        def bad(key: str, value: object, rule: str) -> None:
            raise ConfigError(f"plant.{key}={value!r}: {rule}")

        def finite(key: str, value: object) -> float:
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                bad(key, value, "must be a finite number")
            return float(value)  # type: ignore[arg-type]

        if self.physics not in PHYSICS:
            bad("physics", self.physics, f"must be one of {list(PHYSICS)}")
        if finite("integration_step_s", self.integration_step_s) <= 0.0:
            bad("integration_step_s", self.integration_step_s, "must be > 0")
        if self.atmosphere is not None and self.atmosphere not in ATMOSPHERES:
            bad("atmosphere", self.atmosphere, f"must be None or one of {list(ATMOSPHERES)}")
        if not isinstance(self.thrust_term, bool):
            bad("thrust_term", self.thrust_term, "must be true or false")
        if not isinstance(self.compiled, bool):
            bad("compiled", self.compiled, "must be true or false")
        for key in ("drag_error", "fuel_map_error"):
            if not -1.0 < finite(key, getattr(self, key)) < 1.0:
                bad(key, getattr(self, key), "must lie in (-1, 1) (a fractional bias)")
        for key in ("mass_noise_std_kg", "energy_noise_std_mj", "fuel_rate_noise_std_kg_s",
                    "drive_power_noise_std_mw", "battery_power_noise_std_mw",
                    "power_disturbance_std"):
            if finite(key, getattr(self, key)) < 0.0:
                bad(key, getattr(self, key), "must be >= 0")
        if finite("power_disturbance_time_s", self.power_disturbance_time_s) <= 0.0:
            bad("power_disturbance_time_s", self.power_disturbance_time_s, "must be > 0")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            bad("seed", self.seed, "must be an integer >= 0")
        for key in ("speed_gain_per_s", "path_angle_gain_per_s"):
            gain = finite(key, getattr(self, key))
            if gain <= 0.0:
                bad(key, gain, "must be > 0")
            if gain * self.integration_step_s > 1.0:
                bad(key, gain, f"times integration_step_s ({self.integration_step_s} s) must "
                    "not exceed 1 (the inner loop would be under-resolved)")
        if self.physics == "prediction_model":
            defaults = {"atmosphere": None, "thrust_term": False, "drag_error": 0.0,
                        "fuel_map_error": 0.0, "power_disturbance_std": 0.0}
            for key, default in defaults.items():
                if getattr(self, key) != default:
                    bad(key, getattr(self, key),
                        "model mismatch needs physics='point_mass' (the prediction model is the "
                        "MPC's own model)")

    @property
    def noisy(self) -> bool:
        """Whether any sensor is noisy (then make_plant wraps the physics in MeasuredPlant)."""
        return any(getattr(self, key) > 0.0 for key in SENSOR_NOISE_FIELDS)


SENSOR_NOISE_FIELDS = ("mass_noise_std_kg", "energy_noise_std_mj", "fuel_rate_noise_std_kg_s",
                       "drive_power_noise_std_mw", "battery_power_noise_std_mw")
"""The PlantSettings fields of the sensor noise, in SensorNoise's order."""
