"""Guidance profile (v, gamma, h) from waypoints, sampled every delta (Fig. 4)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .params import FlightPlan, HorizonGrid
from .pchip import Pchip


@dataclass(frozen=True)
class SampledProfile:
    """The profile at the decision steps t_i = t_start + i*delta; arrays have n_steps entries."""

    sample_interval_s: float
    n_steps: int
    time_s: np.ndarray
    airspeed_m_s: np.ndarray
    altitude_m: np.ndarray
    climb_rate_m_s: np.ndarray
    flight_path_angle_rad: np.ndarray
    airspeed_rate_m_s2: np.ndarray
    flight_path_angle_rate_rad_s: np.ndarray
    airspeed_sq_rate_m2_s3: np.ndarray
    """Delta_i(v^2) = (v_{i+1}^2 - v_i^2) / delta."""


class FlightProfile:
    """Shape-preserving interpolation of the flight plan's waypoints."""

    def __init__(self, plan: FlightPlan) -> None:
        self.plan = plan
        ts, vs = zip(*plan.speed_waypoints, strict=True)
        th, hs = zip(*plan.altitude_waypoints, strict=True)
        self.airspeed_curve = Pchip(np.array(ts), np.array(vs))
        """v(t) through the waypoints, unclipped (the guidance of the point-mass plant also
        takes its derivatives)."""
        self.altitude_curve = Pchip(np.array(th), np.array(hs))
        """h(t) through the waypoints, unclipped."""

    @property
    def duration_s(self) -> float:
        return self.plan.duration_s

    def airspeed_m_s(self, t_s: np.ndarray | float) -> np.ndarray:
        return self.airspeed_curve(np.clip(t_s, 0.0, self.duration_s))

    def altitude_m(self, t_s: np.ndarray | float) -> np.ndarray:
        return self.altitude_curve(np.clip(t_s, 0.0, self.duration_s))

    def n_steps(self, sample_interval_s: float, grid: HorizonGrid = "paper") -> int:
        """Decision steps of the mission: ceil(T/delta), or T/delta + 1 on the code's grid."""
        ratio = self.duration_s / sample_interval_s
        base = math.ceil(ratio - 1e-9)
        return base + 1 if grid == "code" else base

    def sample(self, sample_interval_s: float, grid: HorizonGrid = "paper",
               start_s: float = 0.0, n_steps: int | None = None) -> SampledProfile:
        """The decision steps from ``start_s`` every delta, with forward differences.

        gamma_i = asin(hdot_i / v_i) with hdot from forward differences of the altitude. Where
        the next sample would lie beyond the mission's end (the code's grid ends at t = T), the
        last step repeats the previous difference, as in the authors' code.
        """
        delta = float(sample_interval_s)
        steps = self.n_steps(delta, grid) if n_steps is None else int(n_steps)
        t = start_s + delta * np.arange(steps + 1)
        inside = t[-1] <= self.duration_s + 1e-9
        v = self.airspeed_m_s(t)
        h = self.altitude_m(t)
        hdot = _forward_difference(h, delta, inside)
        gamma = np.arcsin(np.clip(hdot / v, -1.0, 1.0))
        gamma_rate = _forward_difference(gamma, delta, inside)
        cut = slice(0, steps)
        return SampledProfile(
            sample_interval_s=delta,
            n_steps=steps,
            time_s=t[cut],
            airspeed_m_s=v[cut],
            altitude_m=h[cut],
            climb_rate_m_s=hdot[cut],
            flight_path_angle_rad=gamma[cut],
            airspeed_rate_m_s2=_forward_difference(v, delta, inside)[cut],
            flight_path_angle_rate_rad_s=gamma_rate[cut],
            airspeed_sq_rate_m2_s3=_forward_difference(v * v, delta, inside)[cut],
        )


def _forward_difference(x: np.ndarray, delta: float, last_is_real: bool) -> np.ndarray:
    """Differences x_{i+1} - x_i over delta for all but the last sample, which repeats its
    predecessor's; when ``last_is_real`` the second-to-last difference is real, otherwise it too
    repeats (its successor lies beyond the mission)."""
    d = np.zeros_like(x)
    if len(x) < 2:
        return d
    d[:-1] = np.diff(x) / delta
    d[-1] = d[-2]
    if not last_is_real and len(x) >= 3:
        d[-2] = d[-3]
        d[-1] = d[-3]
    return d
