"""A recorded or offline flight as the report draws it: :func:`load_run` and :class:`RunData`.

A run is a ``make flight`` directory (``runs/<name>/`` with ``bag/`` and ``summary.json``, or the
``runs/latest`` link), a bare rosbag2 bag of the hybrid-em topics, or the output of
``hybrid-em simulate -o FILE.csv|.json`` (any strategy). :func:`load_run` turns each into a
:class:`RunData`: time series per state and per step, in the core's units (MW and MJ per system,
kg for the whole aircraft). Drawing and writing the report is :mod:`hybrid_em.studies.report`'s.

Where the numbers come from:

- bags: read with rosbags' AnyReader (:func:`hybrid_em.studies.flight_summary.read_bag`), the
  message types taken from the bag's own definitions; the first copy of each step is used. The
  power applied over step k is the one the plant reported with state k+1; the battery output P_c,
  which AircraftState does not carry, is the battery map's inverse of the reported P_b (eq. 7),
  and the series P_el is P_c + P_gen (eq. 14). The setpoints are kept as sent. The fuel table's
  figures are :func:`~hybrid_em.studies.flight_summary.summarise_flight` of the bag (what
  ``make flight`` writes to summary.json).
- ``simulate`` CSVs hold the state at the start of each step and what was applied over it, not
  the final state: that is rebuilt with the prediction model's own update (the plant
  ``simulate`` flies), E_K = E_{K-1} - delta P_b and m_K = m_{K-1} - n delta phi. The JSON
  output carries the final state in its summary, and that is used instead.

The scenario (limits, bounds, capacity) is the run's summary.json's; for a bare bag or a CSV it is
the ``params`` set (default ``paper``) with the architecture and sample interval found in the
data, unless given. A bag's flight plan is the last revision of the served profile it recorded
(a plan amended in flight); the revisions are marked where the states first carry them
(:class:`RevisionMark`), and the flown profile (altitude, airspeed) is the states'; an offline
run's is its plan's.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import names
from ..battery import output_power_mw
from ..mission import Mission
from ..names import DIAGNOSTICS_TYPE, PROFILE_TYPE, SETPOINT_TYPE, STATE_TYPE
from ..params import PARAMETER_SETS, PlanChange, Scenario, load_scenario
from ..profile import FlightProfile
from ..result import PlanSource, SolverStatus
from ..units import J_PER_MJ, W_PER_MW
from .closed_loop import STRATEGIES
from .flight_summary import (
    FlightRecordError,
    first_by_step,
    read_bag,
    recorded_plans,
    revision_steps,
    split_flights,
    summarise_flight,
)
from .margins import FlownStep, flight_margins

#: Message types of the hybrid-em topics; a bag's topics are found by type, so a remapped or
#: namespaced flight reads too. Default names: hybrid_em.names.
DEFAULT_TOPICS = {STATE_TYPE: names.absolute(names.STATE_TOPIC),
                  SETPOINT_TYPE: names.absolute(names.SETPOINT_TOPIC),
                  DIAGNOSTICS_TYPE: names.absolute(names.DIAGNOSTICS_TOPIC)}

#: AircraftState.architecture / PowerSplitSetpoint.architecture values.
ARCHITECTURES = {0: "parallel", 1: "series"}


class ReportError(ValueError):
    """A path that is no run, or data that cannot be reported; the message names which."""


@dataclass(frozen=True)
class StepSeries:
    """Piecewise-constant values over the steps: ``values[name][i]`` holds over
    [edges_s[i], edges_s[i+1]) (NaN: nothing recorded for that step)."""

    edges_s: np.ndarray
    values: dict[str, np.ndarray]


@dataclass(frozen=True)
class SolverSteps:
    """The solver's outcome per step (SolverDiagnostics, or the simulate CSV's columns)."""

    step: np.ndarray
    iterations: np.ndarray
    solve_time_s: np.ndarray
    status: list[str]
    source: list[str]
    fallback: np.ndarray


@dataclass(frozen=True)
class EstimateSeries:
    """The energy manager's state estimate per solved step (SolverDiagnostics; MJ per system,
    kg), beside the plant's true state at that step where the bag has it (its
    :data:`hybrid_em.names.TRUE_STATE_TOPIC`; NaN: not recorded)."""

    step: np.ndarray
    time_s: np.ndarray
    energy_mj: np.ndarray
    energy_std_mj: np.ndarray
    mass_kg: np.ndarray
    mass_std_kg: np.ndarray
    drag_factor: np.ndarray
    drag_factor_std: np.ndarray
    fuel_factor: np.ndarray
    fuel_factor_std: np.ndarray
    true_energy_mj: np.ndarray
    true_mass_kg: np.ndarray
    true_drag_factor: float | None = None
    """The plant's true factors, where the run's summary gives them (a disturbed flight)."""
    true_fuel_factor: float | None = None


@dataclass(frozen=True)
class RevisionMark:
    """Where a revision of the flight plan took effect in a run."""

    revision: int
    step: int
    """The first step flown on it."""
    time_s: float
    label: str
    """What the revision changed (its amendment), e.g. 'rev 1: hold 600 s at 1200 s'."""


@dataclass
class RunData:
    """One run, as the report draws it."""

    label: str
    kind: str
    """'run' (make flight directory), 'bag', 'csv' or 'json' (hybrid-em simulate)."""
    path: Path
    scenario: Scenario
    strategy: str
    steps: np.ndarray
    """Step index of each state (0..K)."""
    time_s: np.ndarray
    """Mission time of each state."""
    mass_kg: np.ndarray
    """Whole aircraft, per state."""
    energy_mj: np.ndarray
    """Battery energy per system, per state."""
    applied: StepSeries
    """Powers applied over each step (MW per system): P_drv, P_em, P_gt, P_gen, P_b, P_c, P_el."""
    setpoints: StepSeries | None
    """Powers commanded for each step (a bag's setpoints); None for an offline run."""
    solver: SolverSteps
    power_bounds_mw: tuple[np.ndarray, np.ndarray]
    """Lower and upper bound of P_b over each step (NaN: step not flown)."""
    summary: dict[str, Any]
    """The fuel-table figures (for a bag: summarise_flight's, plus summary.json's extras)."""
    default_out: Path
    notes: list[str] = field(default_factory=list)
    estimates: EstimateSeries | None = None
    """The state estimates the plans started from (a bag whose energy manager ran the
    estimator); None: none recorded."""
    altitude_m: np.ndarray | None = None
    """The flown profile per state: altitude (a bag's states; an offline run's plan)."""
    airspeed_m_s: np.ndarray | None = None
    """... and true airspeed."""
    revisions: list[RevisionMark] = field(default_factory=list)
    """The revisions of the flight plan after the first, where they took effect."""

    @property
    def architecture(self) -> str:
        return self.scenario.architecture

    @property
    def fuel_burnt_kg(self) -> np.ndarray:
        """Fuel burnt since take-off at each state (whole aircraft)."""
        return self.scenario.aircraft.initial_mass_kg - self.mass_kg

    @property
    def soc(self) -> np.ndarray:
        return self.energy_mj / self.scenario.battery.capacity_mj

    @property
    def energy_margin_mj(self) -> np.ndarray:
        """Distance of each state's energy to [E_low, E_up] (negative: outside)."""
        lo, up = self.scenario.battery.energy_bounds_mj
        return np.minimum(self.energy_mj - lo, up - self.energy_mj)

    @property
    def power_margin_mw(self) -> np.ndarray:
        """Distance of each step's applied P_b to its bounds (negative: outside)."""
        lo, up = self.power_bounds_mw
        pb = self.applied.values["P_b"]
        return np.minimum(pb - lo, up - pb)



def load_run(path: str | Path, *, params: str | None = None,
             architecture: str | None = None) -> RunData:
    """One run from a make-flight directory, a bag or a simulate CSV/JSON (see the module
    docstring); ``params``/``architecture`` override what the data says."""
    p = Path(path)
    if not p.exists():
        raise ReportError(f"{path}: no such file or directory (a run directory, a rosbag2 bag, "
                          "or a 'hybrid-em simulate' .csv/.json)")
    if p.is_dir():
        if (p / "bag").is_dir():
            return _load_bag(p / "bag", kind="run", run_dir=p, params=params,
                             architecture=architecture)
        if (p / "metadata.yaml").is_file() or any(p.glob("*.mcap")) or any(p.glob("*.db3")):
            return _load_bag(p, kind="bag", run_dir=None, params=params,
                             architecture=architecture)
        raise ReportError(f"{path}: a directory without bag/ nor a rosbag2 bag in it")
    if p.suffix in (".csv", ".json"):
        return _load_offline(p, params=params, architecture=architecture)
    raise ReportError(f"{path}: not a run: expected a directory, or a .csv/.json of "
                      "'hybrid-em simulate -o'")


def _scenario(params: str, architecture: str, delta_s: float, where: Path) -> Scenario:
    if params not in PARAMETER_SETS and not Path(params).is_file():
        raise ReportError(f"{where}: params {params!r}: neither a parameter set "
                          f"({', '.join(PARAMETER_SETS)}) nor a YAML file")
    return load_scenario(params, architecture=architecture, sample_interval_s=delta_s)


def _check_delta(scenario: Scenario, times: np.ndarray, steps_k: np.ndarray,
                 where: Path) -> None:
    """The data's sample interval must be the scenario's (the bounds depend on it)."""
    steps = np.diff(times) / np.diff(steps_k)
    if steps.size and not np.allclose(steps, scenario.sample_interval_s, rtol=1e-9, atol=1e-6):
        raise ReportError(f"{where}: states {float(steps.min()):g}..{float(steps.max()):g} s "
                          f"apart, but the scenario's sample interval is "
                          f"{scenario.sample_interval_s:g} s")


def _bag_topics(bag: Path) -> dict[str, str]:
    """Message type -> topic, for the hybrid-em types the bag holds."""
    from rosbags.highlevel import AnyReader

    try:
        with AnyReader([bag]) as reader:
            by_type: dict[str, list[str]] = {}
            for c in reader.connections:
                by_type.setdefault(c.msgtype, [])
                if c.topic not in by_type[c.msgtype]:
                    by_type[c.msgtype].append(c.topic)
    except Exception as exc:  # noqa: BLE001 - rosbags raises several kinds for a bad bag
        raise ReportError(f"{bag}: not a readable rosbag2 bag ({type(exc).__name__}: "
                          f"{' '.join(str(exc).split())}); if its recorder was killed: "
                          "'ros2 run hybrid_em_flight bag_repair'") from None
    topics = {}
    for msgtype, default in DEFAULT_TOPICS.items():
        found = by_type.get(msgtype, [])
        if len(found) > 1 and default not in found:
            raise ReportError(f"{bag}: several {msgtype} topics ({', '.join(found)}): "
                              "cannot tell which one is the flight's")
        topics[msgtype] = default if default in found or not found else found[0]
    if not by_type.get(STATE_TYPE):
        raise ReportError(f"{bag}: no {STATE_TYPE} topic: not a bag of a hybrid-em flight")
    profiles = by_type.get(PROFILE_TYPE, [])
    if profiles:
        default = names.absolute(names.PROFILE_TOPIC)
        topics[PROFILE_TYPE] = default if default in profiles else profiles[0]
    return topics


def _load_bag(bag: Path, *, kind: str, run_dir: Path | None, params: str | None,
              architecture: str | None) -> RunData:
    topics = _bag_topics(bag)
    record = read_bag(bag, state_topic=topics[STATE_TYPE],
                      setpoint_topic=topics[SETPOINT_TYPE],
                      diagnostics_topic=topics[DIAGNOSTICS_TYPE],
                      profile_topic=topics.get(PROFILE_TYPE))
    states = {k: r.msg for k, r in first_by_step(record.states).items()}
    if not states:
        raise ReportError(f"{bag}: no AircraftState recorded: nothing to report")
    meta: dict[str, Any] = {}
    if run_dir is not None and (run_dir / "summary.json").is_file():
        try:
            meta = json.loads((run_dir / "summary.json").read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ReportError(f"{run_dir / 'summary.json'}: unreadable ({exc})") from None
    times = np.array([float(s.time) for s in states.values()])
    arch = architecture or meta.get("architecture") or ARCHITECTURES.get(
        int(next(iter(states.values())).architecture))
    if arch not in tuple(ARCHITECTURES.values()):
        raise ReportError(f"{bag}: architecture {arch!r}: must be parallel or series")
    delta = float(meta.get("sample_interval_s") or _bag_delta(times, record))
    scenario = _scenario(params or meta.get("params_set") or "paper", arch, delta, bag)
    try:
        plans = recorded_plans(record)
    except FlightRecordError as exc:
        raise ReportError(f"{bag}: {exc}") from None
    if plans:  # the plan flown last (amended in flight: its final revision)
        scenario = scenario.replace(flight_plan=plans[-1])
    _check_delta(scenario, times, np.array(list(states)), bag)
    truth_topic = _true_state_topic(bag)
    try:
        # A noisy plant's outcome is what it flew: its true states, where the bag has them.
        summary = summarise_flight(scenario, record if truth_topic is None else read_bag(
            bag, state_topic=truth_topic, setpoint_topic=topics[SETPOINT_TYPE],
            diagnostics_topic=topics[DIAGNOSTICS_TYPE]))
    except FlightRecordError as exc:
        raise ReportError(f"{bag}: {exc}") from None
    for key in ("offline_fuel_burnt_kg", "fuel_vs_offline_rel", "solver", "params_set"):
        if key in meta:
            summary[key] = meta[key]
    summary.setdefault("params_set", params or "paper")
    mission = Mission(scenario)

    steps = np.array(sorted(states))
    k_last = int(steps[-1])
    n_grid = k_last  # steps 0..K-1: flown (or due) before the last state
    edges = np.array([float(states[k].time) if k in states else k * delta
                      for k in range(k_last + 1)])
    bat = scenario.battery
    applied = {name: np.full(n_grid, np.nan)
               for name in ("P_drv", "P_em", "P_gt", "P_gen", "P_b", "P_c", "P_el")}
    low, up = np.full(n_grid, np.nan), np.full(n_grid, np.nan)
    for k in range(k_last):
        start, nxt = states.get(k), states.get(k + 1)
        if start is not None and k < mission.n_steps:  # the bounds the planner saw at step k
            b = mission.program_at(k, float(start.mass),
                                   float(start.battery_energy) / J_PER_MJ).bounds
            low[k], up[k] = float(b.battery_power_low_mw[0]), float(b.battery_power_up_mw[0])
        if nxt is None:
            continue
        pb = float(nxt.battery_power) / W_PER_MW
        pc = float(output_power_mw(pb, bat.open_circuit_voltage_v, bat.resistance_ohm))
        pgen = float(nxt.generator_power) / W_PER_MW
        applied["P_drv"][k] = float(nxt.drive_power) / W_PER_MW
        applied["P_em"][k] = float(nxt.motor_power) / W_PER_MW
        applied["P_gt"][k] = float(nxt.gas_turbine_power) / W_PER_MW
        applied["P_gen"][k], applied["P_b"][k], applied["P_c"][k] = pgen, pb, pc
        applied["P_el"][k] = pc + pgen
    setpoints = {name: np.full(n_grid, np.nan)
                 for name in ("P_em", "P_gt", "P_gen", "P_b", "P_c", "P_el")}
    for k, r in first_by_step(record.setpoints).items():
        if 0 <= k < n_grid:
            sp = r.msg
            setpoints["P_em"][k] = float(sp.motor_power) / W_PER_MW
            setpoints["P_gt"][k] = float(sp.gas_turbine_power) / W_PER_MW
            setpoints["P_gen"][k] = float(sp.generator_power) / W_PER_MW
            setpoints["P_b"][k] = float(sp.battery_power) / W_PER_MW
            setpoints["P_c"][k] = float(sp.battery_output_power) / W_PER_MW
            setpoints["P_el"][k] = setpoints["P_c"][k] + setpoints["P_gen"][k]
    diags = first_by_step(record.diagnostics)
    d_steps = np.array(list(diags), dtype=int)
    solver = SolverSteps(
        step=d_steps,
        iterations=np.array([int(r.msg.iterations) for r in diags.values()], dtype=int),
        solve_time_s=np.array([float(r.msg.solve_time) for r in diags.values()]),
        status=[SolverStatus(int(r.msg.status)).label for r in diags.values()],
        source=[PlanSource(int(r.msg.source)).label for r in diags.values()],
        fallback=np.array([bool(r.msg.fallback) for r in diags.values()], dtype=bool))
    solvers = sorted({str(r.msg.solver) for r in diags.values() if str(r.msg.solver)})
    strategy = str(meta.get("solver") or "/".join(solvers) or "?")
    if run_dir is not None:
        label = str(meta.get("name") or run_dir.resolve().name)
        out = run_dir / "report"
    else:
        label = bag.resolve().name if bag.resolve().name != "bag" else bag.resolve().parent.name
        out = bag.resolve().parent / "report"
    notes = [] if meta else [(f"scenario: {summary['params_set']}, {arch}, delta {delta:g} s "
                              "(no summary.json: from the bag)")]
    if truth_topic is not None:
        notes.append(f"fuel table from the plant's true states ({truth_topic}); the figures "
                     "draw the measured states")
    disturbed = (meta.get("disturbed") or {}).get("plant") or {}
    missing = sorted(set(range(k_last + 1)) - set(states))
    if missing:
        notes.append(f"{len(missing)} of {k_last + 1} states not in the bag (steps "
                     f"{_ranges(missing)}): the steps they start or end are left blank")
    estimates = _estimates(diags, states, _true_states(bag, truth_topic), disturbed)
    marks = _revision_marks(record, states, plans, meta.get("revisions") or [])
    notes += [f"flight plan {m.label}, from step {m.step} ({m.time_s:g} s)" for m in marks]
    ordered = [states[k] for k in steps]
    return RunData(
        altitude_m=np.array([float(st.altitude) for st in ordered]),
        airspeed_m_s=np.array([float(st.airspeed) for st in ordered]),
        revisions=marks, estimates=estimates,
        label=label, kind=kind, path=run_dir or bag, scenario=scenario, strategy=strategy,
        steps=steps, time_s=np.array([float(states[k].time) for k in steps]),
        mass_kg=np.array([float(states[k].mass) for k in steps]),
        energy_mj=np.array([float(states[k].battery_energy) / J_PER_MJ for k in steps]),
        applied=StepSeries(edges, applied), setpoints=StepSeries(edges, setpoints),
        solver=solver, power_bounds_mw=(low, up), summary=summary, default_out=out,
        notes=notes)


#: How a recorded plan change is named when no summary says its amendment.
_CHANGE_LABELS = {"hold": "hold {:g} s", "cut": "cut {:g} s", "cruise_altitude":
                  "cruise altitude {:g} m", "cruise_airspeed": "cruise airspeed {:g} m/s"}


def _revision_marks(record: Any, states: dict[int, Any], plans: Sequence[Any],
                    revisions: Sequence[dict[str, Any]]) -> list[RevisionMark]:
    """Each revision after the first that the states carry, at its first step; labelled with
    its amendment (the summary's, else the recorded plan's change)."""
    flights = split_flights(record.states)
    first = revision_steps(flights[-1]) if flights else {}
    said = {int(r["revision"]): str(r["amendment"]) for r in revisions if r.get("accepted")}
    by_revision = {p.revision: p for p in plans}
    marks = []
    for rev, step in first.items():
        if rev == 0 or step not in states:
            continue
        what = said.get(rev)
        if what is None and rev in by_revision:
            c = by_revision[rev].changes[-1]
            what = _CHANGE_LABELS[c.kind].format(c.value) + f" at {c.start_s:g} s"
        marks.append(RevisionMark(rev, step, float(states[step].time),
                                  f"rev {rev}: {what or 'amended'}"))
    return marks


def _offline_marks(summary: dict[str, Any]) -> list[RevisionMark]:
    """The accepted revisions of a ``simulate --amend`` JSON's summary."""
    return [RevisionMark(int(r["revision"]), int(r["step"]), float(r["time_s"]),
                         f"rev {int(r['revision'])}: {r['amendment']}")
            for r in summary.get("revisions", []) if r.get("accepted")]


def _true_state_topic(bag: Path) -> str | None:
    """The bag's true-state topic (:data:`hybrid_em.names.TRUE_STATE_TOPIC` in any namespace),
    or None."""
    from rosbags.highlevel import AnyReader

    suffix = "/" + names.TRUE_STATE_TOPIC
    with AnyReader([bag]) as reader:
        found = sorted({c.topic for c in reader.connections
                        if c.topic.endswith(suffix) and c.msgtype == STATE_TYPE})
    return found[0] if found else None


def _true_states(bag: Path, topic: str | None) -> dict[int, Any]:
    """The plant's true states by step (the first of each) from the true-state ``topic``;
    empty without one."""
    from rosbags.highlevel import AnyReader

    out: dict[int, Any] = {}
    if topic is None:
        return out
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, _, raw in reader.messages(connections=conns):
            msg: Any = reader.deserialize(raw, conn.msgtype)
            out.setdefault(int(msg.step), msg)
    return out


def _estimates(diags: dict[int, Any], states: dict[int, Any], truth: dict[int, Any],
               plant: dict[str, Any]) -> EstimateSeries | None:
    """The estimates of the diagnostics that carry one (finite estimated energy), with the
    true state of each step where recorded and the plant's true factors where its summary
    gives them (``plant``: a disturbed flight's PlantSettings fields); None when none does."""
    nan = math.nan
    rows = [(k, r.msg) for k, r in sorted(diags.items())
            if math.isfinite(float(getattr(r.msg, "estimated_battery_energy", nan)))]
    if not rows:
        return None

    def col(field: str, scale: float = 1.0) -> np.ndarray:
        return np.array([float(getattr(m, field)) / scale for _, m in rows])

    steps = np.array([k for k, _ in rows], dtype=int)
    return EstimateSeries(
        step=steps,
        time_s=np.array([float(states[k].time) if k in states else nan for k in steps]),
        energy_mj=col("estimated_battery_energy", J_PER_MJ),
        energy_std_mj=col("estimated_battery_energy_std", J_PER_MJ),
        mass_kg=col("estimated_mass"), mass_std_kg=col("estimated_mass_std"),
        drag_factor=col("drag_factor"), drag_factor_std=col("drag_factor_std"),
        fuel_factor=col("fuel_map_factor"), fuel_factor_std=col("fuel_map_factor_std"),
        true_energy_mj=np.array([float(truth[k].battery_energy) / J_PER_MJ if k in truth
                                 else nan for k in steps]),
        true_mass_kg=np.array([float(truth[k].mass) if k in truth else nan for k in steps]),
        true_drag_factor=1.0 + float(plant["drag_error"]) if "drag_error" in plant else None,
        true_fuel_factor=(1.0 + float(plant["fuel_map_error"]) if "fuel_map_error" in plant
                          else None))


def _ranges(ks: Sequence[int]) -> str:
    """1, 2, 3, 7 -> '1-3, 7'."""
    parts: list[list[int]] = []
    for k in ks:
        if parts and k == parts[-1][1] + 1:
            parts[-1][1] = k
        else:
            parts.append([k, k])
    return ", ".join(str(a) if a == b else f"{a}-{b}" for a, b in parts)


def _bag_delta(times: np.ndarray, record: Any) -> float:
    """The sample interval of a bag without summary.json: the states' spacing, else the
    setpoints' plan spacing."""
    t = np.sort(times)
    if t.size > 1:
        return float(t[1] - t[0])
    if record.setpoints:
        return float(record.setpoints[0].msg.sample_interval)
    raise ReportError("one state and no setpoint: cannot tell the sample interval; "
                      "pass a run directory with its summary.json")


_CSV_FLOATS = ("time_s", "mass_kg", "energy_mj", "drive_power_mw", "battery_power_mw",
               "battery_output_power_mw", "gas_turbine_power_mw", "motor_power_mw",
               "generator_power_mw", "fuel_rate_kg_s", "solve_time_s", "predicted_fuel_kg")


def _offline_rows(path: Path) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The step records of a simulate CSV or JSON, and the JSON's summary ({} for a CSV)."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ReportError(f"{path}: {exc.strerror}") from None
    if path.suffix == ".json":
        try:
            doc = json.loads(text)
            rows, summary = list(doc["steps"]), dict(doc["summary"])
        except (ValueError, KeyError, TypeError) as exc:
            raise ReportError(f"{path}: not the JSON of 'hybrid-em simulate -o' "
                              f"({type(exc).__name__}: {exc})") from None
    else:
        rows, summary = list(csv.DictReader(text.splitlines())), {}
    if not rows:
        raise ReportError(f"{path}: no steps")
    missing = [c for c in (*_CSV_FLOATS, "step", "iterations", "status", "source", "fallback")
               if c not in rows[0]]
    if missing:
        raise ReportError(f"{path}: columns {', '.join(missing)} missing: not the output of "
                          "'hybrid-em simulate -o'")
    out = []
    for i, row in enumerate(rows):
        try:
            r: dict[str, Any] = {c: float(row[c]) for c in _CSV_FLOATS}
            r["step"], r["iterations"] = int(row["step"]), int(row["iterations"])
        except (TypeError, ValueError) as exc:
            raise ReportError(f"{path}: row {i + 1}: {exc}") from None
        r["fallback"] = str(row["fallback"]).lower() in ("true", "1")
        r["status"], r["source"] = str(row["status"]), str(row["source"])
        r["solver"] = str(row.get("solver", ""))
        out.append(r)
    return out, summary


def _offline_plan(scenario: Scenario, summary: dict[str, Any], path: Path) -> Scenario:
    """The scenario with the plan a ``simulate --amend`` JSON flew: its filed plan amended by
    the summary's ``plan_changes`` (none: the scenario's own plan)."""
    changes = summary.get("plan_changes")
    if not changes:
        return scenario
    plan = scenario.flight_plan
    try:
        made = tuple(PlanChange(**c) for c in changes)
        amended = dataclasses.replace(
            plan, changes=(*plan.changes, *made),
            duration_s=plan.duration_s + sum(c.length_change_s for c in made))
        FlightProfile(amended)
    except (TypeError, ValueError) as exc:
        raise ReportError(f"{path}: summary.plan_changes: not a flown plan's changes "
                          f"({exc})") from None
    return scenario.replace(flight_plan=amended)


def _load_offline(path: Path, *, params: str | None, architecture: str | None) -> RunData:
    rows, summary_in = _offline_rows(path)
    times = np.array([r["time_s"] for r in rows])
    if any(r["step"] != i for i, r in enumerate(rows)):
        raise ReportError(f"{path}: steps are not 0, 1, 2, ... in order")
    # The parallel plant never runs a generator; the series one always does (it carries the
    # drive power the battery does not).
    inferred = "series" if any(r["generator_power_mw"] != 0.0 for r in rows) else "parallel"
    arch = architecture or summary_in.get("architecture") or inferred
    if arch not in tuple(ARCHITECTURES.values()):
        raise ReportError(f"{path}: architecture {arch!r}: must be parallel or series")
    delta = float(summary_in.get("sample_interval_s") or
                  (times[1] - times[0] if times.size > 1 else 0.0) or math.nan)
    if not math.isfinite(delta):
        raise ReportError(f"{path}: one step and no summary: cannot tell the sample interval")
    set_name = params or (summary_in.get("scenario") if summary_in.get("scenario")
                          in PARAMETER_SETS else None) or "paper"
    scenario = _offline_plan(_scenario(set_name, arch, delta, path), summary_in, path)
    mission = Mission(scenario)
    _check_delta(scenario, times, np.arange(times.size), path)
    if len(rows) != mission.n_steps:
        raise ReportError(f"{path}: {len(rows)} steps, but the scenario ({set_name}, delta "
                          f"{delta:g} s) flies {mission.n_steps}")
    last = rows[-1]
    if summary_in:
        final_mass = float(summary_in["final_mass_kg"])
        final_energy = float(summary_in["final_energy_mj"])
    else:
        final_mass = last["mass_kg"] - scenario.aircraft.n_systems * delta * last["fuel_rate_kg_s"]
        final_energy = last["energy_mj"] - delta * last["battery_power_mw"]
    mass = np.array([r["mass_kg"] for r in rows] + [final_mass])
    energy = np.array([r["energy_mj"] for r in rows] + [final_energy])
    edges = np.append(times, times[-1] + delta)
    col = {"P_drv": "drive_power_mw", "P_em": "motor_power_mw", "P_gt": "gas_turbine_power_mw",
           "P_gen": "generator_power_mw", "P_b": "battery_power_mw",
           "P_c": "battery_output_power_mw"}
    applied = {name: np.array([r[c] for r in rows]) for name, c in col.items()}
    applied["P_el"] = applied["P_c"] + applied["P_gen"]
    flown = [FlownStep(r["step"], r["mass_kg"], r["energy_mj"], r["battery_power_mw"])
             for r in rows]
    bounds = [mission.program_at(f.step, f.mass_kg, f.energy_mj).bounds for f in flown]
    low = np.array([float(b.battery_power_low_mw[0]) for b in bounds])
    up = np.array([float(b.battery_power_up_mw[0]) for b in bounds])
    margins = flight_margins(mission, energy, flown)
    solvers = sorted({r["solver"] for r in rows if r["solver"]})
    # A CSV has no strategy column (constant_mass solves with admm): a strategy the file is
    # named after wins over its solver column.
    padded = "_" + re.sub(r"[-.]", "_", path.stem) + "_"
    named = [t for t in STRATEGIES if f"_{t}_" in padded]
    strategy = str(summary_in.get("strategy") or (named[0] if named else "")
                   or "/".join(solvers) or "?")
    iters = [r["iterations"] for r in rows]
    times_s = [r["solve_time_s"] for r in rows]
    summary = {
        "steps_flown": len(rows), "final_state_recorded": bool(summary_in),
        "final_time_s": float(edges[-1]),
        "initial_mass_kg": scenario.aircraft.initial_mass_kg, "final_mass_kg": final_mass,
        "fuel_burnt_kg": scenario.aircraft.initial_mass_kg - final_mass,
        "final_battery_energy_mj": final_energy,
        "min_energy_margin_mj": margins.min_energy_margin_mj,
        "min_battery_power_margin_mw": margins.min_power_margin_mw,
        "solves": len(rows), "solver_iterations_total": int(sum(iters)),
        "solver_iterations_max": int(max(iters)), "solve_time_total_s": float(sum(times_s)),
        "fallbacks": int(sum(r["fallback"] for r in rows)), "params_set": set_name,
    }
    notes = [f"scenario: {set_name}, {arch}, delta {delta:g} s; the profile drawn is the plan's"]
    if not summary_in:
        notes.append("final state rebuilt from the last step (a CSV does not hold it)")

    planned = FlightProfile(scenario.flight_plan)
    return RunData(
        altitude_m=np.asarray(planned.altitude_m(edges), dtype=float),
        airspeed_m_s=np.asarray(planned.airspeed_m_s(edges), dtype=float),
        revisions=_offline_marks(summary_in),
        label=path.stem, kind=path.suffix.lstrip("."), path=path, scenario=scenario,
        strategy=strategy, steps=np.arange(len(rows) + 1), time_s=edges, mass_kg=mass,
        energy_mj=energy, applied=StepSeries(edges, applied), setpoints=None,
        solver=SolverSteps(
            step=np.array([r["step"] for r in rows], dtype=int),
            iterations=np.array(iters, dtype=int), solve_time_s=np.array(times_s),
            status=[r["status"] for r in rows], source=[r["source"] for r in rows],
            fallback=np.array([r["fallback"] for r in rows], dtype=bool)),
        power_bounds_mw=(low, up), summary=summary, default_out=path.resolve().parent / "report",
        notes=notes)
