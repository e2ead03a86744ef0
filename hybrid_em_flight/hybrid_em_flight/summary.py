"""What ``flight`` prints and adds to a recorded flight's summary: the launch's timeline (the
launcher's facts beside the bag's receive times) and the summary as a few lines.

ROS-free: the record and the summary are the core's (:mod:`hybrid_em.studies.flight_summary`,
which ``hybrid-em report`` reads bags with too).
"""

from __future__ import annotations

import math
from typing import Any

from hybrid_em.studies.flight_summary import FlightRecord, first_by_step, split_flights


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
        answers = first_by_step(r for r in record.setpoints
                                if r.receive_ns >= first[k0].receive_ns)
        if answers:
            out["first_setpoint_s"] = (next(iter(answers.values())).receive_ns - launch) * 1e-9
        out["final_state_s"] = (ending[max(ending)].receive_ns - launch) * 1e-9
        # The first state went out once, to a graph already complete: the energy manager
        # answered that copy (else the plant re-publishes it) and the probe saw the plant's
        # endpoints before it arrived.
        copies = sum(1 for r in launched if int(r.msg.step) == k0)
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
