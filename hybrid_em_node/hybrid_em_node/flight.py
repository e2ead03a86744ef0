"""A closed-loop flight as separate ROS processes, recorded and summarised (``make flight``).

Flies the mission with ``recorder``, ``flight_plan``, ``energy_manager`` and ``plant_sim``
(lockstep) as separate processes (:mod:`hybrid_em_node.flight_launch`: start, readiness from
the ROS graph, stop), reads the bag back (:mod:`hybrid_em.studies.flight_summary`) and writes
``runs/<name>/summary.json``: fuel, final battery energy, smallest constraint margins, solver
effort, state-to-setpoint latency, message counts, bag size, wall times. ``runs/latest`` points
to the run; each process's output is in ``runs/<name>/logs/``.

Usage: ``flight [--arch parallel|series] [--params paper|authors-code|FILE] [--delta S]
[--max-steps N] [--solver NAME] [--name NAME] [--runs-dir DIR] [--timeout S] [--no-offline]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from hybrid_em.mission import Mission
from hybrid_em.params import Scenario, load_scenario
from hybrid_em.studies.flight_summary import (
    FlightRecord,
    FlightRecordError,
    first_by_step,
    format_summary,
    read_bag,
    summarise_flight,
)

from .flight_launch import (
    DIAGNOSTICS,
    SETPOINT,
    STATE,
    FlightError,
    FlightOptions,
    commands,
    fly_processes,
)
from .graph_readiness import ReadinessError

__all__ = ["FlightError", "FlightOptions", "commands", "format_summary", "main", "read_record",
           "run_flight"]


def read_record(bag_dir: Path) -> FlightRecord:
    """The flight's bag, decoded with the Jazzy typestore plus hybrid_em_msgs."""
    from .recorder import jazzy_typestore

    return read_bag(bag_dir, state_topic=STATE, setpoint_topic=SETPOINT,
                    diagnostics_topic=DIAGNOSTICS, typestore=jazzy_typestore())


def _start_facts(record: FlightRecord, facts: dict[str, Any]) -> dict[str, Any]:
    """When the flight started and ended, from the bag's receive times (s since launch)."""
    launch = facts["launch_time_ns"]
    first = first_by_step(record.states)
    out: dict[str, Any] = {"launch_time_ns": launch, "ready_s": facts["ready_s"],
                           "plant_started_s": facts["plant_started_s"],
                           "plant_ready_s": facts["plant_ready_s"]}
    if first:
        k0, k1 = min(first), max(first)
        out["first_state_s"] = (first[k0].receive_ns - launch) * 1e-9
        out["final_state_s"] = (first[k1].receive_ns - launch) * 1e-9
        # The first state went out once, to a graph already complete: the energy manager
        # answered that copy (else the plant re-publishes it) and the probe saw the plant's
        # endpoints before it arrived.
        copies = sum(1 for r in record.states if int(r.msg.step) == k0)
        out["ready_before_first_state"] = bool(
            copies == 1 and facts["plant_ready_s"] <= out["first_state_s"])
    else:
        out["ready_before_first_state"] = False
    return out


def run_flight(opts: FlightOptions) -> dict[str, Any]:
    """Fly, record, summarise: writes runs/<name>/summary.json and runs/latest; returns it."""
    t0 = time.monotonic()
    name = opts.run_name()
    runs_dir = Path(opts.runs_dir)
    run_dir = runs_dir / name
    if run_dir.exists():
        raise FlightError(f"{run_dir}: exists already")
    scenario: Scenario = load_scenario(opts.params_set, architecture=opts.architecture,
                                       sample_interval_s=opts.sample_interval_s)
    run_dir.mkdir(parents=True)
    facts = fly_processes(opts, run_dir)
    record = read_record(run_dir / "bag")
    summary: dict[str, Any] = {
        "name": name, "architecture": opts.architecture, "params_set": opts.params_set,
        "sample_interval_s": opts.sample_interval_s, "max_steps": opts.max_steps,
        "solver": opts.solver, "mission_steps": Mission(scenario).n_steps,
        "ros_domain_id": facts["ros_domain_id"], "lifecycle": facts["lifecycle"],
    }
    summary.update(summarise_flight(scenario, record))
    if opts.compare_offline and opts.max_steps == 0:
        from hybrid_em.studies.closed_loop import fly

        offline = fly(scenario, opts.solver)
        summary["offline_fuel_burnt_kg"] = float(offline.fuel_kg)
        summary["fuel_vs_offline_rel"] = float(summary["fuel_burnt_kg"] / offline.fuel_kg - 1.0)
    summary["bag"] = str(run_dir / "bag")
    summary["timeline_s"] = _start_facts(record, facts)
    summary["ready_before_first_state"] = summary["timeline_s"]["ready_before_first_state"]
    summary["flight_wall_time_s"] = facts["flight_wall_time_s"]
    summary["wall_time_s"] = time.monotonic() - t0
    summary["exit_codes"] = facts["exit_codes"]
    summary["commands"] = facts["commands"]
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n",
                                          encoding="utf-8")
    latest = runs_dir / "latest"
    if latest.is_symlink() or latest.exists():
        latest.unlink()
    latest.symlink_to(name)
    return summary


def main(argv: list[str] | None = None) -> int:
    """Entry point ``flight`` (and ``make flight``)."""
    p = argparse.ArgumentParser(prog="flight", description=__doc__.split("\n\n")[0])
    p.add_argument("--arch", default="parallel", choices=("parallel", "series"))
    p.add_argument("--params", default="paper", help="parameter set or scenario YAML")
    p.add_argument("--delta", type=float, default=60.0, help="sample interval (s)")
    p.add_argument("--max-steps", type=int, default=0, help="steps to fly (0: all)")
    p.add_argument("--solver", default="admm", choices=("admm", "oracle", "constant_mass"))
    p.add_argument("--name", default="", help="run name (default: from the options and time)")
    p.add_argument("--runs-dir", default="runs", type=Path)
    p.add_argument("--timeout", type=float, default=600.0, help="flight time budget (s)")
    p.add_argument("--no-offline", action="store_true",
                   help="skip the offline reference flight")
    a = p.parse_args(argv)
    try:
        opts = FlightOptions(architecture=a.arch, params_set=a.params, sample_interval_s=a.delta,
                             max_steps=a.max_steps, solver=a.solver, name=a.name,
                             runs_dir=a.runs_dir, timeout_s=a.timeout,
                             compare_offline=not a.no_offline)
        summary = run_flight(opts)
    except (FlightError, ReadinessError, FlightRecordError, ValueError) as exc:
        print(f"flight: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("flight: interrupted; processes stopped", file=sys.stderr)
        return 130
    print(format_summary(summary))
    print(f"  summary             {Path(opts.runs_dir) / summary['name'] / 'summary.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
