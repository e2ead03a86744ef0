"""The plant: the aircraft flown one sample interval at a time (prediction model or point mass)."""

from .base import (
                   PHYSICS,
                   MeasuredPlant,
                   Plant,
                   PlantSettings,
                   PlantState,
                   PredictionModelPlant,
                   SensorNoise,
                   make_plant,
)

__all__ = ["PHYSICS", "MeasuredPlant", "Plant", "PlantSettings", "PlantState",
           "PredictionModelPlant", "SensorNoise", "make_plant"]
