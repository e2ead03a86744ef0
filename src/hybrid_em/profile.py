"""Guidance profile (v, gamma, h) from waypoints, sampled every delta (Fig. 4).

A plan's accepted amendments (FlightPlan.changes, made by hybrid_em.amendments) are applied to
the interpolants in order, by splicing pieces of the cubics: the curve before a change is kept
as it was (PCHIP's end slopes depend on the neighbouring waypoints, so new waypoints would
redraw the flight already flown), the rest moved in time or rescaled:

- hold (D s at t): the curve up to t, D s constant at its value at t, then the rest D s later;
- cut (D s at t, in level flight): the curve up to t, then from t + D on, D s earlier;
- cruise_altitude / cruise_airspeed (at t, level there): up to t, a cubic from the level value
  to the new one with zero slopes at both ends over |change| / rate seconds, constant to the
  end of the level segment, then the rest rescaled to start from the new value and end at the
  same final one (the descent from the new cruise altitude, the deceleration from the new
  airspeed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .params import FlightPlan, HorizonGrid, PlanChange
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
    """Shape-preserving interpolation of the flight plan's waypoints, with its amendments."""

    def __init__(self, plan: FlightPlan) -> None:
        self.plan = plan
        ts, vs = zip(*plan.speed_waypoints, strict=True)
        th, hs = zip(*plan.altitude_waypoints, strict=True)
        speed = Pchip(np.array(ts), np.array(vs))
        altitude = Pchip(np.array(th), np.array(hs))
        if plan.changes:
            v, h = _pieces(speed), _pieces(altitude)
            duration = plan.filed_duration_s
            for i, change in enumerate(plan.changes):
                try:
                    v, h = _apply_change(v, h, change, duration)
                except ValueError as exc:
                    raise ValueError(f"flight_plan.changes[{i}] ({change.kind} at "
                                     f"{change.start_s:g} s): {exc}") from None
                duration += change.length_change_s
            speed, altitude = _curve(v), _curve(h)
        self.airspeed_curve = speed
        """v(t) through the waypoints, unclipped (the guidance of the point-mass plant also
        takes its derivatives)."""
        self.altitude_curve = altitude
        """h(t) through the waypoints, unclipped."""

    def level_segment(self, which: str, t_s: float) -> tuple[float, float, float] | None:
        """(start s, end s, value) of the level segment of ``which`` ('airspeed' or
        'altitude') around ``t_s``, or None where it changes at ``t_s``."""
        curve = self.airspeed_curve if which == "airspeed" else self.altitude_curve
        return _level_run(_pieces(curve), t_s)

    @property
    def duration_s(self) -> float:
        return self.plan.duration_s

    @property
    def plan_id(self) -> str:
        return self.plan.plan_id

    @property
    def revision(self) -> int:
        """The flight plan's revision (0 as filed, one more per accepted amendment)."""
        return self.plan.revision

    @property
    def changes(self) -> tuple[PlanChange, ...]:
        return self.plan.changes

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


# ------------------------------------------------------------------ amended curves

Piece = tuple[float, float, np.ndarray]
"""(start s, end s, power-basis coefficients c0..c3 in s - start)."""
_TIME_TOL_S = 1e-9


def _pieces(curve: Pchip) -> list[Piece]:
    x, c = curve.x, curve.coefficients
    return [(float(x[k]), float(x[k + 1]), c[:, k]) for k in range(len(x) - 1)]


def _curve(pieces: list[Piece]) -> Pchip:
    x = np.array([p[0] for p in pieces] + [pieces[-1][1]])
    return Pchip.from_pieces(x, np.column_stack([p[2] for p in pieces]))


def _shifted_origin(c: np.ndarray, a: float) -> np.ndarray:
    """The cubic c (in s) written in u = s - a."""
    c0, c1, c2, c3 = c
    return np.array([c0, c1 + 3.0 * c0 * a, c2 + (2.0 * c1 + 3.0 * c0 * a) * a,
                     ((c0 * a + c1) * a + c2) * a + c3])


def _head(pieces: list[Piece], t: float) -> list[Piece]:
    out = []
    for a, b, c in pieces:
        if b <= t + _TIME_TOL_S:
            out.append((a, b, c))
        else:
            if a < t - _TIME_TOL_S:
                out.append((a, t, c))
            break
    return out


def _tail(pieces: list[Piece], t: float) -> list[Piece]:
    out = []
    for a, b, c in pieces:
        if b <= t + _TIME_TOL_S:
            continue
        out.append((t, b, _shifted_origin(c, t - a)) if a < t - _TIME_TOL_S else (a, b, c))
    return out


def _moved(pieces: list[Piece], d: float) -> list[Piece]:
    return [(a + d, b + d, c) for a, b, c in pieces]


def _constant(a: float, b: float, value: float) -> Piece:
    return (a, b, np.array([0.0, 0.0, 0.0, value]))


def _ramp(a: float, b: float, y0: float, y1: float) -> Piece:
    """From y0 to y1 over [a, b], zero slopes at both ends."""
    tau, dy = b - a, y1 - y0
    return (a, b, np.array([-2.0 * dy / tau**3, 3.0 * dy / tau**2, 0.0, y0]))


def _rescaled(pieces: list[Piece], pivot: float, ratio: float) -> list[Piece]:
    """y -> pivot + ratio * (y - pivot) on every piece."""
    return [(a, b, np.array([ratio * c[0], ratio * c[1], ratio * c[2],
                             pivot + ratio * (c[3] - pivot)])) for a, b, c in pieces]


def _is_constant(c: np.ndarray) -> bool:
    return bool(c[0] == 0.0 and c[1] == 0.0 and c[2] == 0.0)


def _same_level(piece: Piece, value: float) -> bool:
    return _is_constant(piece[2]) and abs(float(piece[2][3]) - value) <= 1e-9 * max(
        1.0, abs(value))


def _level_run(pieces: list[Piece], t: float) -> tuple[float, float, float] | None:
    for i, (a, b, c) in enumerate(pieces):
        if a - _TIME_TOL_S <= t < b - _TIME_TOL_S or (i == len(pieces) - 1 and t < b):
            if not _is_constant(c):
                return None
            value = float(c[3])
            lo = hi = i
            while lo > 0 and _same_level(pieces[lo - 1], value):
                lo -= 1
            while hi < len(pieces) - 1 and _same_level(pieces[hi + 1], value):
                hi += 1
            return pieces[lo][0], pieces[hi][1], value
    return None


def _value(pieces: list[Piece], t: float) -> float:
    run = _level_run(pieces, t)
    return run[2] if run is not None else float(_curve(pieces)(t))


def _apply_change(v: list[Piece], h: list[Piece], change: PlanChange,
                  duration_s: float) -> tuple[list[Piece], list[Piece]]:
    """The airspeed and altitude pieces with ``change`` applied (ValueError: it cannot be)."""
    t, d = change.start_s, change.value
    if not 0.0 <= t < duration_s:
        raise ValueError(f"start_s={t:g}: must be within the flight [0, {duration_s:g}) s")
    if change.kind == "hold":
        return tuple(_head(p, t) + [_constant(t, t + d, _value(p, t))] + _moved(_tail(p, t), d)
                     for p in (v, h))  # type: ignore[return-value]
    if change.kind == "cut":
        for p, what in ((v, "airspeed"), (h, "altitude")):
            run = _level_run(p, t)
            if run is None:
                raise ValueError(f"the {what} is not level at {t:g} s (a cut is of cruise)")
            if t + d > run[1] + 1e-6:
                raise ValueError(f"value={d:g} s: longer than the level {what} left "
                                 f"({run[1] - t:g} s)")
        return tuple(_head(p, t) + _moved(_tail(p, t + d), -d)
                     for p in (v, h))  # type: ignore[return-value]
    p = h if change.kind == "cruise_altitude" else v
    what = "altitude" if change.kind == "cruise_altitude" else "airspeed"
    run = _level_run(p, t)
    if run is None:
        raise ValueError(f"the {what} is not level at {t:g} s")
    _, end, level = run
    reach = t + abs(d - level) / change.rate
    if d == level:
        raise ValueError(f"value={d:g}: already the level {what}")
    if reach > end + 1e-6:
        raise ValueError(f"the change takes {reach - t:.0f} s, beyond the end of the level "
                         f"{what} at {end:g} s")
    reach = min(reach, end)
    rest = _tail(p, end)
    pieces = _head(p, t) + [_ramp(t, reach, level, d)]
    if end > reach + 1e-6:
        pieces.append(_constant(reach, end, d))
    if rest:
        final = float(_curve(p)(duration_s))
        if final == level:
            raise ValueError(f"the {what} ends at its level value ({level:g}): nothing to "
                             "rescale after the level segment")
        pieces += _rescaled(rest, final, (d - final) / (level - final))
    return (v, pieces) if what == "altitude" else (pieces, h)
