"""What ``flight`` prints and adds to a recorded flight's summary: the launch's timeline (the
launcher's facts beside the bag's receive times) and the summary as a few lines.

ROS-free: the record and the summary are the core's (:mod:`hybrid_em.studies.flight_summary`,
which ``hybrid-em report`` reads bags with too).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hybrid_em.flight_identity import ACCOUNT_PREFIX
from hybrid_em.studies.flight_summary import (
    FlightRecord,
    answering,
    first_by_step,
    split_flights,
)
from hybrid_em.units import J_PER_MJ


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
        answers = first_by_step(answering(record.setpoints, launched))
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
        f"  final battery       {s['final_battery_energy_mj']:.3f} MJ per system"
        + (" (true states; measured: fuel "
           f"{s['measured']['fuel_burnt_kg']:.3f} kg, battery "
           f"{s['measured']['final_battery_energy_mj']:.3f} MJ)" if "measured" in s else ""),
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
    if "revisions" in s:
        lines += format_amendments(s)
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
    if "disturbed" in s:
        lines += format_disturbed(s["disturbed"])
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
    loaded = (f", offline solver loaded {s['offline_solver_load_s']:.1f} s before the launch"
              if "offline_solver_load_s" in s else "")
    lines.append(f"  wall time           {s['wall_time_s']:.1f} s "
                 f"(flight {s['flight_wall_time_s']:.1f} s{loaded}), ROS_DOMAIN_ID "
                 f"{s['ros_domain_id']}, energy manager {s['lifecycle']}")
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


def format_amendments(s: dict[str, Any]) -> list[str]:
    """A flight's amendments as lines: each revision or refusal (as ``simulate --amend``
    prints them), the revisions in the bag, the clairvoyant flight and the regret."""
    from hybrid_em.studies.amended_flight import RevisionRecord
    from hybrid_em.studies.regret import format_revisions

    figures = {k: s[k] for k in ("clairvoyant_fuel_kg", "regret_pct") if k in s}
    records = [RevisionRecord(**r) for r in s["revisions"]]
    lines = [f"  amendments          plan {s['plan_id']!r} revision {s['plan_revision']}, "
             f"mission {s['mission_length_s']:g} s; the bag holds revisions "
             f"{s['profile_revisions_recorded']}, flown from steps "
             + ", ".join(f"{k}: {v}" for k, v in s["revision_steps_recorded"].items())]
    lines += [f"    {line}" for line in format_revisions(records, figures or None,
                                                          int(s["plan_revision"]))]
    lines += [f"    not reached (after the end of the flight): {a}"
              for a in s.get("amendments_not_reached", [])]
    return lines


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

def format_disturbed(d: dict[str, Any]) -> list[str]:
    """The summary's ``disturbed`` section as lines: the plant drawn, the final true energy
    against the estimate."""
    p = d["plant"]
    lines = [f"  disturbed (seed {d['seed']}) drag {p['drag_error']:+.4f}, fuel map "
             f"{p['fuel_map_error']:+.4f}, power disturbance {p['power_disturbance_std']:g} "
             f"({p['power_disturbance_time_s']:g} s); noise mass {p['mass_noise_std_kg']:g} kg, "
             f"energy {p['energy_noise_std_mj']:g} MJ, fuel flow "
             f"{p['fuel_rate_noise_std_kg_s']:g} kg/s, drive {p['drive_power_noise_std_mw']:g} "
             f"MW, battery {p['battery_power_noise_std_mw']:g} MW; plant seed {p['seed']}"]
    est = d.get("last_estimate")
    true = d.get("true_final_battery_energy_j")
    if est is not None:
        lines.append(f"  estimator           step {est['step']}: E "
                     f"{est['battery_energy_j'] / J_PER_MJ:.3f} +- "
                     f"{est['battery_energy_std_j'] / J_PER_MJ:.3f} MJ, m {est['mass_kg']:.1f} "
                     f"+- {est['mass_std_kg']:.1f} kg, drag factor {est['drag_factor']:.4f} +- "
                     f"{est['drag_factor_std']:.4f}, fuel-map factor {est['fuel_map_factor']:.4f}"
                     f" +- {est['fuel_map_factor_std']:.4f}")
    final = d.get("estimated_final_battery_energy_j")
    if final is not None and true is not None:
        lines.append(f"  final energy        true {true / J_PER_MJ:.3f} MJ, estimated "
                     f"{final / J_PER_MJ:.3f} MJ ({(final - true) / J_PER_MJ:+.3f} MJ), measured "
                     f"{d['measured_final_battery_energy_j'] / J_PER_MJ:.3f} MJ per system")
    return lines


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
