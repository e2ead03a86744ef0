"""The figures of a recorded flight, from its rosbag2 bag alone (no ROS needed).

A flight's bag holds the plant's AircraftStates, the energy manager's setpoints and solver
diagnostics, each with the time the recorder received it, and every revision of the served
GuidanceProfile (:func:`plan_from_profile` rebuilds its FlightPlan; :func:`amended_summary` adds
the revisions of a flight whose plan was amended, the clairvoyant flight and the regret).
:func:`read_bag` reads them with rosbags (a pure-Python library, imported only there);
:func:`summarise_flight` turns them into the summary of ``make flight``: fuel, final energy,
the constraint margins (the core's :func:`hybrid_em.studies.margins.flight_margins`), solver
effort, message counts, bag size and the per-step latency from a state to its setpoint.

Messages are used by attribute (``msg.step``, ``msg.battery_energy``, ...) in the units of
hybrid_em_msgs (SI: kg, J, W, s), so rosbags' decoded messages, rclpy's and plain test objects
all work.

A fault flight (``flight --kill/--drop/--delay``) may leave several bags (a restarted recorder
writes a new one: :func:`merge_records`) and several flights in one bag (a restarted plant
starts again at step 0: :func:`split_flights`; the last flight is summarised). Its summary says
how each step was flown (:func:`step_sources`): on the energy manager's setpoint, on a held
plan or on the safe default, from the diagnostics' ``source`` and from the plant's behaviour.

Latency: the time from the recorder receiving the first copy of state k to it receiving the
first setpoint answering step k. The headers cannot give it: they carry simulated time (the
state is stamped with the mission time, the setpoint with the energy manager's /clock time),
which does not advance while the plant waits. The receive times are taken by one process on
one clock, so no clock offset enters; they include the solve and both DDS hops, plus the
recorder's own delivery delay for each message (which is common to both and mostly cancels).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..mission import Mission
from ..params import FlightPlan, PlanChange, PlanChangeKind, Scenario
from ..result import PlanSource, SolverStatus
from ..units import J_PER_MJ, W_PER_MW
from .margins import FlownStep, flight_margins


class FlightRecordError(ValueError):
    """A bag that cannot be summarised (nothing recorded, a missing topic)."""


@dataclass(frozen=True)
class Received:
    """A message as recorded: the recorder's receive time and the decoded message."""

    receive_ns: int
    """Wall time the recorder received it (ns since the epoch; the bag's timestamp)."""
    msg: Any


@dataclass
class FlightRecord:
    """What a flight's bag holds, by role."""

    states: list[Received] = field(default_factory=list)
    setpoints: list[Received] = field(default_factory=list)
    diagnostics: list[Received] = field(default_factory=list)
    profiles: list[Received] = field(default_factory=list)
    """The served GuidanceProfiles (one per revision of the plan), when read."""
    message_counts: dict[str, int] = field(default_factory=dict)
    """Messages per topic, every recorded topic (re-sent copies included)."""
    size_bytes: int = 0
    """Size of the bag directory on disk."""


@dataclass(frozen=True)
class Percentiles:
    """p50, p90 and max of a sample (s); NaN for an empty one."""

    count: int
    p50_s: float
    p90_s: float
    max_s: float

    @classmethod
    def of(cls, values: Sequence[float]) -> Percentiles:
        if not values:
            return cls(0, math.nan, math.nan, math.nan)
        a = np.asarray(values, dtype=float)
        return cls(len(a), float(np.percentile(a, 50)), float(np.percentile(a, 90)),
                   float(a.max()))

    def as_ms(self) -> dict[str, Any]:
        """For summary.json: milliseconds, None where undefined."""
        def ms(x: float) -> float | None:
            return None if math.isnan(x) else 1e3 * x

        return {"count": self.count, "p50_ms": ms(self.p50_s), "p90_ms": ms(self.p90_s),
                "max_ms": ms(self.max_s)}


def read_bag(bag_dir: Path, *, state_topic: str, setpoint_topic: str, diagnostics_topic: str,
             typestore: Any = None, profile_topic: str | None = None) -> FlightRecord:
    """Read a flight's bag with rosbags' AnyReader (``typestore``: the store to decode with,
    e.g. the Jazzy store with hybrid_em_msgs registered; None: the bag's own definitions);
    ``profile_topic``: also the served profiles."""
    from rosbags.highlevel import AnyReader

    record = FlightRecord()
    roles = {state_topic: record.states, setpoint_topic: record.setpoints,
             diagnostics_topic: record.diagnostics}
    if profile_topic is not None:
        roles[profile_topic] = record.profiles
    counts: Counter[str] = Counter()
    with AnyReader([Path(bag_dir)], default_typestore=typestore) as reader:
        for conn, stamp_ns, raw in reader.messages():
            counts[conn.topic] += 1
            into = roles.get(conn.topic)
            if into is not None:
                into.append(Received(int(stamp_ns), reader.deserialize(raw, conn.msgtype)))
    record.message_counts = dict(sorted(counts.items()))
    record.size_bytes = sum(p.stat().st_size for p in Path(bag_dir).rglob("*") if p.is_file())
    return record


def merge_records(records: Sequence[FlightRecord]) -> FlightRecord:
    """One record of several bags of a flight (a restarted recorder's new bag, say)."""
    out = FlightRecord()
    counts: Counter[str] = Counter()
    for r in records:
        out.states += r.states
        out.setpoints += r.setpoints
        out.diagnostics += r.diagnostics
        out.profiles += r.profiles
        counts.update(r.message_counts)
        out.size_bytes += r.size_bytes
    for items in (out.states, out.setpoints, out.diagnostics, out.profiles):
        items.sort(key=lambda r: r.receive_ns)
    out.message_counts = dict(sorted(counts.items()))
    return out


def split_flights(states: Iterable[Received]) -> list[list[Received]]:
    """The states of each flight in a record, in receive order. A state marked with its
    flight (``flight_id`` not 0) belongs to that flight, wherever it is in the record (a
    restarted recorder's bag holds the flight so far again, from the publishers' history);
    among unmarked states the step never decreases within one flight (re-sent copies repeat
    it), so a lower step starts a new flight (a restarted plant)."""
    flights: list[list[Received]] = []
    by_id: dict[int, list[Received]] = {}
    last = -1
    for r in sorted(states, key=lambda r: r.receive_ns):
        step, flight_id = int(r.msg.step), int(getattr(r.msg, "flight_id", 0))
        if flight_id:
            if flight_id not in by_id:
                by_id[flight_id] = []
                flights.append(by_id[flight_id])
            by_id[flight_id].append(r)
            continue
        if not flights or step < last or flights[-1] in by_id.values():
            flights.append([])
        flights[-1].append(r)
        last = step
    return flights


def answering(items: Iterable[Received], flight: Sequence[Received]) -> list[Received]:
    """The setpoints or diagnostics that answer ``flight``'s states: those marked with its
    ``flight_id`` when its states are marked, else those received after its first state. Not
    by receive time when marked: the recorder's readers are independent, so it may take a
    state's answer before the state."""
    if not flight:
        return []
    flight_id = int(getattr(flight[0].msg, "flight_id", 0))
    if flight_id:
        return [r for r in items if int(getattr(r.msg, "flight_id", 0)) == flight_id]
    start_ns = flight[0].receive_ns
    return [r for r in items if r.receive_ns >= start_ns]


#: Relative and absolute tolerance (W) of "the plant flew this setpoint's battery power".
FLOWN_RTOL, FLOWN_ATOL_W = 1e-6, 1e-3


def step_sources(states: dict[int, Received], setpoints: Iterable[Received]) -> dict[str, int]:
    """How each flown step k (states k and k+1 recorded) was flown, from the plant's behaviour
    (state k+1 reports the battery power flown over step k): 'setpoint' when a setpoint for k
    was recorded and the plant flew its battery power; otherwise 'idle' when the battery was
    idle, 'held' when it flew another (the last valid) setpoint. Steps without an
    energy-manager setpoint are 'held' + 'idle'. Receive times are not compared: the recorder
    may take a state k+1 before the setpoint k that caused it (its readers are independent)."""
    answers = first_by_step(setpoints)
    out = {"setpoint": 0, "held": 0, "idle": 0}
    for k, s in states.items():
        nxt = states.get(k + 1)
        if nxt is None or bool(s.msg.final):
            continue
        flown = float(nxt.msg.battery_power)
        a = answers.get(k)
        if a is not None and math.isclose(
                flown, float(a.msg.battery_power), rel_tol=FLOWN_RTOL, abs_tol=FLOWN_ATOL_W):
            out["setpoint"] += 1
        elif abs(flown) <= FLOWN_ATOL_W:
            out["idle"] += 1
        else:
            out["held"] += 1
    return out


def first_by_step(items: Iterable[Received]) -> dict[int, Received]:
    """The first message received for each step (re-sent copies dropped), in step order."""
    first: dict[int, Received] = {}
    for r in sorted(items, key=lambda r: r.receive_ns):
        first.setdefault(int(r.msg.step), r)
    return dict(sorted(first.items()))


def latencies_s(states: Iterable[Received], setpoints: Iterable[Received]) -> list[float]:
    """Per answered step: first setpoint for step k received minus first state k received (s).

    The final state asks for nothing and is skipped; a step without a setpoint is left out.
    The recorder's readers are independent, so a step whose setpoint it took before its state
    has a latency below 0 (the two within the executor's turn).
    """
    answers = first_by_step(setpoints)
    out = []
    for k, s in first_by_step(states).items():
        if bool(s.msg.final) or k not in answers:
            continue
        out.append((answers[k].receive_ns - s.receive_ns) * 1e-9)
    return out


def flown_steps(states: dict[int, Any]) -> list[FlownStep]:
    """The steps whose start and end states were both recorded: the battery power applied over
    step k is the one reported with state k+1 (the plant reports what it flew)."""
    steps = []
    for k, s in states.items():
        nxt = states.get(k + 1)
        if nxt is None or bool(s.final):
            continue
        steps.append(FlownStep(k, float(s.mass), float(s.battery_energy) / J_PER_MJ,
                               float(nxt.battery_power) / W_PER_MW))
    return steps


def summarise_flight(scenario: Scenario, record: FlightRecord, allow_empty: bool = False
                     ) -> dict[str, Any]:
    """The summary figures of a recorded flight (JSON-ready); of its last flight, when the
    record holds several (a restarted plant). A record without any state is a
    FlightRecordError, unless ``allow_empty`` (the outcome then comes from elsewhere:
    the plant's own account of the flight, which the launcher reads)."""
    flights = split_flights(record.states)
    if not flights and allow_empty:
        return _nothing_recorded(scenario, record)
    if not flights:
        raise FlightRecordError("no AircraftState recorded: nothing to summarise")
    received = first_by_step(flights[-1])
    setpoints = answering(record.setpoints, flights[-1])
    states = {k: r.msg for k, r in received.items()}
    diagnostics = [r.msg for r in first_by_step(answering(record.diagnostics,
                                                          flights[-1])).values()]
    mission = Mission(scenario)
    steps = [s for s in flown_steps(states) if s.step < mission.n_steps]
    margins = flight_margins(mission, (float(s.battery_energy) / J_PER_MJ
                                       for s in states.values()), steps)
    first, last = next(iter(states.values())), states[max(states)]
    initial_mass = float(first.mass) if int(first.step) == 0 \
        else scenario.aircraft.initial_mass_kg
    iters = [int(d.iterations) for d in diagnostics]
    times = [float(d.solve_time) for d in diagnostics]
    e_lo, e_up = (x * J_PER_MJ for x in scenario.battery.energy_bounds_mj)
    e_margin = margins.min_energy_margin_mj
    p_margin = margins.min_power_margin_mw if math.isfinite(margins.min_power_margin_mw) \
        else None
    latency = Percentiles.of(latencies_s(flights[-1], setpoints))
    sources = Counter(PlanSource(int(d.source)).name.lower() for d in diagnostics)
    return {
        "steps_flown": int(last.step),
        "final_state_recorded": bool(last.final),
        "states_complete": bool(last.final) and list(states) == list(range(int(last.step) + 1)),
        "missing_steps": [k for k in range(int(last.step) + 1) if k not in states],
        "final_time_s": float(last.time),
        "initial_mass_kg": initial_mass,
        "final_mass_kg": float(last.mass),
        "fuel_burnt_kg": float(initial_mass - float(last.mass)),
        "final_battery_energy_j": float(last.battery_energy),
        "final_battery_energy_mj": float(last.battery_energy) / J_PER_MJ,
        "min_energy_margin_j": e_margin * J_PER_MJ,
        "min_energy_margin_mj": e_margin,
        "energy_bounds_j": [e_lo, e_up],
        "min_battery_power_margin_w": None if p_margin is None else p_margin * W_PER_MW,
        "min_battery_power_margin_mw": p_margin,
        "solves": len(diagnostics),
        "solver_iterations_total": int(sum(iters)),
        "solver_iterations_max": int(max(iters, default=0)),
        "solve_time_total_s": float(sum(times)),
        "solve_time_max_s": float(max(times, default=0.0)),
        "fallbacks": int(sum(bool(d.fallback) for d in diagnostics)),
        "solver_status_counts": dict(Counter(SolverStatus(int(d.status)).label
                                             for d in diagnostics)),
        "plan_source_counts": dict(sorted(sources.items())),
        "steps_flown_on": step_sources(received, setpoints),
        "flights_recorded": len(flights),
        "latency_state_to_setpoint": latency.as_ms(),
        "message_counts": dict(record.message_counts),
        "bag_size_bytes": int(record.size_bytes),
    }


#: PlanChange.kind codes of hybrid_em_msgs (HOLD=0, CRUISE_ALTITUDE=1, CRUISE_AIRSPEED=2, CUT=3).
CHANGE_KINDS: tuple[PlanChangeKind, ...] = ("hold", "cruise_altitude", "cruise_airspeed", "cut")


def plan_from_profile(msg: Any) -> FlightPlan:
    """The FlightPlan a recorded GuidanceProfile defines (its id, waypoints as filed and
    changes); FlightRecordError naming the field when it defines none."""
    if not str(msg.plan_id):
        raise FlightRecordError("GuidanceProfile.plan_id='': no flight plan defined")
    try:
        changes = tuple(PlanChange(CHANGE_KINDS[int(c.kind)], float(c.start_time),
                                   float(c.value), float(c.rate)) for c in msg.changes)
        plan = FlightPlan(
            duration_s=float(msg.duration), plan_id=str(msg.plan_id), changes=changes,
            speed_waypoints=tuple(zip(map(float, msg.speed_waypoint_time),
                                      map(float, msg.speed_waypoint_value), strict=True)),
            altitude_waypoints=tuple(zip(map(float, msg.altitude_waypoint_time),
                                         map(float, msg.altitude_waypoint_value), strict=True)))
    except (ValueError, IndexError) as exc:
        raise FlightRecordError(f"GuidanceProfile: {exc}") from None
    if plan.revision != int(msg.revision):
        raise FlightRecordError(f"GuidanceProfile.revision={int(msg.revision)}: must be the "
                                f"number of its changes ({plan.revision})")
    return plan


def recorded_plans(record: FlightRecord) -> list[FlightPlan]:
    """Every revision of the plan the bag holds, in the order of revision (one each)."""
    plans: dict[int, FlightPlan] = {}
    for r in record.profiles:
        plan = plan_from_profile(r.msg)
        plans.setdefault(plan.revision, plan)
    return [plans[k] for k in sorted(plans)]


def revision_steps(states: Iterable[Received]) -> dict[int, int]:
    """Per plan revision the states carry, the first step flown on it."""
    out: dict[int, int] = {}
    for k, r in first_by_step(states).items():
        out.setdefault(int(getattr(r.msg, "plan_revision", 0)), k)
    return dict(sorted(out.items()))


def amended_summary(scenario: Scenario, record: FlightRecord, revisions: Sequence[Any],
                    fuel_kg: float, strategy: str, not_reached: Sequence[str] = ()
                    ) -> dict[str, Any]:
    """The figures of a flight whose plan was amended: ``scenario`` on its final plan,
    ``revisions`` what became of each amendment (RevisionRecords or their dicts), the plan's
    revisions in the bag and the step each took effect at in the recorded states, and, when the
    plan changed, ``clairvoyant_fuel_kg`` (``strategy`` flown on the final plan known from
    take-off, :func:`hybrid_em.studies.regret.clairvoyant_of`) and ``regret_pct``."""
    from dataclasses import asdict

    plan = scenario.flight_plan
    out: dict[str, Any] = {
        "plan_id": plan.plan_id, "plan_revision": plan.revision,
        "mission_length_s": plan.duration_s,
        "revisions": [dict(r) if isinstance(r, dict) else asdict(r) for r in revisions],
        "amendments_not_reached": list(not_reached),
        "profile_revisions_recorded": [p.revision for p in recorded_plans(record)],
        "revision_steps_recorded": {str(k): v for k, v in
                                    revision_steps(split_flights(record.states)[-1]
                                                   if record.states else []).items()},
    }
    if plan.revision:
        from .regret import clairvoyant_of

        out.update(clairvoyant_of(scenario, strategy, fuel_kg))
    return out


def _nothing_recorded(scenario: Scenario, record: FlightRecord) -> dict[str, Any]:
    """The summary's keys for a record without a state: nothing flown as far as the bag
    tells (``steps_flown`` -1, no margins, no solves)."""
    e_lo, e_up = (x * J_PER_MJ for x in scenario.battery.energy_bounds_mj)
    mass = scenario.aircraft.initial_mass_kg
    return {
        "steps_flown": -1, "final_state_recorded": False, "states_complete": False,
        "missing_steps": [], "final_time_s": math.nan, "initial_mass_kg": mass,
        "final_mass_kg": math.nan, "fuel_burnt_kg": math.nan,
        "final_battery_energy_j": math.nan, "final_battery_energy_mj": math.nan,
        "min_energy_margin_j": None, "min_energy_margin_mj": None,
        "energy_bounds_j": [e_lo, e_up], "min_battery_power_margin_w": None,
        "min_battery_power_margin_mw": None, "solves": len(record.diagnostics),
        "solver_iterations_total": 0, "solver_iterations_max": 0, "solve_time_total_s": 0.0,
        "solve_time_max_s": 0.0, "fallbacks": 0, "solver_status_counts": {},
        "plan_source_counts": {}, "steps_flown_on": {"setpoint": 0, "held": 0, "idle": 0},
        "flights_recorded": 0, "latency_state_to_setpoint": Percentiles.of([]).as_ms(),
        "message_counts": dict(record.message_counts), "bag_size_bytes": int(record.size_bytes),
    }
