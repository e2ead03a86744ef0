"""The problem-v1 and result-v1 JSON documents (docs/problem_format.md).

A problem document spells out one instance of (30) so that any solver can be run on the same
data. Reading is strict: unknown keys, duplicate keys, wrong types, non-finite numbers (Python's
json accepts NaN and Infinity, the JSON standard does not) and arrays whose length differs from
the horizon are errors, each a ``ProgramError`` whose one-line message names the key and the
rule. Physical rules (positive mass, E_low <= E_up, drive power within reach, ...) are those of
``HorizonProgram`` itself, whose messages already name the key.

Every physical input is required, so that every solver sees exactly the same data; optional
are only the keys whose default is physically neutral: ``windmilling`` (off), ``options`` (the
program's defaults) and, for the parallel architecture, ``generator_map`` (unused there).
Numbers must also lie within physical ranges (:data:`LIMITS`: an airliner's mass, a battery's
voltage, powers of a few hundred MW at most) so that nothing overflows downstream, and the
minimum fuel burn over the horizon must leave a positive mass. Size limits guard the reader:
:data:`MAX_HORIZON` steps and :data:`MAX_PROBLEM_BYTES` of text (both can be raised by the
caller), and nesting deeper than Python's parser allows is a ProgramError, not a crash.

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

#: Largest horizon read by default (a 10 h flight at delta = 2 s); callers may raise it.
MAX_HORIZON = 20_000
#: Largest problem text read by default (a document at MAX_HORIZON is ~5 MB).
MAX_PROBLEM_BYTES = 64 * 2**20

_REQUIRED = ("format", "architecture", "n_systems", "sample_interval_s", "initial_mass_kg",
             "initial_energy_mj", "energy_bounds_mj", "battery", "fuel_map",
             "gas_turbine_power_bounds_mw", "motor_power_bounds_mw", "motor_map", "drive_power")
_DEFAULTS: dict[str, Any] = {
    # Physically neutral defaults only: the parallel architecture has no generator.
    "generator_map": {"nu0_mw": 0.0, "nu1": 1.0, "nu2_per_mw": 0.0},
    "windmilling": {"enabled": False},
    "options": {},
}
#: Largest magnitudes of the scalar inputs: beyond any aircraft, and where arithmetic
#: downstream would overflow. Signs and lower bounds are the program's own rules.
LIMITS: dict[str, float] = {
    "n_systems": 64,
    "sample_interval_s": 86_400.0,
    "initial_mass_kg": 1e6,
    "initial_energy_mj": 1e6,
    "energy_bounds_mj": 1e6,
    "battery.open_circuit_voltage_v": 1e5,
    "battery.resistance_ohm": 1e3,
    "gas_turbine_power_bounds_mw": 1e3,
    "motor_power_bounds_mw": 1e3,
    "fuel_map": 1e3,
    "generator_map": 1e3,
    "motor_map": 1e3,
}
#: Largest drive power per system at the initial mass (MW).
MAX_DRIVE_POWER_MW = 1e3
#: Shortest sample interval (s): a supervisory step of at least a millisecond; far below it
#: the solver's scaling (which squares the step's energy per MW) underflows.
MIN_SAMPLE_INTERVAL_S = 1e-3
_OPTION_DEFAULTS: dict[str, Any] = {
    "battery_upper_bound": "propulsor",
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
        raise ProgramError(f"{_key_path(key, unknown[0])}: unknown key (allowed: "
                           f"{', '.join(allowed)})")
    for req in required:
        if req not in value:
            name = f"{key}.{req}" if key else req
            raise ProgramError(f"{name}: missing required key")
    out = dict(defaults or {})
    out.update(value)
    return out


def _key_path(parent: str, key: str) -> str:
    """``parent.key``; a key that is not a plain name is quoted (it may hold anything)."""
    if not key.isidentifier():
        return f"{parent or 'problem'}[{key!r}]"
    return f"{parent}.{key}" if parent else key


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


def _within(key: str, value: Any, limit: float) -> None:
    """Every number in ``value`` (a number or an array) of magnitude at most ``limit``."""
    values = np.atleast_1d(np.asarray(value, dtype=float))
    worst = int(np.argmax(np.abs(values)))
    if abs(values[worst]) > limit:
        raise _bad(key, float(values[worst]),
                   f"outside the physical range [-{limit:g}, {limit:g}]")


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


def program_from_json(obj: Any, max_horizon: int = MAX_HORIZON) -> HorizonProgram:
    """Build the instance a problem-v1 object describes; malformed input raises ProgramError."""
    if not isinstance(obj, Mapping):
        raise _bad("problem", obj, "must be a JSON object")
    series = obj.get("architecture") == "series"
    required = _REQUIRED + (("generator_map",) if series else ())
    top = _object("", obj, _TOP_KEYS, required, _DEFAULTS)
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
    if n > max_horizon:
        raise _bad("drive_power", f"{n} steps",
                   f"horizon exceeds the limit of {max_horizon} steps (raise it explicitly)")
    drive = DrivePowerCoefficients(
        *(_array(f"drive_power.{k}", drive_obj[k], n) for k in _DRIVE_KEYS))
    bat = _object("battery", top["battery"], ("open_circuit_voltage_v", "resistance_ohm"),
                  ("open_circuit_voltage_v", "resistance_ohm"))
    fuel_keys = ("beta0_kg_s", "beta1_kg_mj", "beta2_kg_s_mw2")
    fuel = _object("fuel_map", top["fuel_map"], fuel_keys, fuel_keys)
    motor_keys = ("kappa0_mw", "kappa1", "kappa2_per_mw")
    motor = _object("motor_map", top["motor_map"], motor_keys, motor_keys)
    gen_keys = ("nu0_mw", "nu1", "nu2_per_mw")
    gen = _object("generator_map", top["generator_map"], gen_keys, gen_keys)
    wind = _object("windmilling", top["windmilling"], ("enabled", "efficiency"), ("enabled",))
    if _boolean("windmilling.enabled", wind["enabled"]) and "efficiency" not in wind:
        raise ProgramError("windmilling.efficiency: required when windmilling is enabled")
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
        "windmilling_efficiency": _number("windmilling.efficiency",
                                          wind.get("efficiency", 0.5)),
        "battery_upper_bound": _string("options.battery_upper_bound", opts["battery_upper_bound"],
                                    ("propulsor", "drive_power_prior", "motor_rating")),
        "series_generator_floor": _string("options.series_generator_floor",
                                       opts["series_generator_floor"],
                                       ("monotonicity", "zero_generator_power")),
    }
    _check_ranges(kwargs)
    try:
        program = HorizonProgram(**kwargs)
    except ProgramError:
        raise
    except (ValueError, TypeError, ArithmeticError) as exc:
        raise ProgramError(f"problem: {exc}") from None
    _check_mass_budget(program)
    return program


def _check_ranges(kwargs: Mapping[str, Any]) -> None:
    """Scalar inputs within :data:`LIMITS`, and the drive power within reach of any aircraft."""
    maps = {"fuel_map": kwargs["fuel_map"], "generator_map": kwargs["generator_map"],
            "motor_map": kwargs["motor_map"]}
    plain = {"battery.open_circuit_voltage_v": kwargs["voltage_v"],
             "battery.resistance_ohm": kwargs["resistance_ohm"]}
    for key, limit in LIMITS.items():
        if key in maps:
            q = maps[key]
            for value in (q.c0, q.c1, q.c2):
                _within(key, value, limit)
        else:
            _within(key, plain[key] if key in plain else kwargs[key], limit)
    if 0 < kwargs["sample_interval_s"] < MIN_SAMPLE_INTERVAL_S:  # <= 0: the program says
        raise _bad("sample_interval_s", kwargs["sample_interval_s"],
                   f"below the shortest step of {MIN_SAMPLE_INTERVAL_S:g} s")
    d = kwargs["drive"]
    m = kwargs["initial_mass_kg"]
    with np.errstate(all="ignore"):
        power = (np.asarray(d.eta2_mw_per_kg2) * m + np.asarray(d.eta1_mw_per_kg)) * m \
            + np.asarray(d.eta0_mw)
    worst = int(np.argmax(np.abs(power)))
    if not abs(power[worst]) <= MAX_DRIVE_POWER_MW:
        raise _bad(f"drive_power[{worst}]", float(power[worst]),
                   f"drive power at the initial mass beyond +-{MAX_DRIVE_POWER_MW:g} MW")


def _check_mass_budget(program: HorizonProgram) -> None:
    """The smallest possible fuel burn must leave the aircraft a positive mass."""
    p = program
    burn = p.n_systems * p.sample_interval_s * float(np.sum(p.bounds.fuel_rate_low_kg_s))
    if not burn < p.initial_mass_kg:
        raise _bad("initial_mass_kg", p.initial_mass_kg,
                   f"is below the smallest fuel burn over the horizon ({burn:.6g} kg with "
                   f"n_systems={p.n_systems}): the mass would turn negative")


def _floats(x: Any) -> list[float]:
    return [float(v) for v in np.asarray(x, dtype=float).ravel()]


def program_to_json(program: HorizonProgram) -> dict[str, Any]:
    """The problem-v1 object of an instance; ``program_from_json`` of it is the same program."""
    p = program
    n = p.horizon
    motor = {k: _floats(np.broadcast_to(np.asarray(c, dtype=float), (n,)))
             for k, c in zip(("kappa0_mw", "kappa1", "kappa2_per_mw"),
                             (p.motor_map.c0, p.motor_map.c1, p.motor_map.c2), strict=True)}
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


def parse_problem(text: str, max_horizon: int = MAX_HORIZON) -> HorizonProgram:
    """Parse problem-v1 text; invalid JSON, duplicate keys and nesting too deep for the parser
    are ProgramErrors too."""
    try:
        obj = json.loads(text, object_pairs_hook=_reject_duplicates)
    except json.JSONDecodeError as exc:
        raise ProgramError(f"problem: not valid JSON ({exc.msg} at line {exc.lineno}, "
                           f"column {exc.colno})") from None
    except RecursionError:
        raise ProgramError("problem: JSON nested too deeply (a problem-v1 document has three "
                           "levels)") from None
    return program_from_json(obj, max_horizon)


def load_problem(path: str | Path, max_horizon: int = MAX_HORIZON,
                 max_bytes: int = MAX_PROBLEM_BYTES) -> HorizonProgram:
    """Read a problem-v1 file ('-' reads standard input), at most ``max_bytes`` of it."""
    name = "standard input" if str(path) == "-" else str(path)
    try:
        if str(path) == "-":
            import sys
            raw = sys.stdin.buffer.read(max_bytes + 1)
        else:
            with Path(path).open("rb") as f:
                raw = f.read(max_bytes + 1)
        if len(raw) > max_bytes:
            raise ProgramError(f"{name}: larger than the limit of {max_bytes} bytes (raise it "
                               "explicitly)")
        text = raw.decode("utf-8")
    except FileNotFoundError:
        raise ProgramError(f"{name}: file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ProgramError(f"{name}: cannot be read ({_first_line(exc)})") from None
    return parse_problem(text, max_horizon)


def _first_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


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
        "setup_time_s": finite_or_none(r.setup_time_s),
        "penalty_updates": int(r.penalty_updates),
        "best_iteration": int(r.best_iteration),
    })
    return doc
