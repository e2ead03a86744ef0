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
from ..result import SolverStatus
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


def summarise_flight(scenario: Scenario, record: FlightRecord) -> dict[str, Any]:
    """The summary figures of a recorded flight (JSON-ready)."""
    states = {k: r.msg for k, r in first_by_step(record.states).items()}
    if not states:
        raise FlightRecordError("no AircraftState recorded: nothing to summarise")
    diagnostics = [r.msg for r in first_by_step(record.diagnostics).values()]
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
    latency = Percentiles.of(latencies_s(record.states, record.setpoints))
    return {
        "steps_flown": int(last.step),
        "final_state_recorded": bool(last.final),
        "states_complete": list(states) == list(range(int(last.step) + 1)),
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
        "latency_state_to_setpoint": latency.as_ms(),
        "message_counts": dict(record.message_counts),
        "bag_size_bytes": int(record.size_bytes),
    }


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
        f"(final state {'recorded' if s['final_state_recorded'] else 'MISSING'})",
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
        f"(max {s['solve_time_max_s']:.3f} s), {s['fallbacks']} fallbacks",
        f"  state -> setpoint   p50 {_ms(lat['p50_ms'])}, p90 {_ms(lat['p90_ms'])}, "
        f"max {_ms(lat['max_ms'])} over {lat['count']} steps (recorder receive times)",
        f"  bag                 {s['bag']} ({s['bag_size_bytes'] / 1024:.1f} KiB)",
    ]
    lines += [f"    {topic:32s} {n:6d}" for topic, n in s["message_counts"].items()]
    if "final_state_s" in tl:
        lines.append(
            f"  timeline            up {tl['ready_s']:.2f} s, plant up {tl['plant_ready_s']:.2f} s"
            f", first state {tl['first_state_s']:.2f} s, final state {tl['final_state_s']:.2f} s"
            " after launch")
    if not s["ready_before_first_state"]:
        lines.append("  WARNING             the first state went out before the graph was "
                     "complete (re-sent, or before the probe saw the plant): raise start_delay_s")
    lines.append(f"  wall time           {s['wall_time_s']:.1f} s "
                 f"(flight {s['flight_wall_time_s']:.1f} s), ROS_DOMAIN_ID {s['ros_domain_id']}"
                 f", energy manager {s['lifecycle']}")
    return "\n".join(lines)
