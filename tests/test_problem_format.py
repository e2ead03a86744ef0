"""problem-v1 / result-v1 JSON: exact round trips, defaults, and every malformed class rejected."""

from __future__ import annotations

import copy
import dataclasses
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hybrid_em.mission import Mission
from hybrid_em.params import load_scenario
from hybrid_em.problem_format import (
    PROBLEM_FORMAT,
    RESULT_FORMAT,
    dumps,
    load_problem,
    parse_problem,
    program_from_json,
    program_to_json,
    result_to_json,
)
from hybrid_em.program import HorizonProgram, ProgramError
from hybrid_em.result import SolverStatus
from hybrid_em.solvers.oracle import solve_oracle
from hybrid_em.solvers.plan import failed_result

RESULT_KEYS = {"format", "solver", "status", "message", "fuel_kg", "battery_power_mw",
               "fuel_rate_kg_s", "mass_kg", "energy_mj", "gas_turbine_power_mw",
               "motor_power_mw", "iterations", "primal_residual", "dual_residual",
               "solve_time_s", "backend_time_s", "lower_bound_kg", "duality_gap_kg",
               "setup_time_s", "penalty_updates", "best_iteration"}
SCALARS = {"format", "solver", "status", "message", "fuel_kg", "iterations", "primal_residual",
           "dual_residual", "solve_time_s", "backend_time_s", "lower_bound_kg", "duality_gap_kg",
           "setup_time_s", "penalty_updates", "best_iteration"}
SERIES_EXTRA = {"generator_power_mw", "electrical_power_mw"}


def _mission(name: str = "paper", architecture: str = "parallel", **options: Any) -> Mission:
    s = load_scenario(name, architecture=architecture)
    if options:
        s = s.replace(options=dataclasses.replace(s.options, **options))
    return Mission(s)


@pytest.fixture(scope="module")
def parallel_doc() -> dict[str, Any]:
    return program_to_json(_mission().program)


def _assert_same_program(a: HorizonProgram, b: HorizonProgram) -> None:
    """Field by field, arrays bit for bit (dataclass == cannot compare arrays)."""
    for f in dataclasses.fields(HorizonProgram):
        if not f.compare:
            continue  # step_offset: a label, not part of the instance
        x, y = getattr(a, f.name), getattr(b, f.name)
        if dataclasses.is_dataclass(x):
            for g in dataclasses.fields(x):
                xa = np.asarray(getattr(x, g.name), dtype=float)
                ya = np.asarray(getattr(y, g.name), dtype=float)
                assert xa.shape == ya.shape and np.array_equal(xa, ya), (f.name, g.name)
        else:
            assert x == y, f.name


# ------------------------------------------------------------------------- round trips


@pytest.mark.parametrize("program", [
    pytest.param(lambda: _mission().program, id="paper-parallel"),
    pytest.param(lambda: _mission(architecture="series").program, id="paper-series"),
    pytest.param(lambda: _mission("authors-code").program, id="code-parallel"),
    pytest.param(lambda: _mission().program_at(17, 41234.5678, 1001.25), id="tail-step-17"),
    pytest.param(lambda: _mission("authors-code", "series", windmilling=True,
                                  battery_upper_bound="motor_rating",
                                  series_generator_floor="zero_generator_power").program,
                 id="series-options"),
])
def test_round_trip_is_exact(program: Callable[[], HorizonProgram]) -> None:
    original = program()
    doc = program_to_json(original)
    text = dumps(doc)
    again = parse_problem(text)
    _assert_same_program(original, again)
    assert program_to_json(again) == doc
    assert json.loads(text) == doc


def test_default_program_writes_plain_problem_v1(parallel_doc: dict[str, Any]) -> None:
    assert parallel_doc["format"] == PROBLEM_FORMAT
    assert "options" not in parallel_doc
    n = len(parallel_doc["drive_power"]["eta0_mw"])
    assert n == 60
    assert all(len(v) == n for v in parallel_doc["motor_map"].values())


def test_only_neutral_keys_are_optional(parallel_doc: dict[str, Any]) -> None:
    """Without windmilling, options and (parallel) generator_map, the program is the same: the
    parallel architecture has no generator, and the others default to off / the defaults."""
    minimal = {k: v for k, v in parallel_doc.items()
               if k not in ("windmilling", "options", "generator_map")}
    full = program_from_json(parallel_doc)
    lean = program_from_json(minimal)
    _assert_same_program(lean, dataclasses.replace(full, generator_map=lean.generator_map))
    assert lean.fuel_rate(np.full(lean.horizon, lean.initial_mass_kg),
                          np.zeros(lean.horizon)).tolist() == \
        full.fuel_rate(np.full(full.horizon, full.initial_mass_kg),
                       np.zeros(full.horizon)).tolist()


PHYSICAL_KEYS = ["n_systems", "sample_interval_s", "battery", "fuel_map",
                 "gas_turbine_power_bounds_mw", "motor_power_bounds_mw", "motor_map",
                 "battery.resistance_ohm", "fuel_map.beta0_kg_s", "motor_map.kappa1"]


@pytest.mark.parametrize("key", PHYSICAL_KEYS)
def test_physical_inputs_are_required(parallel_doc: dict[str, Any], key: str) -> None:
    doc = copy.deepcopy(parallel_doc)
    _delete(key)(doc)
    with pytest.raises(ProgramError, match=f"^{key}: missing required key"):
        program_from_json(doc)


def test_series_needs_its_generator_map() -> None:
    doc = program_to_json(_mission(architecture="series").program)
    del doc["generator_map"]
    with pytest.raises(ProgramError, match="^generator_map: missing required key"):
        program_from_json(doc)


def test_windmilling_efficiency_required_when_enabled(parallel_doc: dict[str, Any]) -> None:
    doc = copy.deepcopy(parallel_doc)
    doc["windmilling"] = {"enabled": True}
    with pytest.raises(ProgramError, match="windmilling.efficiency: required"):
        program_from_json(doc)


def test_scalar_motor_map_broadcasts(parallel_doc: dict[str, Any]) -> None:
    doc = copy.deepcopy(parallel_doc)
    doc["motor_map"] = {"kappa0_mw": 0.0, "kappa1": 1.0, "kappa2_per_mw": 0.0}
    _assert_same_program(program_from_json(doc), program_from_json(parallel_doc))


def test_load_problem_reads_a_file(tmp_path: Path, parallel_doc: dict[str, Any]) -> None:
    path = tmp_path / "p.json"
    path.write_text(dumps(parallel_doc), encoding="utf-8")
    assert program_to_json(load_problem(path)) == parallel_doc
    with pytest.raises(ProgramError, match="file not found"):
        load_problem(tmp_path / "absent.json")


# ------------------------------------------------------------------------- malformed input


def _set(path: str, value: Any) -> Callable[[dict[str, Any]], None]:
    keys = path.split(".")

    def mutate(doc: dict[str, Any]) -> None:
        node = doc
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = value
    return mutate


def _delete(path: str) -> Callable[[dict[str, Any]], None]:
    keys = path.split(".")

    def mutate(doc: dict[str, Any]) -> None:
        node = doc
        for k in keys[:-1]:
            node = node[k]
        del node[keys[-1]]
    return mutate


def _edit_array(path: str, index: int, value: Any) -> Callable[[dict[str, Any]], None]:
    keys = path.split(".")

    def mutate(doc: dict[str, Any]) -> None:
        node = doc
        for k in keys:
            node = node[k]
        node[index] = value
    return mutate


def _truncate(path: str) -> Callable[[dict[str, Any]], None]:
    keys = path.split(".")

    def mutate(doc: dict[str, Any]) -> None:
        node = doc
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = node[keys[-1]][:-1]
    return mutate


def _scale_drive(doc: dict[str, Any]) -> None:
    doc["drive_power"]["eta0_mw"][3] += 20.0


MALFORMED = [
    # (mutation, key the message must name, words of the rule)
    (_set("initial_mass_kg", -42000.0), "initial_mass_kg", "> 0"),
    (_set("initial_mass_kg", "heavy"), "initial_mass_kg", "must be a number"),
    (_set("initial_mass_kg", True), "initial_mass_kg", "must be a number"),
    (_set("initial_energy_mj", float("inf")), "initial_energy_mj", "finite"),
    (_set("initial_energy_mj", None), "initial_energy_mj", "must be a number"),
    (_set("energy_bounds_mj", [1487.5, 350.0]), "energy_bounds_mj", "lower bound"),
    (_set("energy_bounds_mj", [350.0]), "energy_bounds_mj", "two numbers"),
    (_set("energy_bounds_mj", [-10.0, 350.0]), "energy_bounds_mj", "0 <= E_low"),
    (_truncate("drive_power.eta1_mw_per_kg"), "drive_power.eta1_mw_per_kg", "length 60"),
    (_truncate("motor_map.kappa1"), "motor_map.kappa1", "length 60"),
    (_edit_array("drive_power.eta0_mw", 3, float("nan")), "drive_power.eta0_mw[3]", "finite"),
    (_edit_array("drive_power.eta2_mw_per_kg2", 5, "x"), "drive_power.eta2_mw_per_kg2[5]",
     "must be a number"),
    (_edit_array("drive_power.eta2_mw_per_kg2", 0, -1e-9), "drive_power.eta2_mw_per_kg2",
     "convex"),
    (_set("drive_power.eta0_mw", []), "drive_power.eta0_mw", "non-empty"),
    (_set("drive_power.eta0_mw", 1.0), "drive_power.eta0_mw", "array"),
    (_scale_drive, "drive_power[3]", "exceeds"),
    (_set("architecture", "tandem"), "architecture", "must be one of"),
    (_set("format", "hybrid-em/problem-v2"), "format", "hybrid-em/problem-v1"),
    (_delete("format"), "format", "missing required key"),
    (_delete("drive_power"), "drive_power", "missing required key"),
    (_delete("drive_power.eta1_mw_per_kg"), "drive_power.eta1_mw_per_kg", "missing"),
    (_set("colour", "blue"), "colour", "unknown key"),
    (_set("battery.capacity_mj", 1750.0), "battery.capacity_mj", "unknown key"),
    (_set("options", {"solver": "fast"}), "options.solver", "unknown key"),
    (_set("options", {"battery_upper_bound": "max"}), "options.battery_upper_bound",
     "must be one of"),
    (_set("battery", [1500.0, 0.035]), "battery", "JSON object"),
    (_set("battery.resistance_ohm", -0.035), "battery.resistance_ohm", "> 0"),
    (_set("n_systems", 4.0), "n_systems", "integer"),
    (_set("n_systems", 0), "n_systems", ">= 1"),
    (_set("sample_interval_s", 0.0), "sample_interval_s", "> 0"),
    (_set("fuel_map.beta1_kg_mj", 0.0), "fuel_map.beta1_kg_mj", "> 0"),
    (_set("generator_map.nu2_per_mw", -0.1), "generator_map.nu2_per_mw", "convex"),
    (_set("gas_turbine_power_bounds_mw", [5.0, 0.0]), "gas_turbine_power_bounds_mw",
     "lower bound"),
    (_set("windmilling.enabled", "yes"), "windmilling.enabled", "true or false"),
    (_set("windmilling.efficiency", 1.5), "windmilling.efficiency", "[0, 1]"),
    # beyond any aircraft: values that would overflow or make masses negative downstream
    (_set("initial_mass_kg", 1e300), "initial_mass_kg", "physical range"),
    (_set("n_systems", 1000), "n_systems", "physical range"),
    (_set("initial_mass_kg", 400.0), "initial_mass_kg", "mass would turn negative"),
    (_set("sample_interval_s", 1e9), "sample_interval_s", "physical range"),
    (_set("sample_interval_s", 1e-300), "sample_interval_s", "shortest step"),
    (_set("battery.open_circuit_voltage_v", 1e12), "battery.open_circuit_voltage_v",
     "physical range"),
    (_set("energy_bounds_mj", [350.0, 1e200]), "energy_bounds_mj", "physical range"),
    (_set("fuel_map.beta1_kg_mj", 1e50), "fuel_map", "physical range"),
    (_edit_array("drive_power.eta1_mw_per_kg", 2, 1e10), "drive_power[2]",
     "drive power at the initial mass"),
]


@pytest.mark.parametrize(("mutate", "key", "rule"), MALFORMED,
                         ids=[f"{k}:{r}" for _, k, r in MALFORMED])
def test_malformed_input_names_key_and_rule(parallel_doc: dict[str, Any],
                                            mutate: Callable[[dict[str, Any]], None],
                                            key: str, rule: str) -> None:
    doc = copy.deepcopy(parallel_doc)
    mutate(doc)
    # Through text too, as the CLI reads it: Python's json writes and reads NaN/Infinity.
    for attempt in (lambda: program_from_json(doc), lambda: parse_problem(json.dumps(doc))):
        with pytest.raises(ProgramError) as info:
            attempt()
        message = str(info.value)
        assert key in message, message
        assert rule in message, message
        assert "\n" not in message


def test_horizon_and_size_limits(parallel_doc: dict[str, Any], tmp_path: Path) -> None:
    text = json.dumps(parallel_doc)
    with pytest.raises(ProgramError, match="drive_power.*exceeds the limit of 59 steps"):
        parse_problem(text, max_horizon=59)
    assert parse_problem(text, max_horizon=60).horizon == 60
    path = tmp_path / "p.json"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ProgramError, match="larger than the limit of 1000 bytes"):
        load_problem(path, max_bytes=1000)
    assert load_problem(path, max_bytes=len(text.encode())).horizon == 60


def test_deep_nesting_is_an_error_not_a_crash() -> None:
    deep = "[" * 100_000 + "]" * 100_000
    with pytest.raises(ProgramError, match="nested too deeply"):
        parse_problem(deep)
    with pytest.raises(ProgramError, match="nested too deeply"):
        parse_problem('{"format": ' + deep + "}")


def test_not_an_object_and_bad_text() -> None:
    with pytest.raises(ProgramError, match="must be a JSON object"):
        program_from_json([1, 2, 3])
    with pytest.raises(ProgramError, match="not valid JSON"):
        parse_problem('{"format": ')
    with pytest.raises(ProgramError, match="initial_mass_kg: duplicate key"):
        parse_problem('{"initial_mass_kg": 1.0, "initial_mass_kg": 2.0}')


def test_json_nan_literal_is_rejected(parallel_doc: dict[str, Any]) -> None:
    text = dumps(parallel_doc).replace('"initial_mass_kg": 42000.0', '"initial_mass_kg": NaN')
    with pytest.raises(ProgramError, match=r"initial_mass_kg=nan: must be a finite number"):
        parse_problem(text)


# ------------------------------------------------------------------------- result-v1


@pytest.mark.parametrize("architecture", ["parallel", "series"])
def test_result_schema(architecture: str) -> None:
    program = _mission(architecture=architecture).program
    result = solve_oracle(program)
    doc = result_to_json(result)
    expected = RESULT_KEYS | (SERIES_EXTRA if architecture == "series" else set())
    assert set(doc) == expected
    assert doc["format"] == RESULT_FORMAT
    assert doc["status"] == "optimal"
    assert doc["message"]
    n = program.horizon
    for key in expected - SCALARS:
        assert len(doc[key]) == n, key
    assert doc["fuel_kg"] == pytest.approx(result.fuel_kg)
    assert doc["backend_time_s"] == pytest.approx(result.backend_time_s)  # Clarabel's own
    assert doc["lower_bound_kg"] is None and doc["duality_gap_kg"] is None  # ADMM's only
    assert isinstance(doc["iterations"], int)
    json.loads(dumps(doc))  # standard JSON: no NaN literal anywhere


def test_failed_result_writes_nulls() -> None:
    program = _mission().program
    result = failed_result(program, "test", SolverStatus.INFEASIBLE, "")
    doc = result_to_json(result)
    assert doc["status"] == "infeasible"
    assert doc["message"] == "infeasible"
    assert doc["fuel_kg"] is None and doc["primal_residual"] is None
    assert doc["backend_time_s"] is None and doc["lower_bound_kg"] is None
    assert doc["duality_gap_kg"] is None
    assert doc["battery_power_mw"] == []
    assert "NaN" not in dumps(doc)
