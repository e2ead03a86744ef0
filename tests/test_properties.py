"""Property-based tests (hypothesis) of everything read from outside: problem-v1 documents and
scenario configurations, mutated at random from valid ones. Each case either yields a valid
instance, whose solve publishes only finite numbers (or null), or is rejected with one line that
names a key of the document — never a traceback, never a non-finite output."""

from __future__ import annotations

import copy
import json
import math
import os
import re
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hybrid_em.mission import Mission
from hybrid_em.params import (
    ConfigError,
    Scenario,
    config_dir,
    from_mapping,
    load_scenario,
    load_yaml,
)
from hybrid_em.problem_format import (
    dumps,
    parse_problem,
    program_to_json,
    result_to_json,
)
from hybrid_em.program import ProgramError
from hybrid_em.solvers.admm import compile_kernel, solve_admm

CASES = 1000
#: The same cases on every run, so that CI is reproducible; HYPOTHESIS_RANDOM=1 explores others.
RANDOM = os.environ.get("HYPOTHESIS_RANDOM") == "1"
#: A key path at the start of a message: ``a.b[3]=value: rule`` or ``a.b: rule``.
KEY_AT_START = re.compile(
    r"^((?:<root>|[^\W\d]\w*)(?:\.\w+)*)"
    r"""(?:\[(?:\d+|'(?:[^'\\]|\\.)*'|"(?:[^"\\]|\\.)*")\])?[=:]""")

# Values a hostile or careless writer puts anywhere.
ODD_NUMBERS = st.sampled_from([0.0, -0.0, -1.0, 1e-300, 1e300, -1e300, 1e16, 2**63, -7,
                               float("nan"), float("inf"), float("-inf"), 0.5, 3])
SCALARS = st.one_of(ODD_NUMBERS, st.floats(allow_nan=True, allow_infinity=True),
                    st.integers(-10**20, 10**20), st.booleans(), st.none(),
                    st.text(max_size=5))
VALUES = st.recursive(SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=4), inner, max_size=3)),
    max_leaves=6)


def _paths(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every key path (dict keys and list indices) of a JSON-like tree."""
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, prefix + (i,))
    return out


@st.composite
def mutated(draw: st.DrawFn, base: dict[str, Any], extra_keys: tuple[str, ...]) -> Any:
    """``base`` with one to three mutations: a value replaced, a key deleted or one added."""
    doc = copy.deepcopy(base)
    paths = _paths(doc)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(paths))
        parent: Any = doc
        try:
            for p in path[:-1]:
                parent = parent[p]
            kind = draw(st.sampled_from(["replace", "replace", "delete", "add"]))
            if kind == "replace":
                parent[path[-1]] = draw(VALUES)
            elif kind == "delete" and isinstance(parent, dict):
                del parent[path[-1]]
            elif isinstance(parent, dict):
                parent[draw(st.sampled_from(extra_keys))] = draw(VALUES)
        except (KeyError, IndexError, TypeError):
            pass  # an earlier mutation removed or retyped this path
    return doc


def _names_a_key(message: str, keys: set[str]) -> bool:
    m = KEY_AT_START.match(message)
    return m is not None and (m.group(1) in keys or m.group(1).split(".")[0] in keys)


def _all_finite_or_null(doc: Any) -> bool:
    if isinstance(doc, float):
        return math.isfinite(doc)
    if isinstance(doc, dict):
        return all(_all_finite_or_null(v) for v in doc.values())
    if isinstance(doc, list):
        return all(_all_finite_or_null(v) for v in doc)
    return True


# ------------------------------------------------------------------------- problem documents


def _small_doc(architecture: str) -> dict[str, Any]:
    program = Mission(load_scenario("paper", architecture=architecture,
                                    sample_interval_s=450.0)).program
    return program_to_json(program)


PROBLEMS = {a: _small_doc(a) for a in ("parallel", "series")}
PROBLEM_EXTRA = ("colour", "efficiency", "nu0_mw")
PROBLEM_KEYS = {p[0] for doc in PROBLEMS.values() for p in _paths(doc)} | {
    "problem", "windmilling", "options", *PROBLEM_EXTRA}


@pytest.fixture(scope="module", autouse=True)
def _compiled() -> None:
    compile_kernel()


@settings(max_examples=CASES, deadline=None, derandomize=not RANDOM, database=None,
          suppress_health_check=list(HealthCheck))
@given(doc=st.one_of(mutated(PROBLEMS["parallel"], PROBLEM_EXTRA),
                     mutated(PROBLEMS["series"], PROBLEM_EXTRA)))
def test_problem_documents_are_solved_or_rejected_by_key(doc: Any) -> None:
    text = json.dumps(doc)  # Python's json writes NaN/Infinity, as a careless writer would
    try:
        program = parse_problem(text)
    except ProgramError as exc:
        message = str(exc)
        assert "\n" not in message and _names_a_key(message, PROBLEM_KEYS), message
        return
    result = solve_admm(program)
    out = result_to_json(result)
    dumps(out)  # standard JSON: raises on NaN or infinity
    assert _all_finite_or_null(out)
    if result.success:
        assert out["fuel_kg"] is not None and out["fuel_kg"] >= 0.0


# ------------------------------------------------------------------------- scenario configs


def _scenario_data() -> dict[str, Any]:
    data = dict(load_yaml(config_dir() / "params_paper.yaml"))
    data["flight_plan"] = dict(load_yaml(config_dir() / "flight_plan.yaml"))
    data["sample_interval_s"] = 450.0
    return json.loads(json.dumps(data))  # plain lists and dicts


SCENARIO = _scenario_data()
SCENARIO_EXTRA = ("colour", "mass_kg", "n_systems")
SCENARIO_KEYS = {p[0] for p in _paths(SCENARIO)} | {"<root>", *SCENARIO_EXTRA}


@settings(max_examples=CASES, deadline=None, derandomize=not RANDOM, database=None,
          suppress_health_check=list(HealthCheck))
@given(data=mutated(SCENARIO, SCENARIO_EXTRA))
def test_scenarios_build_or_are_rejected_by_key(data: Any) -> None:
    try:
        scenario = from_mapping(Scenario, data)
        program = Mission(scenario).program
    except (ConfigError, ProgramError) as exc:
        message = str(exc)
        assert "\n" not in message and _names_a_key(message, SCENARIO_KEYS), message
        return
    assert program.horizon >= 1
    assert math.isfinite(program.initial_mass_kg) and math.isfinite(program.initial_energy_mj)
