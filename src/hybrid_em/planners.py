"""The planners an MPC step can use (``MpcSettings.solver``), in a module of their own so that
a process can name them (a ROS parameter's choices) without importing the planners' code."""

from __future__ import annotations

PLANNERS = ("admm", "oracle", "constant_mass")
"""'admm' (Section V), 'oracle' (the CVXPY reference), 'constant_mass' (ADMM, the mass frozen
over the horizon)."""
