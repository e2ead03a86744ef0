"""Typed, frozen parameter sets and their YAML loading with validation.

Every parameter set is a tree of frozen dataclasses. Loading from a mapping rejects unknown keys
and wrong types, and each class checks its own rules in ``__post_init__``; every error names the
key (as a dotted path), the offending value and the rule it breaks.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import itertools
import math
import os
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, TypeVar

import yaml

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration value that breaks a rule; the message names key, value and rule."""


def _fail(key: str, value: Any, rule: str) -> None:
    raise ConfigError(f"{key}={value!r}: {rule}")


def _finite(key: str, value: float) -> None:
    if not math.isfinite(value):
        _fail(key, value, "must be a finite number")


def _positive(key: str, value: float) -> None:
    _finite(key, value)
    if value <= 0.0:
        _fail(key, value, "must be > 0")


AERO_COEFFICIENT_LIMIT = 100.0
"""Lift and drag coefficients (per degree and per degree squared too) are O(0.001-1); beyond
this magnitude they are no aircraft's, and the drive-power fit's squares would overflow."""


def _coefficient(key: str, value: float, positive: bool = False) -> None:
    (_positive if positive else _finite)(key, value)
    if abs(value) > AERO_COEFFICIENT_LIMIT:
        _fail(key, value, f"must be within +-{AERO_COEFFICIENT_LIMIT:g}")


def _nonnegative(key: str, value: float) -> None:
    _finite(key, value)
    if value < 0.0:
        _fail(key, value, "must be >= 0")


def _ordered_pair(key: str, pair: tuple[float, float]) -> None:
    for v in pair:
        _finite(key, v)
    if pair[0] > pair[1]:
        _fail(key, list(pair), "lower bound must not exceed upper bound")


@dataclass(frozen=True)
class AircraftParams:
    """Point-mass aircraft (Table I). Aerodynamic slopes are per degree of angle of attack."""

    initial_mass_kg: float = 42000.0
    """Take-off mass of the whole aircraft (MTOW)."""
    gravity_m_s2: float = 9.81
    wing_area_m2: float = 77.3
    lift_b0: float = 0.43
    """C_L = b0 + b1*alpha."""
    lift_b1_per_deg: float = 0.11
    drag_a0: float = 0.029
    """C_D = a0 + a1*alpha + a2*alpha^2."""
    drag_a1_per_deg: float = 0.004
    drag_a2_per_deg2: float = 5.3e-4
    alpha_range_deg: tuple[float, float] = (-3.9, 10.0)
    n_systems: int = 4
    """Identical propulsion systems sharing the aircraft's mass."""
    fuel_mass_kg: float = 4000.0
    """Fuel on board at take-off, whole aircraft."""

    def __post_init__(self) -> None:
        _positive("aircraft.initial_mass_kg", self.initial_mass_kg)
        _positive("aircraft.gravity_m_s2", self.gravity_m_s2)
        _positive("aircraft.wing_area_m2", self.wing_area_m2)
        _coefficient("aircraft.lift_b0", self.lift_b0)
        _coefficient("aircraft.lift_b1_per_deg", self.lift_b1_per_deg, positive=True)
        _coefficient("aircraft.drag_a0", self.drag_a0)
        _coefficient("aircraft.drag_a1_per_deg", self.drag_a1_per_deg)
        _coefficient("aircraft.drag_a2_per_deg2", self.drag_a2_per_deg2, positive=True)
        _ordered_pair("aircraft.alpha_range_deg", self.alpha_range_deg)
        if self.n_systems < 1:
            _fail("aircraft.n_systems", self.n_systems, "must be >= 1")
        _positive("aircraft.fuel_mass_kg", self.fuel_mass_kg)
        if self.fuel_mass_kg >= self.initial_mass_kg:
            _fail("aircraft.fuel_mass_kg", self.fuel_mass_kg, "must be below initial_mass_kg")


@dataclass(frozen=True)
class BatteryParams:
    """Battery per propulsion system: equivalent circuit (U, R) and usable energy window."""

    mass_kg: float = 2000.0
    energy_density_mj_per_kg: float = 0.875
    soc_bounds: tuple[float, float] = (0.2, 0.85)
    """[E_low, E_up] as fractions of the capacity."""
    initial_soc: float = 0.85
    open_circuit_voltage_v: float = 1500.0
    resistance_ohm: float = 0.035

    def __post_init__(self) -> None:
        _positive("battery.mass_kg", self.mass_kg)
        _positive("battery.energy_density_mj_per_kg", self.energy_density_mj_per_kg)
        _ordered_pair("battery.soc_bounds", self.soc_bounds)
        if not 0.0 <= self.soc_bounds[0] <= self.soc_bounds[1] <= 1.0:
            _fail("battery.soc_bounds", list(self.soc_bounds), "must satisfy 0 <= low <= up <= 1")
        if not self.soc_bounds[0] <= self.initial_soc <= self.soc_bounds[1]:
            _fail("battery.initial_soc", self.initial_soc, "must lie within soc_bounds")
        _positive("battery.open_circuit_voltage_v", self.open_circuit_voltage_v)
        _positive("battery.resistance_ohm", self.resistance_ohm)

    @property
    def capacity_mj(self) -> float:
        return self.mass_kg * self.energy_density_mj_per_kg

    @property
    def energy_bounds_mj(self) -> tuple[float, float]:
        return (self.soc_bounds[0] * self.capacity_mj, self.soc_bounds[1] * self.capacity_mj)

    @property
    def initial_energy_mj(self) -> float:
        return self.initial_soc * self.capacity_mj


@dataclass(frozen=True)
class PowertrainParams:
    """Loss maps and power limits per propulsion system (MW, kg/s)."""

    fuel_beta0_kg_s: float = 0.0327
    """Fuel map phi = beta0 + beta1*P_gt + beta2*P_gt^2."""
    fuel_beta1_kg_mj: float = 0.0821
    fuel_beta2_kg_s_mw2: float = 0.0
    generator_nu0_mw: float = 0.08
    """Generator map (series) P_gt = nu0 + nu1*P_gen + nu2*P_gen^2."""
    generator_nu1: float = 1.0
    generator_nu2_per_mw: float = 0.0
    motor_kappa0_mw: float = 0.0
    """Motor map P_c = kappa0 + kappa1*P + kappa2*P^2 (constant along the flight here)."""
    motor_kappa1: float = 1.0
    motor_kappa2_per_mw: float = 0.0
    gas_turbine_power_bounds_mw: tuple[float, float] = (0.0, 5.0)
    motor_power_bounds_mw: tuple[float, float] = (0.0, 5.0)

    def __post_init__(self) -> None:
        _finite("powertrain.fuel_beta0_kg_s", self.fuel_beta0_kg_s)
        _positive("powertrain.fuel_beta1_kg_mj", self.fuel_beta1_kg_mj)
        _nonnegative("powertrain.fuel_beta2_kg_s_mw2", self.fuel_beta2_kg_s_mw2)
        _finite("powertrain.generator_nu0_mw", self.generator_nu0_mw)
        _positive("powertrain.generator_nu1", self.generator_nu1)
        _nonnegative("powertrain.generator_nu2_per_mw", self.generator_nu2_per_mw)
        _finite("powertrain.motor_kappa0_mw", self.motor_kappa0_mw)
        _positive("powertrain.motor_kappa1", self.motor_kappa1)
        _nonnegative("powertrain.motor_kappa2_per_mw", self.motor_kappa2_per_mw)
        _ordered_pair("powertrain.gas_turbine_power_bounds_mw", self.gas_turbine_power_bounds_mw)
        _ordered_pair("powertrain.motor_power_bounds_mw", self.motor_power_bounds_mw)


KineticTerm = Literal["half_delta_v2", "v_delta_v"]
AtmosphereModel = Literal["cruise_reference", "isa"]
HorizonGrid = Literal["paper", "code"]
BatteryUpperBound = Literal["propulsor", "drive_power_prior", "motor_rating"]
SeriesGeneratorFloor = Literal["monotonicity", "zero_generator_power"]


@dataclass(frozen=True)
class ModelOptions:
    """Modelling choices where the paper and the authors' code differ, or the paper is silent."""

    kinetic_term: KineticTerm = "half_delta_v2"
    """Kinetic drive-power term: the paper's 1/2*Delta(v^2) or the code's v*Delta(v)."""
    atmosphere: AtmosphereModel = "cruise_reference"
    """'cruise_reference': one density at reference_altitude_m (the authors'); 'isa': rho(h)."""
    reference_altitude_m: float = 12750.0
    horizon_grid: HorizonGrid = "paper"
    """'paper': N = ceil(T/delta) - k steps; 'code': the authors' T/delta + 1 points."""
    windmilling: bool = False
    windmilling_efficiency: float = 0.5
    battery_upper_bound: BatteryUpperBound = "propulsor"
    """'propulsor': the motor may not exceed what the propulsor can use over each step at a
    mass reachable by then, minus the gas turbine's minimum (hybrid_em.program);
    'drive_power_prior': the drive power at the current mass held over the horizon, minus the
    gas turbine's minimum; 'motor_rating': the paper's bounds, from the motor's rating alone."""
    series_generator_floor: SeriesGeneratorFloor = "monotonicity"
    """Series lower bound on the generator: 'monotonicity' is the paper's -nu1/(2 nu2), which
    vanishes when nu2 = 0; 'zero_generator_power' forbids the generator from motoring."""

    def __post_init__(self) -> None:
        _check_choice("options.kinetic_term", self.kinetic_term, KineticTerm)
        _check_choice("options.atmosphere", self.atmosphere, AtmosphereModel)
        _check_choice("options.horizon_grid", self.horizon_grid, HorizonGrid)
        _check_choice("options.battery_upper_bound", self.battery_upper_bound, BatteryUpperBound)
        _check_choice(
            "options.series_generator_floor", self.series_generator_floor, SeriesGeneratorFloor
        )
        _nonnegative("options.reference_altitude_m", self.reference_altitude_m)
        if not 0.0 <= self.windmilling_efficiency <= 1.0:
            _fail("options.windmilling_efficiency", self.windmilling_efficiency,
                  "must be in [0, 1]")


PlanChangeKind = Literal["hold", "cruise_altitude", "cruise_airspeed", "cut"]


@dataclass(frozen=True)
class PlanChange:
    """One accepted amendment of a flight plan, as its profile applies it (see
    hybrid_em.amendments, which checks and makes them, and hybrid_em.profile)."""

    kind: PlanChangeKind
    start_s: float
    """The mission time the change starts at (s, on the plan it amends)."""
    value: float
    """hold and cut: the duration (s); cruise_altitude: m; cruise_airspeed: m/s."""
    rate: float = 0.0
    """A level change's mean vertical rate (m/s) or acceleration (m/s^2); 0 otherwise."""

    def __post_init__(self) -> None:
        _check_choice("flight_plan.changes.kind", self.kind, PlanChangeKind)
        _finite("flight_plan.changes.start_s", self.start_s)
        if self.start_s < 0:
            _fail("flight_plan.changes.start_s", self.start_s, "must be >= 0")
        _positive("flight_plan.changes.value", self.value)
        if self.kind in ("cruise_altitude", "cruise_airspeed"):
            _positive("flight_plan.changes.rate", self.rate)
        elif self.rate != 0.0:
            _fail("flight_plan.changes.rate", self.rate, f"must be 0 for a {self.kind}")

    @property
    def length_change_s(self) -> float:
        """How much longer the flight is for it (s)."""
        return {"hold": self.value, "cut": -self.value}.get(self.kind, 0.0)


@dataclass(frozen=True)
class FlightPlan:
    """Guidance waypoints (Fig. 4), interpolated by PCHIP, and the amendments accepted since
    the plan was filed (applied to the interpolants in order, hybrid_em.profile)."""

    duration_s: float = 3600.0
    """The flight time T, the amendments' holds and cuts included."""
    speed_waypoints: tuple[tuple[float, float], ...] = (
        (0.0, 131.9263), (500.0, 190.0), (2000.0, 190.0), (3600.0, 131.9263))
    """(time s, true airspeed m/s) of the plan as filed."""
    altitude_waypoints: tuple[tuple[float, float], ...] = (
        (0.0, 0.0), (1000.0, 12750.0), (2000.0, 12750.0), (3600.0, 0.0))
    """(time s, altitude m) of the plan as filed."""
    plan_id: str = "reference"
    """Which flight plan this is (amendments keep it)."""
    changes: tuple[PlanChange, ...] = ()
    """The accepted amendments, in the order they were applied."""

    @property
    def revision(self) -> int:
        """The plan's revision: 0 as filed, one more for each accepted amendment."""
        return len(self.changes)

    @property
    def filed_duration_s(self) -> float:
        """The flight time of the plan as filed (the waypoints' span)."""
        return self.duration_s - sum(c.length_change_s for c in self.changes)

    def __post_init__(self) -> None:
        if not self.plan_id or not self.plan_id.isprintable():
            _fail("flight_plan.plan_id", self.plan_id, "must be a non-empty printable string")
        _positive("flight_plan.duration_s", self.duration_s)
        filed = self.filed_duration_s
        if not filed > 0:
            _fail("flight_plan.duration_s", self.duration_s,
                  f"must exceed the cuts less the holds of its changes (filed: {filed:g} s)")
        for key, pts in (("flight_plan.speed_waypoints", self.speed_waypoints),
                         ("flight_plan.altitude_waypoints", self.altitude_waypoints)):
            if len(pts) < 2:
                _fail(key, pts, "needs at least two (time, value) points")
            times = [p[0] for p in pts]
            for t, v in pts:
                _finite(key, t)
                _finite(key, v)
            if any(b <= a for a, b in itertools.pairwise(times)):
                _fail(key, times, "times must be strictly increasing")
            if times[0] > 0.0 or times[-1] < filed:
                _fail(key, [times[0], times[-1]], "must cover [0, duration_s] as filed")
        if any(v <= 0.0 for _, v in self.speed_waypoints):
            _fail("flight_plan.speed_waypoints", self.speed_waypoints, "airspeeds must be > 0")


@dataclass(frozen=True)
class Scenario:
    """Everything that defines a mission: aircraft, powertrain, options, flight plan, delta."""

    name: str = "paper"
    architecture: Literal["parallel", "series"] = "parallel"
    sample_interval_s: float = 60.0
    aircraft: AircraftParams = field(default_factory=AircraftParams)
    battery: BatteryParams = field(default_factory=BatteryParams)
    powertrain: PowertrainParams = field(default_factory=PowertrainParams)
    options: ModelOptions = field(default_factory=ModelOptions)
    flight_plan: FlightPlan = field(default_factory=FlightPlan)

    def __post_init__(self) -> None:
        _check_choice("architecture", self.architecture, Literal["parallel", "series"])
        _positive("sample_interval_s", self.sample_interval_s)
        if self.sample_interval_s > self.flight_plan.duration_s:
            _fail("sample_interval_s", self.sample_interval_s, "must not exceed the flight time")

    def replace(self, **changes: Any) -> Scenario:
        return dataclasses.replace(self, **changes)


def _check_choice(key: str, value: Any, literal: Any) -> None:
    choices = typing.get_args(literal)
    if value not in choices:
        _fail(key, value, f"must be one of {list(choices)}")


# ---------------------------------------------------------------------------- loading from data


def from_mapping(cls: type[T], data: Mapping[str, Any], path: str = "") -> T:
    """Build dataclass ``cls`` from a mapping: unknown keys and wrong types are errors."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path or '<root>'}={data!r}: must be a mapping")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(
            f"{_join(path, unknown[0])}: unknown key (allowed: {', '.join(sorted(names))})")
    kwargs = {k: _coerce(hints[k], v, _join(path, k)) for k, v in data.items()}
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:  # pragma: no cover - defensive
        raise ConfigError(f"{path or '<root>'}: {exc}") from exc


def _join(path: str, key: str) -> str:
    if not str(key).isidentifier():  # quoted: a key may hold anything, newlines included
        return f"{path or '<root>'}[{str(key)!r}]"
    return f"{path}.{key}" if path else key


def _coerce(hint: Any, value: Any, key: str) -> Any:
    origin = typing.get_origin(hint)
    if dataclasses.is_dataclass(hint):
        return from_mapping(hint, value, key)  # type: ignore[arg-type]
    if origin is Literal:
        if value not in typing.get_args(hint):
            _fail(key, value, f"must be one of {list(typing.get_args(hint))}")
        return value
    if origin in (typing.Union, types.UnionType):
        for arm in typing.get_args(hint):
            try:
                return _coerce(arm, value, key)
            except ConfigError:
                continue
        _fail(key, value, f"must be {hint}")
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, (list, tuple)):
            _fail(key, value, "must be a list")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v, f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            _fail(key, value, f"must have {len(args)} elements")
        pairs = zip(args, value, strict=True)
        return tuple(_coerce(a, v, f"{key}[{i}]") for i, (a, v) in enumerate(pairs))
    if hint is bool:
        if not isinstance(value, bool):
            _fail(key, value, "must be true or false")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            _fail(key, value, "must be an integer")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            _fail(key, value, "must be a number")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            _fail(key, value, "must be a string")
        return value
    if hint is type(None):
        if value is not None:
            _fail(key, value, "must be null")
        return None
    raise ConfigError(f"{key}: unsupported type {hint}")  # pragma: no cover


PARAMETER_SETS = {"paper": "params_paper.yaml", "authors-code": "params_authors_code.yaml"}

CONFIG_PACKAGE_DIR = "config"
"""The core's YAML files (parameter sets, flight plan, solver settings): package data of
``hybrid_em``, listed in pyproject's [tool.setuptools.package-data]."""


def packaged_config_dir() -> Path:
    """The YAML directory shipped inside the installed ``hybrid_em`` package."""
    found = importlib.resources.files("hybrid_em") / CONFIG_PACKAGE_DIR
    if not isinstance(found, Path) or not found.is_dir():
        # A zipped install would give a Traversable without a directory on disk.
        raise ConfigError(f"hybrid_em/{CONFIG_PACKAGE_DIR}={found!r}: must be a directory "
                          "on disk (the package's data files are missing or zipped)")
    return found


def _checkout_config_dir(packaged: Path) -> Path | None:
    """The repository's config/ when this package runs from a source checkout (src/hybrid_em,
    an editable install) and that directory links to this package's own files; it also holds
    the ROS nodes' parameter files, which the flight launcher looks for beside the core's.
    None otherwise (an installed wheel)."""
    probe = PARAMETER_SETS["paper"]
    mine = (packaged / probe).resolve()
    if len(mine.parents) < 4:
        return None
    candidate = mine.parents[3] / "config"  # <root>/src/hybrid_em/config/<probe>
    try:
        linked = (candidate / probe).resolve(strict=True)
    except OSError:
        return None
    return candidate if linked == mine else None


def config_dir() -> Path:
    """The YAML directory: $HYBRID_EM_CONFIG_DIR; else, in a source checkout, the repository's
    config/ (whose core files link to the package's); else the package's own data directory."""
    env = os.environ.get("HYBRID_EM_CONFIG_DIR")
    if env:
        return Path(env)
    packaged = packaged_config_dir()
    return _checkout_config_dir(packaged) or packaged


def load_yaml(path: str | Path) -> Any:
    p = Path(path)
    try:
        with p.open("r", encoding="utf-8") as fh:
            return yaml.safe_load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{p}: file not found") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML ({exc})") from None


def load_scenario(name_or_path: str | Path, **overrides: Any) -> Scenario:
    """Load a scenario by set name ('paper', 'authors-code') or YAML path; apply overrides.

    The flight plan comes from the set's own ``flight_plan`` key, else from flight_plan.yaml.
    """
    key = str(name_or_path)
    path = config_dir() / PARAMETER_SETS[key] if key in PARAMETER_SETS else Path(key)
    data = load_yaml(path)
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: must hold a mapping of parameters")
    data = dict(data)
    if "flight_plan" not in data:
        data["flight_plan"] = load_flight_plan_data(config_dir() / "flight_plan.yaml")
    data.update(overrides)
    return from_mapping(Scenario, data)


def load_flight_plan_data(path: str | Path) -> Mapping[str, Any]:
    data = load_yaml(path)
    if isinstance(data, Mapping) and "flight_plan" in data:
        data = data["flight_plan"]
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: must hold a flight_plan mapping")
    return data


def load_flight_plan(path: str | Path) -> FlightPlan:
    return from_mapping(FlightPlan, load_flight_plan_data(path), "flight_plan")
