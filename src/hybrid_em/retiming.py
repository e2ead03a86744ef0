"""Re-timing a shrinking-horizon plan onto an amended mission.

An amendment (:mod:`.amendments`) maps each time of the new plan onto the old one where the
flight is the same point of the mission; :func:`step_correspondence` turns that into steps:
a step of the new mission keeps the old step's plan when it maps onto a step of the old grid
whose guidance sample (airspeed, altitude, flight-path angle and their rates) is the same.
:func:`carry_state` moves a warm start of the ADMM onto the new steps: the columns of unchanged
steps carried over (shifted in time), those of changed steps re-initialised (primal values of
the old plan at the same mission time, multipliers zero, no certificate weights).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .mission import Mission
from .solvers.admm import AdmmState
from .solvers.admm.layout import CERT_WEIGHTS, LAM1, STATE_ROWS

#: Relative tolerance for two guidance samples to be the same.
SAMPLE_RTOL = 1e-9
_SAMPLE_FIELDS = ("airspeed_m_s", "altitude_m", "climb_rate_m_s", "flight_path_angle_rad",
                  "airspeed_rate_m_s2", "flight_path_angle_rate_rad_s", "airspeed_sq_rate_m2_s3")
_PRIMAL_ROWS = LAM1
"""Rows chi, xi, zeta, E, phi, m, P_b of an AdmmState; the multipliers follow."""


class TimeMap(Protocol):
    def old_time_s(self, t_s: float) -> float | None:
        """The time of the old plan at the same point of the flight (None: none)."""
        ...


def step_correspondence(old: Mission, new: Mission, amendment: TimeMap) -> np.ndarray:
    """For each step of ``new``, the step of ``old`` flown the same way, or -1 (changed)."""
    if old.delta != new.delta:
        raise ValueError(f"sample_interval_s={new.delta!r}: must be the old mission's "
                         f"({old.delta!r})")
    delta = new.delta
    po, pn = old.profile, new.profile
    out = np.full(pn.n_steps, -1, dtype=np.int64)
    for i, t in enumerate(pn.time_s):
        tau = amendment.old_time_s(float(t))
        if tau is None:
            continue
        j = round(tau / delta)
        if not 0 <= j < po.n_steps or abs(j * delta - tau) > 1e-6 * max(delta, 1.0):
            continue
        if all(_same(getattr(po, f)[j], getattr(pn, f)[i]) for f in _SAMPLE_FIELDS):
            out[i] = j
    return out


def _same(a: float, b: float) -> bool:
    return bool(abs(a - b) <= SAMPLE_RTOL * max(abs(a), abs(b), 1.0))


def carry_state(state: AdmmState, at_step: int, old_steps: np.ndarray) -> AdmmState:
    """A warm start solved at ``at_step`` of the old mission (its columns the old steps
    ``at_step`` on), moved onto the new mission's steps ``at_step`` on: each column from the
    old step ``old_steps[j]`` (the new step j's counterpart, -1 changed); a changed column
    takes the primal values of the old plan at the same step (clipped to the old horizon),
    multipliers zero. When any step changed, the certificate weights are dropped (they belong
    to the old program)."""
    old_n = state.data.shape[1]
    new_n = len(old_steps) - at_step
    if new_n <= 0:
        raise ValueError(f"at_step={at_step}: must be before the new mission's end "
                         f"({len(old_steps)} steps)")
    data = np.zeros((STATE_ROWS, new_n))
    changed = False
    for c in range(new_n):
        j = at_step + c
        o = int(old_steps[j]) - at_step
        if 0 <= o < old_n:
            data[:, c] = state.data[:, o]
            changed |= o != c
        else:
            data[:_PRIMAL_ROWS, c] = state.data[:_PRIMAL_ROWS, min(c, old_n - 1)]
            changed = True
    if changed or new_n != old_n:
        data[CERT_WEIGHTS, :] = np.nan
    return AdmmState(data, state.sigma.copy())


__all__ = ["TimeMap", "carry_state", "step_correspondence"]
