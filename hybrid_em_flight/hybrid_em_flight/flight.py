"""A closed-loop flight as separate ROS processes, recorded and summarised (``make flight``).

Flies the mission with ``recorder``, ``flight_plan``, ``energy_manager`` and ``plant_sim``
(lockstep) as separate processes (:mod:`.launcher`: start, readiness from the ROS graph,
stop), reads the bag back (:mod:`hybrid_em.studies.flight_summary`, :mod:`.summary`) and writes
``runs/<name>/summary.json``: fuel, final battery energy, smallest constraint margins, solver
effort, state-to-setpoint latency, message counts, bag size, wall times. ``runs/latest`` points
to the run; each process's output is in ``runs/<name>/logs/``.

Usage: ``flight [--arch parallel|series] [--params paper|authors-code|FILE] [--delta S]
[--max-steps N] [--solver NAME] [--time-budget S] [--name NAME] [--runs-dir DIR] [--timeout S]
[--no-offline] [--kill NODE@STEP[+RESTART_S]]... [--drop TOPIC=FRACTION]... [--delay TOPIC=MS]...
[--seed N] [--fault-setpoint-timeout S] [--timeout-policy hold_last|battery_idle]
[--disturbed SEED] [--amend FILE] [--namespace NAME | --aircraft N]``.

``--amend FILE`` (the YAML list of ``hybrid-em simulate --amend FILE``) amends the flight plan in
flight: the launcher sends each amendment to the flight-plan node's service at the step boundary
the offline flight takes it at (:mod:`.amending`). The summary lists each revision (the
amendment, the step it took effect at, the new mission length; a refused one with its reason),
the revisions in the bag and the step each took effect at in the recorded states,
``clairvoyant_fuel_kg`` (the same planner flown offline on the final plan known from take-off)
and ``regret_pct``; its offline reference is ``simulate --amend`` with the same file, and its
margins are those of the final plan.

``--namespace NAME`` flies under /NAME (every node and topic; the launcher addresses the nodes
there) with the outputs in ``runs/<name>/NAME/``; ``--aircraft N`` flies N such flights, ac1..acN,
side by side in one ROS domain (:mod:`.fleet`), with a fleet summary in ``runs/<name>/``.

``--disturbed SEED`` flies the first flight of ``hybrid-em study disturbed-flights --seed SEED``:
the point-mass plant with its drawn drag and fuel-map errors, sensor and report noise and
power-demand disturbance (:func:`.flight_setup.disturbed_plant`), and the energy manager with
the study's estimator settings, written to ``runs/<name>/solver.yaml`` (its solver_config). The
summary's outcome (fuel, final energy, margins) is then the plant's true states'
(``plant_sim/true_state``; the measured ones under ``measured``), its ``disturbed`` section has
the drawn plant and the final true energy against the estimate; the offline reference flies
the same plant and settings.

Exit status: 0; 2 for an option it cannot start with (one line naming it: a kill beyond the
mission, a ``--name`` that is not a single folder name, a ``--runs-dir`` that cannot be made);
1 when the flight fails; 4 when it flew but the record is incomplete (the summary's
``missing_steps`` names the states the bag lacks; its outcome is then the plant's account).

With faults (:mod:`.faults`, carried out by :mod:`.fault_injection`) the summary has a
``faults`` section (each kill as it happened, each link's received/dropped/delayed counts),
``bags`` (every bag written; a killed recorder's is repaired, ``repairs``) and how the
steps were flown (``steps_flown_on``, ``plan_source_counts``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hybrid_em import names
from hybrid_em.amendments import Amendment
from hybrid_em.folders import check_folder_name
from hybrid_em.mission import Mission
from hybrid_em.params import ConfigError, Scenario, load_scenario
from hybrid_em.studies.flight_summary import (
    FlightRecord,
    FlightRecordError,
    amended_summary,
    merge_records,
    read_bag,
    summarise_flight,
)
from hybrid_em.units import J_PER_MJ

from .fault_injection import RELAYABLE
from .faults import FaultPlan, FaultPlanError
from .flight_setup import (
    disturbed_controller,
    disturbed_plant,
    point_latest,
    topic,
)
from .launcher import FlightError, FlightOptions, commands, fly_processes
from .processes import run_for_status
from .readiness import ReadinessError
from .summary import apply_plant_account, format_summary, read_account, timeline

__all__ = ["FlightError", "FlightInputError", "FlightOptions", "check_name", "commands",
           "format_summary", "main", "read_record", "run_flight"]


class FlightInputError(FlightError):
    """An option the flight cannot start with (a name, a folder, a kill step): exit 2."""


def check_name(option: str, name: str) -> None:
    """FlightInputError unless ``name`` is a single folder name."""
    try:
        check_folder_name(option, name)
    except ValueError as exc:
        raise FlightInputError(str(exc)) from None


#: The outcome figures of a summary that a noisy plant's true states give (its measured ones
#: are kept under ``measured``).
OUTCOME_KEYS = ("final_mass_kg", "fuel_burnt_kg", "final_battery_energy_j",
                "final_battery_energy_mj", "min_energy_margin_j", "min_energy_margin_mj",
                "min_battery_power_margin_w", "min_battery_power_margin_mw")


def read_record(bag_dir: Path, state_topic: str = names.STATE_TOPIC, namespace: str = ""
                ) -> FlightRecord:
    """The flight's bag, decoded with the Jazzy typestore plus hybrid_em_msgs (``state_topic``:
    which states are the record's, the measured ones by default; ``namespace``: the flight's)."""
    from hybrid_em_node.recorder import flight_typestore

    return read_bag(bag_dir, state_topic=topic(state_topic, namespace),
                    setpoint_topic=topic(names.SETPOINT_TOPIC, namespace),
                    diagnostics_topic=topic(names.DIAGNOSTICS_TOPIC, namespace),
                    typestore=flight_typestore(),
                    profile_topic=topic(names.PROFILE_TOPIC, namespace))


def run_flight(opts: FlightOptions, amendments: Sequence[Amendment] = ()) -> dict[str, Any]:
    """Fly, record, summarise: writes runs/<name>/summary.json and runs/latest; returns it.
    ``amendments``: sent to the flight-plan node in flight (``--amend``)."""
    t0 = time.monotonic()
    name = opts.run_name()
    check_name("--name", name)
    runs_dir = Path(opts.runs_dir)
    run_dir = opts.output_dir(name)
    if run_dir.exists():
        raise FlightInputError(f"{run_dir}: exists already")
    scenario: Scenario = load_scenario(opts.params_set, architecture=opts.architecture,
                                       sample_interval_s=opts.sample_interval_s)
    mission_steps = Mission(scenario).n_steps
    flown = min(opts.max_steps, mission_steps) if opts.max_steps else mission_steps
    try:
        opts.faults.check_steps(flown)
    except FaultPlanError as exc:
        raise FlightInputError(str(exc)) from None
    if amendments and (opts.faults or opts.real_time_factor > 0 or not opts.hold_plant):
        raise FlightInputError("--amend: needs a lockstep flight (no --free-running) without "
                               "faults (--kill, --drop, --delay)")
    try:
        run_dir.mkdir(parents=True)
    except OSError as exc:
        raise FlightInputError(f"--runs-dir {runs_dir}: cannot make {run_dir} "
                               f"({exc.strerror or exc})") from None
    if opts.disturbed is not None:
        opts = dataclasses.replace(opts, solver_config=str(write_solver_config(
            run_dir / "solver.yaml", disturbed_controller())))
    solver_load_s = load_offline_solver(opts)

    def read_own_bag() -> FlightRecord:
        bag = run_dir / "bag"
        return merge_records([read_record(bag, namespace=opts.namespace)] if bag.is_dir()
                             else [])

    def offline_flight() -> Any:
        """The offline reference: the same mission flown by simulate's loop (None: none)."""
        if not (opts.compare_offline and opts.max_steps == 0):
            return None
        from hybrid_em.mpc import load_mpc_settings
        from hybrid_em.plant import PlantSettings, make_plant
        from hybrid_em.studies.closed_loop import fly

        filed = load_scenario(opts.params_set, architecture=opts.architecture,
                              sample_interval_s=opts.sample_interval_s)
        if opts.disturbed is None:
            return fly(filed, opts.solver, amendments=amendments)
        return fly(filed, opts.solver,
                   load_mpc_settings(opts.solver_config, {"solver": opts.solver}),
                   make_plant(Mission(filed), PlantSettings(**disturbed_plant(opts.disturbed))),
                   amendments=amendments)

    # Without faults the one bag is complete once the recorder has closed it: read it, and fly
    # the offline reference, while the processes stop.
    facts = fly_processes(opts, run_dir, amendments, while_stopping=None if opts.faults else
                          lambda: (read_own_bag(), offline_flight()))
    if amendments:  # the outcome is judged on the plan flown last
        scenario = scenario.replace(flight_plan=facts["final_plan"])
        mission_steps = Mission(scenario).n_steps
    # A recorder killed before it wrote a complete record leaves no bag to read (its repair
    # says so in the summary's repairs).
    unreadable = {r["bag"] for r in facts.get("repairs", []) if "error" in r}
    bags = [Path(b) for b in facts.get("bags", [run_dir / "bag"])]
    record, offline = facts["while_stopping"] if "while_stopping" in facts else (
        merge_records([read_record(b, namespace=opts.namespace) for b in bags
                       if b.is_dir() and str(b) not in unreadable]), offline_flight())
    account = read_account(Path(facts["plant_log"])) if facts.get("plant_log") else None
    summary: dict[str, Any] = {
        "name": name, "architecture": opts.architecture, "params_set": opts.params_set,
        "sample_interval_s": opts.sample_interval_s, "max_steps": opts.max_steps,
        "solver": opts.solver, "time_budget_s": opts.time_budget_s,
        "mission_steps": mission_steps, "namespace": opts.namespace,
        "ros_domain_id": facts["ros_domain_id"], "lifecycle": facts["lifecycle"],
    }
    summary.update(apply_plant_account(
        summarise_flight(scenario, record, allow_empty=account is not None), account,
        scenario.aircraft.initial_mass_kg))
    if amendments:
        summary.update(amended_summary(scenario, record, facts["amendments"]["revisions"],
                                       summary["fuel_burnt_kg"], opts.solver,
                                       facts["amendments"]["not_reached"]))
    if opts.disturbed is not None:
        # The outcome is what the aircraft flew: its true states (the measured ones are what
        # the energy manager saw, kept under "measured").
        truth = merge_records([read_record(b, names.TRUE_STATE_TOPIC, opts.namespace) for b in bags
                               if b.is_dir() and str(b) not in unreadable])
        if truth.states:
            true = summarise_flight(scenario, truth)
            summary["measured"] = {k: summary[k] for k in OUTCOME_KEYS}
            summary.update({k: true[k] for k in OUTCOME_KEYS})
            summary["outcome_states"] = topic(names.TRUE_STATE_TOPIC, opts.namespace)
        summary["disturbed"] = disturbed_summary(opts.disturbed, record, summary)
    if offline is not None:
        summary["offline_fuel_burnt_kg"] = float(offline.fuel_kg)
        summary["fuel_vs_offline_rel"] = float(summary["fuel_burnt_kg"] / offline.fuel_kg - 1.0)
        if amendments:  # simulate --amend's revisions, to compare with the flight's
            summary["offline_revisions"] = [
                {"step": r.step, "accepted": r.accepted, "revision": r.revision}
                for r in offline.revisions]
    summary["bag"] = str(run_dir / "bag")
    if opts.faults:
        summary["faults"] = facts["faults"]
        summary["fault_setpoint_timeout_s"] = opts.fault_setpoint_timeout_s
        summary["bags"] = facts["bags"]
        summary["repairs"] = facts["repairs"]
    summary["timeline_s"] = timeline(record, facts)
    summary["ready_before_first_state"] = summary["timeline_s"]["ready_before_first_state"]
    summary["flight_wall_time_s"] = facts["flight_wall_time_s"]
    summary["wall_time_s"] = time.monotonic() - t0
    if solver_load_s is not None:
        summary["offline_solver_load_s"] = solver_load_s
    summary["exit_codes"] = facts["exit_codes"]
    summary["commands"] = facts["commands"]
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n",
                                          encoding="utf-8")
    point_latest(runs_dir, name)
    return summary


def load_offline_solver(opts: FlightOptions) -> float | None:
    """Load the offline reference's solver in this process before the launch; the seconds it
    took (None: no offline reference follows). The ADMM kernel is compiled here on a fresh
    clone (a minute or more), so that the energy manager's configure only loads its cached
    code, and the offline flight after the flight finds it loaded."""
    if not (opts.compare_offline and opts.max_steps == 0):
        return None
    from hybrid_em.studies.closed_loop import load_solver

    return load_solver(opts.solver)


def write_solver_config(path: Path, overrides: dict[str, Any]) -> Path:
    """The package's solver.yaml with ``overrides`` (MpcSettings keys; a mapping merged into
    its section) on top, written to ``path``; checked by the core's loader."""
    import yaml

    from hybrid_em.mpc import load_mpc_settings
    from hybrid_em.params import config_dir

    data = yaml.safe_load((config_dir() / "solver.yaml").read_text(encoding="utf-8")) or {}
    for key, value in overrides.items():
        data[key] = {**data.get(key, {}), **value} if isinstance(value, dict) else value
    path.write_text("# The energy manager's MPC settings of this flight (hybrid_em.mpc)\n"
                    + yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    load_mpc_settings(path)
    return path


def disturbed_summary(seed: int, record: FlightRecord, summary: dict[str, Any]
                      ) -> dict[str, Any]:
    """A disturbed flight's plant as drawn, and the energy manager's last estimate (the last
    solve's SolverDiagnostics) against the plant's true final energy (its account)."""
    import math

    plant = disturbed_plant(seed)
    out: dict[str, Any] = {"seed": seed, "plant": plant}
    estimated = [r.msg for r in record.diagnostics
                 if math.isfinite(float(r.msg.estimated_battery_energy))]
    if estimated:
        last = estimated[-1]
        out["last_estimate"] = {
            "step": int(last.step), "battery_energy_j": float(last.estimated_battery_energy),
            "battery_energy_std_j": float(last.estimated_battery_energy_std),
            "mass_kg": float(last.estimated_mass), "mass_std_kg": float(last.estimated_mass_std),
            "drag_factor": float(last.drag_factor), "drag_factor_std": float(last.drag_factor_std),
            "fuel_map_factor": float(last.fuel_map_factor),
            "fuel_map_factor_std": float(last.fuel_map_factor_std)}
        # The final state is not solved: the estimate carried over the last step flown with
        # the battery power commanded for it.
        commanded = [r.msg for r in record.setpoints if int(r.msg.step) == int(last.step)]
        if commanded:
            out["estimated_final_battery_energy_j"] = float(
                last.estimated_battery_energy) - float(commanded[-1].battery_power) * float(
                commanded[-1].sample_interval)
    account = summary.get("plant")
    if account is not None:
        out["true_final_battery_energy_j"] = float(account["final_energy_mj"]) * J_PER_MJ
        out["true_fuel_burnt_kg"] = float(account["fuel_burnt_kg"])
    out["measured_final_battery_energy_j"] = float(
        summary.get("measured", summary)["final_battery_energy_j"])
    return out


def main(argv: list[str] | None = None) -> int:
    """Entry point ``flight`` (and ``make flight``)."""
    p = argparse.ArgumentParser(prog="flight", description=__doc__.split("\n\n")[0])
    p.add_argument("--arch", default="parallel", choices=("parallel", "series"))
    p.add_argument("--params", default="paper", help="parameter set or scenario YAML")
    p.add_argument("--delta", type=float, default=60.0, help="sample interval (s)")
    p.add_argument("--max-steps", type=int, default=0, help="steps to fly (0: all)")
    p.add_argument("--solver", default="admm", choices=("admm", "oracle", "constant_mass"))
    p.add_argument("--time-budget", type=float, default=0.0, metavar="S",
                   help="the energy manager's wall time per solve (s; 0: none)")
    p.add_argument("--name", default="", help="run name (default: from the options and time)")
    p.add_argument("--runs-dir", default="runs", type=Path)
    p.add_argument("--timeout", type=float, default=600.0, help="flight time budget (s)")
    p.add_argument("--no-offline", action="store_true",
                   help="skip the offline reference flight")
    f = p.add_argument_group("faults (each option repeatable)")
    f.add_argument("--kill", action="append", default=[], metavar="NODE@STEP[+RESTART_S]",
                   help="SIGKILL NODE (energy_manager, plant_sim, flight_plan, recorder) when "
                   "the flight reaches STEP; restart it RESTART_S wall seconds later")
    topics = ", ".join(RELAYABLE)
    f.add_argument("--drop", action="append", default=[], metavar="TOPIC=FRACTION",
                   help=f"drop that fraction of TOPIC's messages to its consumer ({topics})")
    f.add_argument("--delay", action="append", default=[], metavar="TOPIC=MS",
                   help="deliver TOPIC's messages to its consumer MS milliseconds late")
    f.add_argument("--seed", type=int, default=0, help="seed of the drop decisions")
    f.add_argument("--fault-setpoint-timeout", type=float, default=1.0, metavar="S",
                   help="the plant's setpoint timeout in a fault flight (s)")
    f.add_argument("--timeout-policy", default="", choices=("", "hold_last", "battery_idle"),
                   help="the plant's timeout policy (default: its configured one)")
    p.add_argument("--disturbed", type=int, default=None, metavar="SEED",
                   help="fly the point-mass plant with the drag and fuel-map errors, noise and "
                   "power disturbance of the disturbed-flights study's first flight of SEED, "
                   "and the energy manager with its estimator")
    p.add_argument("--amend", metavar="FILE", default="",
                   help="YAML list of flight-plan amendments sent in flight, each at the step "
                   "boundary 'hybrid-em simulate --amend FILE' takes it at, e.g. "
                   "'- {at_s: 1200, hold_s: 600}'")
    p.add_argument("--free-running", type=float, default=0.0, metavar="RTF",
                   help="the plant runs free at RTF simulated seconds per wall second instead "
                   "of in lockstep (0, the default: lockstep)")
    p.add_argument("--namespace", default="", metavar="NAME",
                   help="fly under the ROS namespace /NAME; outputs in runs/<name>/NAME/")
    p.add_argument("--aircraft", type=int, default=0, metavar="N",
                   help="fly N flights side by side in one ROS domain, in namespaces ac1..acN "
                   "(hybrid_em_flight.fleet)")
    a = p.parse_args(argv)
    try:
        plan = FaultPlan.from_options(a.kill, a.drop, a.delay, a.seed, topics=list(RELAYABLE))
        opts = FlightOptions(architecture=a.arch, params_set=a.params, sample_interval_s=a.delta,
                             max_steps=a.max_steps, solver=a.solver, name=a.name,
                             time_budget_s=a.time_budget,
                             runs_dir=a.runs_dir, timeout_s=a.timeout,
                             compare_offline=not a.no_offline, faults=plan,
                             fault_setpoint_timeout_s=a.fault_setpoint_timeout,
                             timeout_policy=a.timeout_policy, disturbed=a.disturbed,
                             real_time_factor=a.free_running, namespace=a.namespace)
        amendments: tuple[Amendment, ...] = ()
        if a.amend:
            from hybrid_em.amendments import load_amendments

            amendments = load_amendments(a.amend)
    except (FaultPlanError, ConfigError, ValueError) as exc:
        print(f"flight: {exc}", file=sys.stderr)
        return 2
    if a.aircraft:
        from .fleet import fly_fleet_cli

        return fly_fleet_cli(sys.argv[1:] if argv is None else argv, opts, a.aircraft)
    summary, status = run_for_status(
        lambda: run_flight(opts, amendments), FlightInputError,
        (FlightError, ReadinessError, FlightRecordError, ValueError), "processes")
    if status is not None:
        return status
    print(format_summary(summary))
    print(f"  summary             {opts.output_dir(summary['name']) / 'summary.json'}")
    if not summary["record_complete"]:
        missing = summary["missing_steps"]
        print(f"flight: the record is incomplete: the bag lacks "
              f"{len(missing) if missing else 'the final'} state(s) of the "
              f"{summary['steps_flown'] + 1} the plant flew", file=sys.stderr)
        return 4
    return 0


if __name__ == "__main__":
    sys.exit(main())
