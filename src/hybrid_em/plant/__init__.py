"""The plant: the aircraft flown one sample interval at a time.

Two physics, both noise-free and both starting every step from the same held inputs
(:mod:`.inputs`): the MPC's prediction model (:class:`PredictionModelPlant`, the default, with
which a closed loop reproduces the planner's predictions) and the continuous point-mass dynamics
with an inner flight loop and optional model mismatch (:class:`PointMassPlant`). Sensor noise on
the measured mass and energy is one wrapper, :class:`MeasuredPlant`, for either. The stepping
policy of a plant flown against a controller over wall time is :mod:`.stepping`'s.

The physics cannot be broken by a setpoint: what the hardware cannot do is held back and
reported as the step's deficit, and every excursion beyond the controller's bounds is flagged
and counted in the state (:mod:`.limits`). :mod:`.consistency` holds what plant and energy
manager check to fly the same mission (the scenario's fingerprint, the flight's id).
"""

from dataclasses import replace
from typing import Any

from ..mission import Mission
from .inputs import StepInputs, step_inputs
from .noise import MeasuredPlant, SensorNoise
from .point_mass import PointMassPlant
from .prediction import PredictionModelPlant
from .settings import PHYSICS, SENSOR_NOISE_FIELDS, Physics, PlantSettings
from .state import Plant, PlantState


def make_plant(mission: Mission, settings: PlantSettings | None = None) -> Plant:
    """The plant that ``settings`` describe, reset to the start of the mission: the physics,
    seen through :class:`MeasuredPlant` when the settings ask for sensor noise."""
    settings = settings or PlantSettings()
    plant: Plant
    if settings.physics == "point_mass":
        quiet: dict[str, Any] = dict.fromkeys(SENSOR_NOISE_FIELDS, 0.0)
        plant = PointMassPlant(mission, replace(settings, **quiet))
    else:
        plant = PredictionModelPlant(mission)
    if settings.noisy:
        plant = MeasuredPlant(plant, SensorNoise(
            settings.mass_noise_std_kg, settings.energy_noise_std_mj, settings.seed,
            settings.fuel_rate_noise_std_kg_s, settings.drive_power_noise_std_mw,
            settings.battery_power_noise_std_mw))
    return plant


__all__ = ["PHYSICS", "MeasuredPlant", "Physics", "Plant", "PlantSettings", "PlantState",
           "PointMassPlant", "PredictionModelPlant", "SensorNoise", "StepInputs", "make_plant",
           "step_inputs"]
