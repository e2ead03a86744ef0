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
        # A scenario the models accept can still give an unflyable program (say, more drag than
        # the powertrain can carry): the program's own check names its field then.
        keys = SCENARIO_KEYS | PROBLEM_KEYS if isinstance(exc, ProgramError) else SCENARIO_KEYS
        message = str(exc)
        assert "\n" not in message and _names_a_key(message, keys), message
        return
    assert program.horizon >= 1
    assert math.isfinite(program.initial_mass_kg) and math.isfinite(program.initial_energy_mj)


# ------------------------------------------------------------------------- ROS messages
# The generated message classes and the node's own decoding (conversions), without DDS.

_MSG_FLOATS = ("time", "mass", "fuel_mass", "battery_energy", "airspeed", "flight_path_angle",
               "altitude", "drive_power", "gas_turbine_power", "motor_power", "generator_power",
               "battery_power", "fuel_rate")
_SETPOINT_FLOATS = ("battery_power", "gas_turbine_power", "motor_power", "generator_power",
                    "battery_output_power", "fuel_rate", "sample_interval")
MSG_VALUES = st.one_of(ODD_NUMBERS, st.floats(allow_nan=True, allow_infinity=True))


def _ros() -> Any:
    """The node-side modules, or a skip where the ROS workspace is not built."""
    msgs = pytest.importorskip("hybrid_em_msgs.msg")
    conversions = pytest.importorskip("hybrid_em_ros.conversions")
    return msgs, conversions


@st.composite
def _field_edits(draw: st.DrawFn, names: tuple[str, ...]) -> dict[str, Any]:
    keys = draw(st.lists(st.sampled_from(names), min_size=1, max_size=3, unique=True))
    return {k: draw(MSG_VALUES) for k in keys}


def _finite_message(msg: Any, names: tuple[str, ...]) -> bool:
    return all(math.isfinite(getattr(msg, n)) for n in names) and all(
        math.isfinite(v) for n in ("fuel_rate_plan", "battery_power_plan", "mass_plan",
                                   "battery_energy_plan") for v in getattr(msg, n))


@pytest.fixture(scope="module")
def em_session() -> Any:
    from hybrid_em.mpc import ShrinkingHorizonMPC
    from hybrid_em.session import MpcSession

    return MpcSession(ShrinkingHorizonMPC(Mission(load_scenario("paper",
                                                               sample_interval_s=450.0))))


@settings(max_examples=CASES, deadline=None, derandomize=not RANDOM, database=None,
          suppress_health_check=list(HealthCheck))
@given(step=st.integers(0, 7), edits=_field_edits(_MSG_FLOATS),
       architecture=st.sampled_from([0, 0, 0, 1, 7]),
       other_step=st.sampled_from([None, None, None, 8, 1000, 2**32 - 1]))
def test_aircraft_states_are_answered_finite_or_refused_by_field(
        em_session: Any, step: int, edits: dict[str, Any], architecture: int,
        other_step: int | None) -> None:
    """Any AircraftState gets a finite, in-bounds setpoint, the last valid plan's, or nothing,
    and a refusal names the field; never an exception."""
    msgs, conversions = _ros()
    from hybrid_em.plant import make_plant

    mission = em_session.mpc.mission
    plant = make_plant(mission)
    state = plant.state if step == 0 else _state_at(step, mission)
    msg = conversions.state_to_msg(state, msgs.AircraftState(), "parallel", 4)
    msg.architecture = architecture
    if other_step is not None:
        msg.step = other_step
    for name, value in edits.items():
        setattr(msg, name, float(value))
    answer = conversions.answer_state(em_session, msg)
    if answer.setpoint is not None:
        out = conversions.setpoint_to_msg(answer.setpoint, answer.plan, msgs.PowerSplitSetpoint(),
                                          mission.delta, 1, 1)
        assert _finite_message(out, _SETPOINT_FLOATS)
        limit = mission.program.battery_power_limit_mw
        assert abs(answer.setpoint.battery_power_mw) <= limit  # what a battery can do at all
    if not answer.solved:
        text = f"{answer.message}; {answer.reason}"
        assert "\n" not in text
        assert re.search(r"AircraftState\.\w+|architecture|step|mass_kg|energy_mj|fuel_mass_kg|"
                         r"time_s|n_systems|fingerprint", text), text


def _state_at(step: int, mission: Mission) -> Any:
    """A plausible state at ``step``: the prediction model flown that far on battery idle."""
    from hybrid_em.plant import make_plant

    plant = make_plant(mission)
    for _ in range(step):
        plant.advance(None)
    return plant.state


@settings(max_examples=CASES, deadline=None, derandomize=not RANDOM, database=None,
          suppress_health_check=list(HealthCheck))
@given(edits=_field_edits(_SETPOINT_FLOATS), architecture=st.sampled_from([0, 0, 1, 9]),
       step_offset=st.sampled_from([0, 0, 0, 1, -1]))
def test_setpoints_never_break_the_plant(edits: dict[str, Any], architecture: int,
                                         step_offset: int) -> None:
    """Any PowerSplitSetpoint: the plant flies a step it can (finite state, energy within
    [0, capacity]) or refuses the setpoint naming the field; never an exception."""
    msgs, conversions = _ros()
    from hybrid_em.plant import make_plant
    from hybrid_em.plant.consistency import MissionIdentity
    from hybrid_em.plant.stepping import PlantStepper, SteppingSettings

    mission = Mission(load_scenario("paper", sample_interval_s=450.0))
    stepper = PlantStepper(make_plant(mission), SteppingSettings(start_delay_s=0.0), 0.0,
                           flight_id=7)
    stepper.tick(0.0)
    identity = MissionIdentity.of(mission)
    sp = msgs.PowerSplitSetpoint(step=stepper.state.step + step_offset, architecture=architecture,
                                 sample_interval=mission.delta,
                                 scenario_fingerprint=identity.fingerprint, flight_id=7)
    sp.battery_output_power = sp.battery_power = 1.0e6
    for name, value in edits.items():
        setattr(sp, name, float(value))
    try:
        setpoint, error = conversions.setpoint_from_msg(sp), None
    except conversions.MessageError as exc:
        setpoint, error = None, str(exc)
        assert re.match(r"^(PowerSplitSetpoint\.\w+|architecture)=", error), error
    actions = stepper.receive(sp.step, setpoint, 0.1, error, conversions.setpoint_origin(sp))
    true = stepper.plant.true_state
    cap = mission.scenario.battery.capacity_mj
    assert all(math.isfinite(getattr(true, f)) for f in ("mass_kg", "energy_mj", "fuel_mass_kg"))
    assert 0.0 <= true.energy_mj <= cap
    for a in actions:
        assert "\n" not in getattr(a, "text", "")
