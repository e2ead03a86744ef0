"""Many aircraft in one ROS graph (``flight --aircraft N``): N flights side by side in one domain.

Each aircraft is a flight launcher of its own, ``flight --namespace acK`` (K = 1..N) with the
fleet's other options, started as a child process: its plant (its own ``flight_id``), energy
manager, flight plan and recorder all live under /acK (their /clock and /diagnostics too), its
lifecycle and parameter requests go to the nodes of /acK only, and it writes
``runs/<name>/acK/`` (bag, summary.json, logs). All of them share one ROS_DOMAIN_ID (the
caller's, else one drawn for the fleet). The children run under a parent-death signal
(:mod:`.parent_death`): a fleet launcher killed outright takes them, and so their nodes, with it;
a Ctrl-C or SIGTERM stops them in order.

When every launcher has exited the fleet writes ``runs/<name>/summary.json``: per aircraft its
namespace, flight_id, fuel, final battery energy, steps, whether its record is complete, its
exit status and summary file; the spread of the fuels; with the offline reference (a whole
mission, not ``--no-offline``, not ``--disturbed``: the same MPC flown once in-process, which a
solo lockstep flight equals) each fuel's difference to it. ``runs/latest`` points to the run;
each launcher's own output is in ``runs/<name>/logs/acK.log``.

Exit status: 0 when every aircraft's flight exited 0; else the first non-zero status of the
aircraft in order (1 a failed flight, 4 an incomplete record); 2 for an option it cannot start
with.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from hybrid_em.folders import check_folder_name

from .flight_setup import FlightOptions, point_latest
from .processes import Child, FlightError, run_for_status, start, stop

__all__ = ["FleetInputError", "child_arguments", "fleet_namespaces", "fly_fleet",
           "fly_fleet_cli", "format_fleet"]

#: How long after a launcher's own flight timeout the fleet waits for it to exit (s): its bag
#: read back and summary written.
EXIT_GRACE_S = 120.0
#: Slice of the wait for the launchers (s).
POLL_S = 0.2
#: The options of the fleet itself, not passed on to its launchers (each gets its own).
FLEET_OPTIONS = ("--aircraft", "--name", "--runs-dir", "--namespace")


class FleetInputError(FlightError):
    """An option the fleet cannot start with: exit 2."""


def fleet_namespaces(n: int) -> list[str]:
    """The namespaces of an ``n``-aircraft fleet: ac1 .. acN."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise FleetInputError(f"--aircraft {n!r}: must be an integer >= 1")
    return [f"ac{k}" for k in range(1, n + 1)]


def child_arguments(argv: list[str]) -> list[str]:
    """``argv`` of ``flight`` without the fleet's own options (:data:`FLEET_OPTIONS`, as
    ``--opt VALUE`` or ``--opt=VALUE``): what every aircraft's launcher is given besides its
    namespace, the run name and folder."""
    p = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
    for option in FLEET_OPTIONS:
        p.add_argument(option)
    _, rest = p.parse_known_args(argv)
    return rest


def fly_fleet(argv: list[str], opts: FlightOptions, n: int) -> dict[str, Any]:
    """Fly ``n`` aircraft, each ``flight --namespace acK`` with ``argv``'s other options (the
    flight's ``opts``, already parsed: its name, folder, timeout, offline reference); writes
    runs/<name>/summary.json and runs/latest; returns that summary."""
    from .launcher import dds_profile
    from .processes import ros_environment

    t0 = time.monotonic()
    if opts.namespace:
        raise FleetInputError(f"--aircraft with --namespace {opts.namespace}: the fleet names "
                              "its aircraft ac1..acN")
    if opts.faults:
        raise FleetInputError("--aircraft: a fault flight (kills, drops, delays) flies one "
                              "aircraft")
    spaces = fleet_namespaces(n)
    name = opts.run_name()
    try:
        check_folder_name("--name", name)
    except ValueError as exc:
        raise FleetInputError(str(exc)) from None
    runs_dir = Path(opts.runs_dir)
    run_dir = runs_dir / name
    if run_dir.exists():
        raise FleetInputError(f"{run_dir}: exists already")
    log_dir = run_dir / "logs"
    try:
        log_dir.mkdir(parents=True)
    except OSError as exc:
        raise FleetInputError(f"--runs-dir {runs_dir}: cannot make {run_dir} "
                              f"({exc.strerror or exc})") from None
    env = ros_environment(dds_profile())  # one domain for the whole fleet
    rest = child_arguments(argv)
    cmds = {ns: [sys.executable, "-m", "hybrid_em_flight.flight", *rest, "--name", name,
                 "--runs-dir", str(runs_dir), "--namespace", ns, "--no-offline"]
            for ns in spaces}
    children: list[Child] = []
    previous = signal.signal(signal.SIGTERM, _interrupt)  # a SIGTERM stops the children too
    try:
        for ns in spaces:
            children.append(start(ns, cmds[ns], env, log_dir))
        _wait_all(children, t0 + opts.timeout_s + EXIT_GRACE_S)
    finally:
        codes = stop(children, opts.stop_timeout_s)
        signal.signal(signal.SIGTERM, previous)
    flights = [_aircraft(run_dir, c, codes[c.name]) for c in children]
    summary: dict[str, Any] = {
        "name": name, "aircraft": n, "ros_domain_id": int(env["ROS_DOMAIN_ID"]),
        "flights": flights}
    fuels = [f["fuel_burnt_kg"] for f in flights if "fuel_burnt_kg" in f]
    if fuels:
        summary["fuel_spread_kg"] = max(fuels) - min(fuels)
    if opts.compare_offline and opts.max_steps == 0 and opts.disturbed is None:
        offline = _offline_fuel(opts)
        summary["offline_fuel_burnt_kg"] = offline
        for f in flights:
            if "fuel_burnt_kg" in f:
                f["fuel_vs_offline_rel"] = f["fuel_burnt_kg"] / offline - 1.0
    summary["wall_time_s"] = time.monotonic() - t0
    summary["commands"] = {ns: " ".join(cmd) for ns, cmd in cmds.items()}
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n",
                                          encoding="utf-8")
    point_latest(runs_dir, name)
    return summary


def _interrupt(signum: int, _frame: Any) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def _wait_all(children: list[Child], deadline: float) -> None:
    """Until every child has exited (whatever its status: each aircraft's outcome is its own);
    FlightError at the (monotonic) deadline."""
    while any(c.popen.poll() is None for c in children):
        if time.monotonic() >= deadline:
            late = [c.name for c in children if c.popen.poll() is None]
            raise FlightError(f"aircraft {', '.join(late)}: not done in time")
        for c in children:
            if c.popen.poll() is None:
                with contextlib.suppress(subprocess.TimeoutExpired):
                    c.popen.wait(timeout=POLL_S)
                break


def _aircraft(run_dir: Path, child: Child, code: int | None) -> dict[str, Any]:
    """One aircraft's line of the fleet summary, from its own summary.json (the tail of its
    launcher's log when it wrote none)."""
    path = run_dir / child.name / "summary.json"
    out: dict[str, Any] = {"namespace": child.name, "exit_code": code}
    if not path.is_file():
        out["error"] = child.tail()
        return out
    s = json.loads(path.read_text(encoding="utf-8"))
    out.update({"summary": str(path), "flight_id": (s.get("plant") or {}).get("flight_id"),
                "fuel_burnt_kg": float(s["fuel_burnt_kg"]),
                "final_battery_energy_mj": float(s["final_battery_energy_mj"]),
                "steps_flown": int(s["steps_flown"]),
                "record_complete": bool(s["record_complete"]),
                "lifecycle": s.get("lifecycle"), "bag": s.get("bag"),
                "flight_wall_time_s": float(s["flight_wall_time_s"])})
    return out


def _offline_fuel(opts: FlightOptions) -> float:
    """The fuel of the mission flown offline by the same MPC (what a solo flight burns)."""
    from hybrid_em.params import load_scenario
    from hybrid_em.studies.closed_loop import fly

    scenario = load_scenario(opts.params_set, architecture=opts.architecture,
                             sample_interval_s=opts.sample_interval_s)
    return float(fly(scenario, opts.solver).fuel_kg)


def format_fleet(summary: dict[str, Any]) -> str:
    """The fleet summary as a few lines of text."""
    lines = [f"fleet {summary['name']}: {summary['aircraft']} aircraft in ROS domain "
             f"{summary['ros_domain_id']}, {summary['wall_time_s']:.1f} s"]
    offline = summary.get("offline_fuel_burnt_kg")
    for f in summary["flights"]:
        if "fuel_burnt_kg" not in f:
            lines.append(f"  /{f['namespace']:5s} exit {f['exit_code']}: no summary")
            continue
        vs = f"  ({f['fuel_vs_offline_rel']:+.2e} vs offline)" if offline is not None else ""
        flight_id = f"{f['flight_id']:#010x}" if isinstance(f["flight_id"], int) else "?"
        lines.append(f"  /{f['namespace']:5s} flight_id {flight_id}  fuel "
                     f"{f['fuel_burnt_kg']:.2f} kg  E_final {f['final_battery_energy_mj']:.3f} "
                     f"MJ  {f['steps_flown']} steps  exit {f['exit_code']}{vs}")
    if offline is not None:
        lines.append(f"  offline reference   fuel {offline:.2f} kg")
    if "fuel_spread_kg" in summary:
        lines.append(f"  fuel spread         {summary['fuel_spread_kg']:.3g} kg")
    return "\n".join(lines)


def fly_fleet_cli(argv: list[str], opts: FlightOptions, n: int) -> int:
    """``flight --aircraft N``: fly the fleet, print its summary; the exit status (module
    docstring)."""
    from .readiness import ReadinessError

    summary, status = run_for_status(lambda: fly_fleet(argv, opts, n), FleetInputError,
                                     (FlightError, ReadinessError, ValueError), "aircraft")
    if status is not None:
        return status
    print(format_fleet(summary))
    print(f"  summary             {Path(opts.runs_dir) / summary['name'] / 'summary.json'}")
    for f in summary["flights"]:
        if f["exit_code"] != 0:
            print(f"flight: /{f['namespace']} exited with {f['exit_code']}", file=sys.stderr)
    return next((int(f["exit_code"]) if f["exit_code"] is not None else 1
                 for f in summary["flights"] if f["exit_code"] != 0), 0)
