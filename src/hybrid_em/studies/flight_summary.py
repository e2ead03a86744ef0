"""The figures of a recorded flight, from its rosbag2 bag alone (no ROS needed).

A flight's bag holds the plant's AircraftStates, the energy manager's setpoints and solver
diagnostics, each with the time the recorder received it. :func:`read_bag` reads them with
rosbags (a pure-Python library, imported only there); :func:`summarise_flight` turns them into
the summary of ``make flight``: fuel, final energy, the constraint margins (the core's
:func:`hybrid_em.studies.margins.flight_margins`), solver effort, message counts, bag size and
the per-step latency from a state to its setpoint.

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
from ..params import Scenario
from ..result import PlanSource, SolverStatus
from .margins import FlownStep, flight_margins

J_PER_MJ = 1e6
W_PER_MW = 1e6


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
             typestore: Any = None) -> FlightRecord:
    """Read a flight's bag with rosbags' AnyReader (``typestore``: the store to decode with,
    e.g. the Jazzy store with hybrid_em_msgs registered; None: the bag's own definitions)."""
    from rosbags.highlevel import AnyReader

    record = FlightRecord()
    roles = {state_topic: record.states, setpoint_topic: record.setpoints,
             diagnostics_topic: record.diagnostics}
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
        counts.update(r.message_counts)
        out.size_bytes += r.size_bytes
    for items in (out.states, out.setpoints, out.diagnostics):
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


def _after(items: Iterable[Received], t_ns: int) -> list[Received]:
    return [r for r in items if r.receive_ns >= t_ns]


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
    :func:`apply_plant_account`)."""
    flights = split_flights(record.states)
    if not flights and allow_empty:
        return _nothing_recorded(scenario, record)
    if not flights:
        raise FlightRecordError("no AircraftState recorded: nothing to summarise")
    start_ns = flights[-1][0].receive_ns
    received = first_by_step(flights[-1])
    setpoints = _after(record.setpoints, start_ns)
    states = {k: r.msg for k, r in received.items()}
    diagnostics = [r.msg for r in first_by_step(_after(record.diagnostics, start_ns)).values()]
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


#: Start of the plant_sim log line with its account of the flight (plant_sim.node's).
ACCOUNT_PREFIX = "flight account: "


def read_account(log_path: Path) -> dict[str, Any] | None:
    """The plant's own account of its flight (its stepper's summary, logged as one JSON line
    with the final state) from its log; None if it logged none (it did not finish)."""
    import json

    try:
        text = Path(log_path).read_text(encoding="utf-8", errors="replace")
    except OSError:
        return None
    found = None
    for line in text.splitlines():
        at = line.find(ACCOUNT_PREFIX)
        if at >= 0:
            try:
                found = json.loads(line[at + len(ACCOUNT_PREFIX):])
            except ValueError:
                continue
    return found if isinstance(found, dict) else None


def apply_plant_account(summary: dict[str, Any], account: dict[str, Any] | None,
                        initial_mass_kg: float) -> dict[str, Any]:
    """The flight's outcome from what the plant flew: ``summary`` (of the bag) with the
    plant's ``account`` (:func:`read_account`) as ``plant``, the steps flown on setpoints,
    held plans and the safe default from the plant's counters, and, when the bag lacks the
    final state, the outcome (steps, fuel, final mass and energy) from the plant, with
    ``outcome_from`` saying which. ``record_complete``: the bag holds every state of the flight
    the plant flew (``missing_steps`` names the others)."""
    out = dict(summary)
    out["outcome_from"] = "bag"
    if account is None:
        out["record_complete"] = bool(summary["states_complete"])
        return out
    out["plant"] = account
    steps = int(account["steps"])
    out["steps_flown_on"] = {"setpoint": int(account["setpoints_applied"]),
                             "held": int(account["held"]), "idle": int(account["idle"])}
    recorded = set(range(int(summary["steps_flown"]) + 1)) - set(summary["missing_steps"])
    out["missing_steps"] = [k for k in range(steps + 1) if k not in recorded]
    out["record_complete"] = bool(account["final"]) and not out["missing_steps"]
    if not (summary["final_state_recorded"] and int(summary["steps_flown"]) == steps):
        out["outcome_from"] = "plant"
        out.update({"steps_flown": steps, "final_time_s": float(account["time_s"]),
                    "initial_mass_kg": float(initial_mass_kg),
                    "final_mass_kg": float(account["final_mass_kg"]),
                    "fuel_burnt_kg": float(account["fuel_burnt_kg"]),
                    "final_battery_energy_mj": float(account["final_energy_mj"]),
                    "final_battery_energy_j": float(account["final_energy_mj"]) * J_PER_MJ})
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


def timeline(record: FlightRecord, facts: dict[str, Any]) -> dict[str, Any]:
    """The flight's timeline (s since the launch): the launcher's facts (``ready_s``,
    ``plant_started_s``, ``plant_ready_s``, ``phases_s``) and, from the bag's receive times,
    the first state, the first setpoint and the recorded final state."""
    launch = facts["launch_time_ns"]
    # The launch's flight: a restarted plant's later one starts again at step 0.
    flights = split_flights(record.states)
    launched = flights[0] if flights else []
    first = first_by_step(launched)
    out: dict[str, Any] = {k: facts[k] for k in ("launch_time_ns", "ready_s", "plant_started_s",
                                                 "plant_ready_s")}
    out["phases"] = dict(facts.get("phases_s", {}))
    if first:
        k0 = min(first)
        ending = first_by_step(flights[-1])  # the flight that ended (the last one)
        out["first_state_s"] = (first[k0].receive_ns - launch) * 1e-9
        answers = first_by_step(_after(record.setpoints, first[k0].receive_ns))
        if answers:
            out["first_setpoint_s"] = (next(iter(answers.values())).receive_ns - launch) * 1e-9
        out["final_state_s"] = (ending[max(ending)].receive_ns - launch) * 1e-9
        # The first state went out once, to a graph already complete: the energy manager
        # answered that copy (else the plant re-publishes it) and the probe saw the plant's
        # endpoints before it arrived.
        # Copies re-sent before the next step (a restarted recorder's bag holds the flight
        # again from the publishers' history, later: not re-sent copies).
        later = [r.receive_ns for r in launched if int(r.msg.step) > k0]
        copies = sum(1 for r in launched if int(r.msg.step) == k0
                     and r.receive_ns < min(later, default=r.receive_ns + 1))
        out["ready_before_first_state"] = bool(
            copies == 1 and facts["plant_ready_s"] <= out["first_state_s"])
    else:
        out["ready_before_first_state"] = False
    return out


def format_phases(phases: dict[str, float]) -> list[str]:
    """The start-up phases (``<process>.<phase>`` -> s since the launch) as one line per
    process, its phases in time order: ``process: phase t, phase t, ...``."""
    by_process: dict[str, list[tuple[float, str]]] = {}
    for key, t in sorted(phases.items(), key=lambda kv: kv[1]):
        process, _, phase = key.partition(".")
        by_process.setdefault(process, []).append((t, phase))
    return [f"{process}: " + ", ".join(f"{phase} {t:.2f}" for t, phase in items)
            for process, items in by_process.items()]


def _margin(value: float | None, unit: str, tol: float) -> str:
    if value is None:
        return "n/a"
    verdict = "within bounds" if value >= -tol else "BOUND VIOLATED"
    # A margin within the tolerance is the optimum sitting on its bound: print it as 0.
    shown = 0.0 if abs(value) <= tol else value
    return f"{shown:.6g} {unit} ({verdict})"


def _ms(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.2f} ms"


def format_summary(s: dict[str, Any]) -> str:
    """The summary as a few human-readable lines."""
    lat = s["latency_state_to_setpoint"]
    tl = s["timeline_s"]
    lines = [
        f"flight {s['name']}: {s['architecture']}, {s['params_set']}, "
        f"delta {s['sample_interval_s']:g} s, {s['steps_flown']} steps "
        f"(final state {'recorded' if s['final_state_recorded'] else 'MISSING'})"
        + ("; outcome from the plant's account" if s.get("outcome_from") == "plant" else ""),
        f"  fuel burnt          {s['fuel_burnt_kg']:.3f} kg"
        + (f"  (offline {s['offline_fuel_burnt_kg']:.3f} kg, "
           f"{100 * s['fuel_vs_offline_rel']:+.4f} %)" if "offline_fuel_burnt_kg" in s else ""),
        f"  final battery       {s['final_battery_energy_mj']:.3f} MJ per system",
        f"  min energy margin   {_margin(s['min_energy_margin_mj'], 'MJ', 1e-9)}, "
        f"E in [{s['energy_bounds_j'][0] / 1e6:g}, {s['energy_bounds_j'][1] / 1e6:g}] MJ",
        f"  min power margin    {_margin(s['min_battery_power_margin_mw'], 'MW', 1e-9)}, "
        "battery power bounds",
        f"  solver              {s['solves']} solves, {s['solver_iterations_total']} iterations "
        f"(max {s['solver_iterations_max']}), {s['solve_time_total_s']:.2f} s "
        f"(max {s['solve_time_max_s']:.3f} s), {s['fallbacks']} fallbacks; statuses "
        + ", ".join(f"{k} {n}" for k, n in s["solver_status_counts"].items()),
        f"  state -> setpoint   p50 {_ms(lat['p50_ms'])}, p90 {_ms(lat['p90_ms'])}, "
        f"max {_ms(lat['max_ms'])} over {lat['count']} steps (recorder receive times)",
        f"  bag                 {s['bag']} ({s['bag_size_bytes'] / 1024:.1f} KiB)",
    ]
    lines += [f"    {topic:32s} {n:6d}" for topic, n in s["message_counts"].items()]
    on = s.get("steps_flown_on")
    if on is not None and (on["held"] or on["idle"]):
        lines.append(f"  steps flown on      setpoint {on['setpoint']}, held plan {on['held']}, "
                     f"safe default (idle) {on['idle']}; plan sources {s['plan_source_counts']}")
    if s.get("missing_steps"):
        lines.append(f"  RECORD INCOMPLETE   the bag lacks the states of steps "
                     f"{_ranges(s['missing_steps'])}")
    elif s.get("record_complete") is False:
        lines.append("  RECORD INCOMPLETE   the bag lacks the final state")
    if s.get("flights_recorded", 1) > 1:
        lines.append(f"  plant restarted     {s['flights_recorded']} flights recorded; the last "
                     "one (from step 0) is summarised")
    if "faults" in s:
        lines += format_faults(s["faults"])
    if "final_state_s" in tl:
        lines.append(
            f"  launch -> final     {tl['final_state_s']:.2f} s wall (up {tl['ready_s']:.2f} s, "
            f"plant released {tl['plant_started_s']:.2f} s, first state "
            f"{tl['first_state_s']:.2f} s, first setpoint "
            f"{tl.get('first_setpoint_s', math.nan):.2f} s after launch)")
    for i, line in enumerate(format_phases(tl.get("phases", {}))):
        lines.append(f"  {'start-up (s)' if i == 0 else '':20s}{line}")
    if not s["ready_before_first_state"]:
        lines.append("  WARNING             the first state went out before the graph was "
                     "complete (re-sent, or before the probe saw the plant): raise start_delay_s")
    lines.append(f"  wall time           {s['wall_time_s']:.1f} s "
                 f"(flight {s['flight_wall_time_s']:.1f} s), ROS_DOMAIN_ID {s['ros_domain_id']}"
                 f", energy manager {s['lifecycle']}")
    return "\n".join(lines)


def _ranges(steps: Sequence[int]) -> str:
    """[0, 1, 2, 5, 7, 8] -> '0-2, 5, 7-8'."""
    parts: list[tuple[int, int]] = []
    for k in sorted(steps):
        if parts and parts[-1][1] == k - 1:
            parts[-1] = (parts[-1][0], k)
        else:
            parts.append((k, k))
    return ", ".join(f"{a}" if a == b else f"{a}-{b}" for a, b in parts)


def format_faults(f: dict[str, Any]) -> list[str]:
    """The summary's ``faults`` as lines: each kill as it happened, each link's counts."""
    lines = [f"  faults              {' '.join(f['plan'])} (seed {f['seed']})"]
    for k in f["kills"]:
        if not k["fired"]:
            lines.append(f"    kill {k['node']}@{k['step']}: not fired (step not reached)")
            continue
        back = "not restarted" if k["restarted_at_s"] is None \
            else f"restarted at {k['restarted_at_s']:.2f} s"
        lines.append(f"    kill {k['node']} at step {k['killed_at_step']} "
                     f"({k['killed_at_s']:.2f} s), {back}")
    for link in f["links"]:
        lines.append(f"    {link['topic']}: {link['received']} received, {link['dropped']} "
                     f"dropped, {link['delayed']} delayed {link['delay_ms']:g} ms")
    return lines
