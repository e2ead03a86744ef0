"""State estimation and online model adaptation for the MPC (ROS-free).

:class:`StateEstimator` is a Kalman filter on the battery energy and the aircraft mass that fuses
the model's prediction (the reported battery power and fuel flow of the step just flown) with
the measured energy and mass, and two scalar filters on the model's factors: the drag factor
(observed against predicted drive power) and the fuel-map factor (observed fuel flow against the
nominal map at the observed gas-turbine power). :class:`ModelBasis` turns factors into the
programs the MPC plans with.
"""

from .kalman import Estimate, EstimatorSettings, Reported, StateEstimator
from .model import ModelBasis

__all__ = ["Estimate", "EstimatorSettings", "ModelBasis", "Reported", "StateEstimator"]
