"""Amendments to a flight plan in flight: a level hold, a new cruise altitude or airspeed, a cut
of cruise (a shortcut), each turning the plan into its next revision.

The plan is time-based (waypoints at mission times, interpolated by PCHIP); an accepted
amendment is recorded in the plan (``FlightPlan.changes``, its revision their count) and
applied to the interpolants (:mod:`.profile`). Every amendment starts at its ``at_s``, a
mission time, and leaves the plan before it as it was:

- :class:`Hold`: level flight at the altitude and airspeed of ``at_s`` for ``hold_s``; the rest
  of the plan follows ``hold_s`` later (the flight is that much longer).
- :class:`CruiseAltitude`: from ``at_s`` (in level flight) a climb or descent at a mean
  vertical rate to the new altitude, held until the level flight ends; the rest (the descent)
  rescaled to start from it. The plan's times are kept.
- :class:`CruiseAirspeed`: from ``at_s`` (at a constant airspeed) an acceleration or
  deceleration at a mean rate to the new airspeed, held until the constant-airspeed segment
  ends, the rest rescaled to start from it. The plan's times are kept (on a time-based plan
  the distance flown changes).
- :class:`Cut`: ``cut_s`` of cruise (altitude and airspeed both level) removed from ``at_s``;
  the rest of the plan follows ``cut_s`` earlier.

:func:`parse_amendments` reads them from a YAML list (``- {at_s: 1800, hold_s: 600}``, ...),
errors naming the item, the field and the rule. :func:`apply` returns the plan's next
revision, or raises :class:`AmendmentRefused` with the reason (in the past, malformed: no valid
plan, unflyable: a plan the aircraft cannot fly from the current state); a refused amendment
changes nothing. Each amendment also maps the times of the new plan onto the old one
(:meth:`Hold.old_time_s`, ...): where the flight is the same, a planner carries its plan over.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np

from .params import ConfigError, FlightPlan, PlanChange, Scenario, load_yaml
from .profile import FlightProfile

#: Mean vertical rate of a cruise-altitude change (m/s) unless the amendment gives one.
VERTICAL_RATE_M_S = 10.0
#: Mean acceleration of a cruise-airspeed change (m/s^2) unless the amendment gives one.
AIRSPEED_RATE_M_S2 = 0.25
#: Times closer than this are the same knot of the plan (s).
TIME_TOL_S = 1e-6

RefusalKind = Literal["past", "malformed", "unflyable"]


class AmendmentRefused(ValueError):
    """An amendment that is not applied: ``kind`` says which rule it broke, the message why."""

    def __init__(self, kind: RefusalKind, reason: str) -> None:
        super().__init__(reason)
        self.kind: RefusalKind = kind
        self.reason = reason


def _check(key: str, value: float, rule: str, ok: bool) -> None:
    if not ok:
        raise ValueError(f"{key}={value!r}: {rule}")


def _finite_nonnegative(key: str, value: float) -> None:
    _check(key, value, "must be a finite number >= 0",
           isinstance(value, (int, float)) and math.isfinite(value) and value >= 0)


def _finite_positive(key: str, value: float) -> None:
    _check(key, value, "must be a finite number > 0",
           isinstance(value, (int, float)) and math.isfinite(value) and value > 0)


@dataclass(frozen=True)
class Hold:
    """Level flight at the altitude and airspeed of ``at_s`` for ``hold_s``."""

    at_s: float
    hold_s: float
    KEY: ClassVar[str] = "hold_s"

    def __post_init__(self) -> None:
        _finite_nonnegative("at_s", self.at_s)
        _finite_positive("hold_s", self.hold_s)

    def describe(self) -> str:
        return f"hold {self.hold_s:g} s at {self.at_s:g} s"

    def old_time_s(self, t_s: float) -> float | None:
        """The time of the plan before the hold at which the flight was where it is at
        ``t_s`` (None: in the hold)."""
        if t_s < self.at_s - TIME_TOL_S:
            return t_s
        if t_s >= self.at_s + self.hold_s - TIME_TOL_S:
            return t_s - self.hold_s
        return None


@dataclass(frozen=True)
class CruiseAltitude:
    """From ``at_s`` to ``cruise_altitude_m`` at the mean ``vertical_rate_m_s``, held to the
    end of the level flight."""

    at_s: float
    cruise_altitude_m: float
    vertical_rate_m_s: float = VERTICAL_RATE_M_S
    KEY: ClassVar[str] = "cruise_altitude_m"

    def __post_init__(self) -> None:
        _finite_nonnegative("at_s", self.at_s)
        _finite_positive("cruise_altitude_m", self.cruise_altitude_m)
        _finite_positive("vertical_rate_m_s", self.vertical_rate_m_s)

    def describe(self) -> str:
        return f"cruise altitude {self.cruise_altitude_m:g} m at {self.at_s:g} s"

    def old_time_s(self, t_s: float) -> float | None:
        return t_s


@dataclass(frozen=True)
class CruiseAirspeed:
    """From ``at_s`` to ``cruise_airspeed_m_s`` at the mean ``acceleration_m_s2``, held to the
    end of the constant-airspeed segment."""

    at_s: float
    cruise_airspeed_m_s: float
    acceleration_m_s2: float = AIRSPEED_RATE_M_S2
    KEY: ClassVar[str] = "cruise_airspeed_m_s"

    def __post_init__(self) -> None:
        _finite_nonnegative("at_s", self.at_s)
        _finite_positive("cruise_airspeed_m_s", self.cruise_airspeed_m_s)
        _finite_positive("acceleration_m_s2", self.acceleration_m_s2)

    def describe(self) -> str:
        return f"cruise airspeed {self.cruise_airspeed_m_s:g} m/s at {self.at_s:g} s"

    def old_time_s(self, t_s: float) -> float | None:
        return t_s


@dataclass(frozen=True)
class Cut:
    """``cut_s`` of cruise removed from ``at_s`` (a shortcut)."""

    at_s: float
    cut_s: float
    KEY: ClassVar[str] = "cut_s"

    def __post_init__(self) -> None:
        _finite_nonnegative("at_s", self.at_s)
        _finite_positive("cut_s", self.cut_s)

    def describe(self) -> str:
        return f"cut {self.cut_s:g} s of cruise at {self.at_s:g} s"

    def old_time_s(self, t_s: float) -> float | None:
        return t_s if t_s < self.at_s - TIME_TOL_S else t_s + self.cut_s


Amendment = Hold | CruiseAltitude | CruiseAirspeed | Cut
KINDS: tuple[type[Amendment], ...] = (Hold, CruiseAltitude, CruiseAirspeed, Cut)
_OPTIONAL = {CruiseAltitude: ("vertical_rate_m_s",), CruiseAirspeed: ("acceleration_m_s2",),
             Hold: (), Cut: ()}


# ------------------------------------------------------------------------------ parsing


def parse_amendment(item: Any, where: str = "amendment") -> Amendment:
    """One amendment from a mapping: ``at_s`` and exactly one of hold_s, cruise_altitude_m,
    cruise_airspeed_m_s, cut_s (with the optional vertical_rate_m_s / acceleration_m_s2 of
    its kind); ConfigError naming ``where``, the field and the rule."""
    if not isinstance(item, Mapping):
        raise ConfigError(f"{where}={item!r}: must be a mapping such as {{at_s: 1800, "
                          "hold_s: 600}")
    keys = [cls.KEY for cls in KINDS]
    given = [k for k in keys if k in item]
    if len(given) != 1:
        raise ConfigError(f"{where}: must hold exactly one of {keys} (has {given or 'none'})")
    cls = KINDS[keys.index(given[0])]
    allowed = {"at_s", cls.KEY, *_OPTIONAL[cls]}
    for key in item:
        if key not in allowed:
            raise ConfigError(f"{where}.{key}: unknown field for {cls.__name__} (fields: "
                              f"{sorted(allowed)})")
    if "at_s" not in item:
        raise ConfigError(f"{where}.at_s: missing (the mission time it starts at, s)")
    values: dict[str, float] = {}
    for key, value in item.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}.{key}={value!r}: must be a number")
        values[str(key)] = float(value)
    try:
        return cls(**values)
    except ValueError as exc:
        raise ConfigError(f"{where}.{exc}") from None


def parse_amendments(data: Any, source: str = "amendments") -> tuple[Amendment, ...]:
    """A YAML list of amendments (see :func:`parse_amendment`), in their order."""
    if not isinstance(data, Sequence) or isinstance(data, (str, bytes)):
        raise ConfigError(f"{source}: must be a list of amendments such as "
                          "[{at_s: 1800, hold_s: 600}]")
    return tuple(parse_amendment(item, f"{source}[{i}]") for i, item in enumerate(data))


def load_amendments(path: str | Path) -> tuple[Amendment, ...]:
    """The amendments of a YAML file (a list, or a mapping with an ``amendments`` list)."""
    data = load_yaml(path)
    if isinstance(data, Mapping) and "amendments" in data:
        data = data["amendments"]
    return parse_amendments(data, str(path))


# ------------------------------------------------------------------------------ applying


def apply(plan: FlightPlan, amendment: Amendment, now_s: float,
          scenario: Scenario | None = None, mass_kg: float | None = None,
          energy_mj: float | None = None) -> FlightPlan:
    """The next revision of ``plan`` with ``amendment``, or AmendmentRefused.

    ``now_s``: the mission time the amendment arrives (it may not start earlier). With a
    ``scenario`` (the aircraft, powertrain and battery), the rest of the flight from the first
    step boundary at or after ``now_s`` is checked to be flyable from the measured
    ``mass_kg``/``energy_mj`` (default: the take-off state): drive power within what the gas
    turbine and motor deliver, the angle of attack within the aircraft's range over the flight
    the amendment sets (a hold; a ramp and its new level) at some mass between the measured
    and the dry one, and the battery's energy bounds reachable.
    """
    if not math.isfinite(now_s):
        raise AmendmentRefused("malformed", f"now_s={now_s!r}: must be finite")
    if amendment.at_s < now_s - TIME_TOL_S:
        raise AmendmentRefused("past", f"at_s={amendment.at_s:g}: in the past (the flight is "
                               f"at {now_s:g} s)")
    if amendment.at_s >= plan.duration_s - TIME_TOL_S:
        raise AmendmentRefused("malformed", f"at_s={amendment.at_s:g}: at or after the end of "
                               f"the flight ({plan.duration_s:g} s)")
    if not isinstance(amendment, KINDS):
        raise AmendmentRefused("malformed", f"amendment={amendment!r}: not an amendment")
    _check_shape(FlightProfile(plan), amendment)
    change = _change(amendment)
    try:
        new = dataclasses.replace(plan, duration_s=plan.duration_s + change.length_change_s,
                                  changes=(*plan.changes, change))
        FlightProfile(new)
    except ValueError as exc:
        raise AmendmentRefused("malformed", f"the amended plan is not valid: {exc}") from None
    if scenario is not None:
        _check_flyable(scenario, new, amendment, now_s, mass_kg, energy_mj)
    return new


def _change(amendment: Amendment) -> PlanChange:
    if isinstance(amendment, Hold):
        return PlanChange("hold", amendment.at_s, amendment.hold_s)
    if isinstance(amendment, Cut):
        return PlanChange("cut", amendment.at_s, amendment.cut_s)
    if isinstance(amendment, CruiseAltitude):
        return PlanChange("cruise_altitude", amendment.at_s, amendment.cruise_altitude_m,
                          amendment.vertical_rate_m_s)
    return PlanChange("cruise_airspeed", amendment.at_s, amendment.cruise_airspeed_m_s,
                      amendment.acceleration_m_s2)


def amendment_of(change: PlanChange) -> Amendment:
    """The amendment a plan's change was made from (its time map, for a node that receives
    the amended plan rather than the amendment)."""
    if change.kind == "hold":
        return Hold(change.start_s, change.value)
    if change.kind == "cut":
        return Cut(change.start_s, change.value)
    if change.kind == "cruise_altitude":
        return CruiseAltitude(change.start_s, change.value, change.rate)
    return CruiseAirspeed(change.start_s, change.value, change.rate)


def _check_shape(profile: FlightProfile, a: Amendment) -> None:
    """AmendmentRefused where the plan at ``a.at_s`` does not allow ``a``."""
    if isinstance(a, Cut):
        runs = [profile.level_segment(w, a.at_s) for w in ("airspeed", "altitude")]
        if runs[0] is None or runs[1] is None:
            raise AmendmentRefused("malformed", f"at_s={a.at_s:g}: not in cruise (altitude and "
                                   "airspeed level); a cut shortens the cruise")
        end_s = min(runs[0][1], runs[1][1])
        left_s = end_s - a.at_s
        if a.cut_s > left_s + TIME_TOL_S:
            raise AmendmentRefused("unflyable", f"cut_s={a.cut_s:g}: longer than the cruise "
                                   f"left after at_s={a.at_s:g} ({left_s:g} s, to {end_s:g} s)")
    elif isinstance(a, (CruiseAltitude, CruiseAirspeed)):
        what = "altitude" if isinstance(a, CruiseAltitude) else "airspeed"
        target = a.cruise_altitude_m if isinstance(a, CruiseAltitude) else \
            a.cruise_airspeed_m_s
        rate, rate_key, unit = (a.vertical_rate_m_s, "vertical_rate_m_s", "m") \
            if isinstance(a, CruiseAltitude) else (a.acceleration_m_s2, "acceleration_m_s2", "m/s")
        run = profile.level_segment(what, a.at_s)
        if run is None:
            raise AmendmentRefused("malformed", f"at_s={a.at_s:g}: the {what} changes there "
                                   f"(a cruise {what} change starts where it is level)")
        _, end_s, value = run
        if target == value:
            raise AmendmentRefused("malformed", f"{a.KEY}={target:g}: already the cruise "
                                   f"{what} at {a.at_s:g} s")
        took_s = abs(target - value) / rate
        if a.at_s + took_s > end_s + TIME_TOL_S:
            raise AmendmentRefused(
                "unflyable", f"{a.KEY}={target:g}: the change from {value:g} {unit} at "
                f"{rate_key}={rate:g} takes {took_s:.0f} s, beyond the end of the level "
                f"{what} at {end_s:g} s")


def _check_flyable(scenario: Scenario, new: FlightPlan, amendment: Amendment,
                   now_s: float, mass_kg: float | None, energy_mj: float | None) -> None:
    """AmendmentRefused('unflyable') when the rest of the flight on ``new`` cannot be flown."""
    from .mission import Mission
    from .program import ProgramError

    try:
        amended = scenario.replace(flight_plan=new)
    except ValueError as exc:
        raise AmendmentRefused("malformed", f"the amended plan is not valid: {exc}") from None
    mission = Mission(amended)
    delta = amended.sample_interval_s
    k = max(0, math.ceil(now_s / delta - 1e-9))
    if k >= mission.n_steps:
        raise AmendmentRefused("past", f"at_s={amendment.at_s:g}: the amended flight ends "
                               f"before the next step boundary ({k * delta:g} s)")
    m = amended.aircraft.initial_mass_kg if mass_kg is None else float(mass_kg)
    e = amended.battery.initial_energy_mj if energy_mj is None else float(energy_mj)
    try:
        program = mission.program_at(k, m, e)
    except ProgramError as exc:
        raise AmendmentRefused("unflyable", f"{amendment.describe()}: the aircraft cannot fly "
                               f"it: {exc} (from step {k})") from None
    # The level flight the amendment sets must keep the angle of attack in the aircraft's
    # range at some mass it can still have (it grows with the mass: from the measured one down
    # to the dry mass). Elsewhere the plan's own guidance is judged by the drive power alone
    # (the reference approach itself leaves the range at the take-off mass).
    span = _set_level_span(FlightProfile(new), amendment)
    dry = min(amended.aircraft.initial_mass_kg - amended.aircraft.fuel_mass_kg, m)
    lo, up = amended.aircraft.alpha_range_deg
    t = mission.profile.time_s[k:]
    inside = (t >= span[0] - TIME_TOL_S) & (t < span[1] - TIME_TOL_S)
    least = mission.angle_of_attack_deg(np.full(mission.n_steps, dry))[k:]
    most = mission.angle_of_attack_deg(np.full(mission.n_steps, m))[k:]
    for bad, alpha, where in ((inside & (least > up), least, "even at the dry mass, above"),
                              (inside & (most < lo), most, "below")):
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            raise AmendmentRefused("unflyable", f"{amendment.describe()}: angle of attack "
                                   f"{alpha[i]:.2f} deg at step {k + i} ({(k + i) * delta:g} "
                                   f"s) {where} the aircraft's range [{lo:g}, {up:g}] deg")
    b = program.bounds
    e_lo, e_up = program.energy_bounds_mj
    least = e - delta * np.cumsum(b.battery_power_up_mw)
    most = e - delta * np.cumsum(b.battery_power_low_mw)
    tol = 1e-6
    if np.any(most < e_lo - tol) or np.any(least > e_up + tol):
        low = bool(np.any(most < e_lo - tol))
        i = int(np.flatnonzero(most < e_lo - tol)[0] if low
                else np.flatnonzero(least > e_up + tol)[0])
        side = "below E_low" if low else "above E_up"
        raise AmendmentRefused("unflyable", f"{amendment.describe()}: the battery energy falls "
                               f"{side} at step {k + i} whatever the battery does")


def _set_level_span(profile: FlightProfile, amendment: Amendment) -> tuple[float, float]:
    """The mission times of the flight the amendment sets (a new level, the ramp to it
    included): empty for a cut."""
    if isinstance(amendment, Hold):
        return amendment.at_s, amendment.at_s + amendment.hold_s
    if isinstance(amendment, Cut):
        return amendment.at_s, amendment.at_s
    if isinstance(amendment, CruiseAltitude):
        what, target, rate = "altitude", amendment.cruise_altitude_m, amendment.vertical_rate_m_s
        start = float(profile.altitude_m(amendment.at_s))
    else:
        what, target, rate = ("airspeed", amendment.cruise_airspeed_m_s,
                              amendment.acceleration_m_s2)
        start = float(profile.airspeed_m_s(amendment.at_s))
    reach = amendment.at_s + abs(target - start) / rate
    run = profile.level_segment(what, reach)
    return amendment.at_s, run[1] if run is not None else reach


__all__ = ["AIRSPEED_RATE_M_S2", "KINDS", "VERTICAL_RATE_M_S", "Amendment", "AmendmentRefused",
           "CruiseAirspeed", "CruiseAltitude", "Cut", "Hold", "amendment_of", "apply",
           "load_amendments", "parse_amendment", "parse_amendments"]
