"""The problem-v1 and result-v1 JSON documents (docs/problem_format.md).

A problem document spells out one instance of (30) so that any solver can be run on the same
data. Reading is strict: unknown keys, duplicate keys, wrong types, non-finite numbers (Python's
json accepts NaN and Infinity, the JSON standard does not) and arrays whose length differs from
the horizon are errors, each a ``ProgramError`` whose one-line message names the key and the
rule. Physical rules (positive mass, E_low <= E_up, drive power within reach, ...) are those of
``HorizonProgram`` itself, whose messages already name the key.

Defaults of optional keys are the reference scenario's (Table I): n_systems 4, delta 60 s, the
battery, fuel map, generator map and power bounds of the paper, the identity motor map, no
windmilling. Required: format, architecture, initial_mass_kg, initial_energy_mj,
energy_bounds_mj and drive_power.

Two liberties, both backwards compatible with strict readers of the documented format:
- a motor_map coefficient may be a single number, meaning the same value at every step (written
  back as an array);
- an optional ``options`` object carries the two modelling settings of the program that the
  format does not name (battery_upper_bound, series_generator_floor); ``program_to_json`` writes
  it only when a setting differs from its default, so documents of default programs stay plain
  problem-v1.
``HorizonProgram.step_offset`` only labels steps (it takes no part in comparisons) and is not
written: a document is a self-contained instance, its first step is step 0.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .aircraft import DrivePowerCoefficients
from .powertrain import QuadraticMap
from .program import ARCHITECTURES, HorizonProgram, ProgramError
from .result import SolveResult

PROBLEM_FORMAT = "hybrid-em/problem-v1"
RESULT_FORMAT = "hybrid-em/result-v1"

_REQUIRED = ("format", "architecture", "initial_mass_kg", "initial_energy_mj",
             "energy_bounds_mj", "drive_power")
_DEFAULTS: dict[str, Any] = {
    "n_systems": 4,
    "sample_interval_s": 60.0,
    "battery": {"open_circuit_voltage_v": 1500.0, "resistance_ohm": 0.035},
    "fuel_map": {"beta0_kg_s": 0.0327, "beta1_kg_mj": 0.0821, "beta2_kg_s_mw2": 0.0},
    "gas_turbine_power_bounds_mw": [0.0, 5.0],
    "motor_power_bounds_mw": [0.0, 5.0],
    "motor_map": {"kappa0_mw": 0.0, "kappa1": 1.0, "kappa2_per_mw": 0.0},
    "generator_map": {"nu0_mw": 0.08, "nu1": 1.0, "nu2_per_mw": 0.0},
    "windmilling": {"enabled": False, "efficiency": 0.5},
    "options": {},
}
_OPTION_DEFAULTS: dict[str, Any] = {
    "battery_upper_bound": "drive_power_prior",
    "series_generator_floor": "monotonicity",
}
_DRIVE_KEYS = ("eta2_mw_per_kg2", "eta1_mw_per_kg", "eta0_mw")
_TOP_KEYS = ("format", "architecture", "n_systems", "sample_interval_s", "initial_mass_kg",
             "initial_energy_mj", "energy_bounds_mj", "battery", "fuel_map",
             "gas_turbine_power_bounds_mw", "motor_power_bounds_mw", "motor_map",
             "generator_map", "drive_power", "windmilling", "options")


def _bad(key: str, value: Any, rule: str) -> ProgramError:
    shown = repr(value)
    if len(shown) > 60:
        shown = shown[:57] + "..."
    return ProgramError(f"{key}={shown}: {rule}")


# --------------------------------------------------------------------------- typed readers


def _object(key: str, value: Any, allowed: tuple[str, ...], required: tuple[str, ...] = (),
            defaults: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """A JSON object with only ``allowed`` keys, ``required`` present, defaults filled in."""
    if not isinstance(value, Mapping):
        raise _bad(key, value, "must be a JSON object")
    unknown = sorted(set(value) - set(allowed))
    if unknown:
        name = f"{key}.{unknown[0]}" if key else unknown[0]
        raise ProgramError(f"{name}: unknown key (allowed: {', '.join(allowed)})")
    for req in required:
        if req not in value:
            name = f"{key}.{req}" if key else req
            raise ProgramError(f"{name}: missing required key")
    out = dict(defaults or {})
    out.update(value)
    return out


def _number(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _bad(key, value, "must be a number")
    v = float(value)
    if not math.isfinite(v):
        raise _bad(key, value, "must be a finite number (NaN and Infinity are not JSON)")
    return v


def _integer(key: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _bad(key, value, "must be an integer")
    return int(value)


def _boolean(key: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise _bad(key, value, "must be true or false")
    return value


def _string(key: str, value: Any, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise _bad(key, value, f"must be one of {list(choices)}")
    return value


def _array(key: str, value: Any, length: int | None) -> np.ndarray:
    if not isinstance(value, (list, tuple)):
        raise _bad(key, value, "must be an array of numbers")
    if length is not None and len(value) != length:
        raise _bad(key, f"length {len(value)}", f"must have the horizon's length {length}")
    return np.array([_number(f"{key}[{i}]", v) for i, v in enumerate(value)], dtype=float)


def _pair(key: str, value: Any) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise _bad(key, value, "must be an array [lower, upper] of two numbers")
    lo, up = (_number(f"{key}[{i}]", v) for i, v in enumerate(value))
    if lo > up:
        raise _bad(key, [lo, up], "lower bound must not exceed upper bound")
    return lo, up


def _array_or_number(key: str, value: Any, length: int) -> np.ndarray:
    if isinstance(value, (list, tuple)):
        return _array(key, value, length)
    return np.full(length, _number(key, value))


# --------------------------------------------------------------------------- problem-v1


def program_from_json(obj: Any) -> HorizonProgram:
    """Build the instance a problem-v1 object describes; malformed input raises ProgramError."""
    top = _object("", obj, _TOP_KEYS, _REQUIRED, _DEFAULTS)
    if top["format"] != PROBLEM_FORMAT:
        raise _bad("format", top["format"], f"must be {PROBLEM_FORMAT!r}")
    architecture = _string("architecture", top["architecture"], ARCHITECTURES)
    drive_obj = _object("drive_power", top["drive_power"], _DRIVE_KEYS, _DRIVE_KEYS)
    for k in _DRIVE_KEYS:
        if not isinstance(drive_obj[k], (list, tuple)) or not drive_obj[k]:
            raise _bad(f"drive_power.{k}", drive_obj[k], "must be a non-empty array of numbers")
    # The horizon is the length most drive arrays agree on, so that the odd one is named.
    lengths = [len(drive_obj[k]) for k in _DRIVE_KEYS]
    n = max(lengths[::-1], key=lengths.count)
    drive = DrivePowerCoefficients(
        *(_array(f"drive_power.{k}", drive_obj[k], n) for k in _DRIVE_KEYS))
    bat = _object("battery", top["battery"], ("open_circuit_voltage_v", "resistance_ohm"),
                  defaults=_DEFAULTS["battery"])
    fuel = _object("fuel_map", top["fuel_map"], ("beta0_kg_s", "beta1_kg_mj", "beta2_kg_s_mw2"),
                   defaults=_DEFAULTS["fuel_map"])
    motor = _object("motor_map", top["motor_map"], ("kappa0_mw", "kappa1", "kappa2_per_mw"),
                    defaults=_DEFAULTS["motor_map"])
    gen = _object("generator_map", top["generator_map"], ("nu0_mw", "nu1", "nu2_per_mw"),
                  defaults=_DEFAULTS["generator_map"])
    wind = _object("windmilling", top["windmilling"], ("enabled", "efficiency"),
                   defaults=_DEFAULTS["windmilling"])
    opts = _object("options", top["options"], tuple(_OPTION_DEFAULTS),
                   defaults=_OPTION_DEFAULTS)
    lo, up = _pair("energy_bounds_mj", top["energy_bounds_mj"])
    kwargs: dict[str, Any] = {
        "architecture": architecture,
        "n_systems": _integer("n_systems", top["n_systems"]),
        "sample_interval_s": _number("sample_interval_s", top["sample_interval_s"]),
        "initial_mass_kg": _number("initial_mass_kg", top["initial_mass_kg"]),
        "initial_energy_mj": _number("initial_energy_mj", top["initial_energy_mj"]),
        "energy_bounds_mj": (lo, up),
        "voltage_v": _number("battery.open_circuit_voltage_v", bat["open_circuit_voltage_v"]),
        "resistance_ohm": _number("battery.resistance_ohm", bat["resistance_ohm"]),
        "fuel_map": QuadraticMap(*(_number(f"fuel_map.{k}", fuel[k])
                                for k in ("beta0_kg_s", "beta1_kg_mj", "beta2_kg_s_mw2"))),
        "motor_map": QuadraticMap(*(_array_or_number(f"motor_map.{k}", motor[k], n)
                                 for k in ("kappa0_mw", "kappa1", "kappa2_per_mw"))),
        "generator_map": QuadraticMap(*(_number(f"generator_map.{k}", gen[k])
                                     for k in ("nu0_mw", "nu1", "nu2_per_mw"))),
        "gas_turbine_power_bounds_mw": _pair("gas_turbine_power_bounds_mw",
                                          top["gas_turbine_power_bounds_mw"]),
        "motor_power_bounds_mw": _pair("motor_power_bounds_mw", top["motor_power_bounds_mw"]),
        "drive": drive,
        "windmilling": _boolean("windmilling.enabled", wind["enabled"]),
        "windmilling_efficiency": _number("windmilling.efficiency", wind["efficiency"]),
        "battery_upper_bound": _string("options.battery_upper_bound", opts["battery_upper_bound"],
                                    ("drive_power_prior", "motor_rating")),
        "series_generator_floor": _string("options.series_generator_floor",
                                       opts["series_generator_floor"],
                                       ("monotonicity", "zero_generator_power")),
    }
    try:
        return HorizonProgram(**kwargs)
    except ProgramError:
        raise
    except (ValueError, TypeError, ArithmeticError) as exc:
        raise ProgramError(f"problem: {exc}") from None


def _floats(x: Any) -> list[float]:
    return [float(v) for v in np.asarray(x, dtype=float).ravel()]


def program_to_json(program: HorizonProgram) -> dict[str, Any]:
    """The problem-v1 object of an instance; ``program_from_json`` of it is the same program."""
    p = program
    n = p.horizon
    motor = {k: _floats(np.broadcast_to(np.asarray(c, dtype=float), (n,)))
             for k, c in zip(("kappa0_mw", "kappa1", "kappa2_per_mw"),
                             (p.motor_map.c0, p.motor_map.c1, p.motor_map.c2))}
    doc: dict[str, Any] = {
        "format": PROBLEM_FORMAT,
        "architecture": p.architecture,
        "n_systems": int(p.n_systems),
        "sample_interval_s": float(p.sample_interval_s),
        "initial_mass_kg": float(p.initial_mass_kg),
        "initial_energy_mj": float(p.initial_energy_mj),
        "energy_bounds_mj": _floats(p.energy_bounds_mj),
        "battery": {"open_circuit_voltage_v": float(p.voltage_v),
                    "resistance_ohm": float(p.resistance_ohm)},
        "fuel_map": {"beta0_kg_s": float(np.asarray(p.fuel_map.c0)),
                     "beta1_kg_mj": float(np.asarray(p.fuel_map.c1)),
                     "beta2_kg_s_mw2": float(np.asarray(p.fuel_map.c2))},
        "gas_turbine_power_bounds_mw": _floats(p.gas_turbine_power_bounds_mw),
        "motor_power_bounds_mw": _floats(p.motor_power_bounds_mw),
        "motor_map": motor,
        "generator_map": {"nu0_mw": float(np.asarray(p.generator_map.c0)),
                          "nu1": float(np.asarray(p.generator_map.c1)),
                          "nu2_per_mw": float(np.asarray(p.generator_map.c2))},
        "drive_power": {k: _floats(getattr(p.drive, k)) for k in _DRIVE_KEYS},
        "windmilling": {"enabled": bool(p.windmilling),
                        "efficiency": float(p.windmilling_efficiency)},
    }
    options = {k: getattr(p, k) for k, default in _OPTION_DEFAULTS.items()
               if getattr(p, k) != default}
    if options:
        doc["options"] = options
    return doc


def _reject_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ProgramError(f"{key}: duplicate key")
        out[key] = value
    return out


def parse_problem(text: str) -> HorizonProgram:
    """Parse problem-v1 text; invalid JSON and duplicate keys are ProgramErrors too."""
    try:
        obj = json.loads(text, object_pairs_hook=_reject_duplicates)
    except json.JSONDecodeError as exc:
        raise ProgramError(f"problem: not valid JSON ({exc.msg} at line {exc.lineno}, "
                           f"column {exc.colno})") from None
    return program_from_json(obj)


def load_problem(path: str | Path) -> HorizonProgram:
    """Read a problem-v1 file ('-' reads standard input)."""
    if str(path) == "-":
        import sys
        return parse_problem(sys.stdin.read())
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ProgramError(f"{p}: file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ProgramError(f"{p}: cannot be read ({exc})") from None
    return parse_problem(text)


def dumps(obj: Mapping[str, Any]) -> str:
    """Standard JSON text (NaN and Infinity refused, so every reader can parse it)."""
    return json.dumps(obj, allow_nan=False, indent=1)


# --------------------------------------------------------------------------- result-v1


def finite_or_none(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _values(x: Any) -> list[float | None]:
    return [finite_or_none(v) for v in np.asarray(x, dtype=float).ravel()]


def result_to_json(result: SolveResult) -> dict[str, Any]:
    """The result-v1 object of a solve; numbers the result lacks (NaN) are written as null.

    Series results also carry generator_power_mw and electrical_power_mw.
    """
    r = result
    doc: dict[str, Any] = {
        "format": RESULT_FORMAT,
        "solver": r.solver,
        "status": r.status.label,
        "message": r.message if r.message else r.status.label,
        "fuel_kg": finite_or_none(r.fuel_kg),
        "battery_power_mw": _values(r.battery_power_mw),
        "fuel_rate_kg_s": _values(r.fuel_rate_kg_s),
        "mass_kg": _values(r.mass_kg),
        "energy_mj": _values(r.energy_mj),
        "gas_turbine_power_mw": _values(r.gas_turbine_power_mw),
        "motor_power_mw": _values(r.motor_power_mw),
    }
    if r.architecture == "series":
        doc["generator_power_mw"] = _values(r.generator_power_mw)
        doc["electrical_power_mw"] = _values(r.electrical_power_mw)
    doc.update({
        "iterations": int(r.iterations),
        "primal_residual": finite_or_none(r.primal_residual),
        "dual_residual": finite_or_none(r.dual_residual),
        "solve_time_s": finite_or_none(r.solve_time_s),
        "backend_time_s": finite_or_none(r.backend_time_s),
        "lower_bound_kg": finite_or_none(r.lower_bound_kg),
        "duality_gap_kg": finite_or_none(r.duality_gap_kg),
    })
    return doc
