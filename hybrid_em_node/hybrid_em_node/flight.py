"""A closed-loop flight as separate ROS processes, recorded and summarised (``make flight``).

Starts, each as its own process exactly as ``ros2 run`` would exec it
(``install/<pkg>/lib/<pkg>/<exe> --ros-args ...``), all with the same loopback-only DDS
environment and ROS_DOMAIN_ID:

1. ``hybrid_em_node/recorder`` (bag in ``runs/<name>/bag``, stops after the final state),
2. ``hybrid_em_node/flight_plan``, 3. ``hybrid_em_node/energy_manager``,
4. ``plant_sim/plant_sim`` in lockstep mode (it waits for each step's setpoint).

It waits (bounded) for the recorder to exit after recording the final state, stops whatever is
still running by PID (SIGINT, then SIGTERM, then SIGKILL after timeouts), reads the bag back with
rosbags' AnyReader and writes ``runs/<name>/summary.json`` (fuel, final battery energy, smallest
constraint margins, solver effort, message counts, bag size, wall time); ``runs/latest`` points
to the run. Each process's output is in ``runs/<name>/logs/``.

Usage: ``flight [--arch parallel|series] [--params paper|authors-code|FILE] [--delta S]
[--max-steps N] [--name NAME] [--runs-dir DIR] [--timeout S]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import signal
import subprocess
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

from hybrid_em.mission import Mission
from hybrid_em.params import Scenario, config_dir, load_scenario
from hybrid_em.result import SolverStatus

from . import interfaces

#: Node processes in start order: (name, package, executable, line its log shows once it is
#: up). The plant starts only when the others are up, so that the recorder and the energy
#: manager are subscribed before the plant's start_delay ends and its first state goes out.
PROCESSES = (
    ("recorder", "hybrid_em_node", "recorder", "recording"),
    ("flight_plan", "hybrid_em_node", "flight_plan", "flight plan"),
    ("energy_manager", "hybrid_em_node", "energy_manager", "steps, solver"),
    ("plant_sim", "plant_sim", "plant_sim", ""),
)


class FlightError(RuntimeError):
    """The flight could not be completed (a process failed, or the time ran out)."""


@dataclass(frozen=True)
class FlightOptions:
    """What to fly and where to put it."""

    architecture: str = "parallel"
    """'parallel' or 'series'."""
    params_set: str = "paper"
    """Parameter set name or scenario YAML path."""
    sample_interval_s: float = 60.0
    """delta (s)."""
    max_steps: int = 0
    """Plant steps to fly; 0 = the whole mission."""
    name: str = ""
    """Run name (directory under runs_dir); empty: <arch>-<params>-d<delta>-<date>-<time>."""
    runs_dir: Path = Path("runs")
    timeout_s: float = 600.0
    """Wall-time budget for the flight itself (start to final state recorded)."""
    start_delay_s: float = 3.5
    """The plant's start_delay: time for discovery before its first state (s); it must cover
    one DDS participant announcement period (3 s), see _wait_matched."""
    setpoint_timeout_s: float = 60.0
    """The plant's setpoint_timeout: generous, so that a slow first solve (JIT compilation,
    a loaded machine) is waited for rather than flown with the timeout policy (s)."""
    solver: str = "admm"
    """energy_manager solver."""
    compare_offline: bool = True
    """Also fly the mission offline (hybrid_em.studies.closed_loop.fly); report the difference."""
    stop_timeout_s: float = 5.0
    """Per-signal wait when stopping processes (SIGINT, then SIGTERM, then SIGKILL)."""
    extra_args: dict[str, list[str]] = field(default_factory=dict)
    """More ``--ros-args`` arguments per process name (e.g. ``{"plant_sim": ["-p", "x:=1"]}``)."""

    def __post_init__(self) -> None:
        if self.architecture not in ("parallel", "series"):
            raise ValueError(f"architecture={self.architecture!r}: must be parallel or series")
        if not (math.isfinite(self.sample_interval_s) and self.sample_interval_s > 0):
            raise ValueError(f"sample_interval_s={self.sample_interval_s!r}: must be > 0")
        if self.max_steps < 0:
            raise ValueError(f"max_steps={self.max_steps}: must be >= 0")
        if not self.timeout_s > 0:
            raise ValueError(f"timeout_s={self.timeout_s}: must be > 0")

    def run_name(self) -> str:
        if self.name:
            return self.name
        params = Path(self.params_set).stem if self.params_set.endswith(".yaml") \
            else self.params_set
        stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
        return f"{self.architecture}-{params}-d{self.sample_interval_s:g}-{stamp}"


# ---------------------------------------------------------------------------- environment


def ros_environment(base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment of every child: loopback-only DDS and one ROS_DOMAIN_ID (kept if set)."""
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    profile = config_dir().parent / "tools" / "dds" / "fastdds_loopback.xml"
    if not env.get("FASTRTPS_DEFAULT_PROFILES_FILE") and profile.is_file():
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    if not env.get("FASTRTPS_DEFAULT_PROFILES_FILE"):
        raise FlightError("FASTRTPS_DEFAULT_PROFILES_FILE is unset and the loopback profile "
                          f"{profile} is missing: refusing to start DDS without it")
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(1, 100)))
    env["PYTHONUNBUFFERED"] = "1"
    return env


def executable(package: str, name: str) -> Path:
    """``<prefix>/lib/<package>/<name>``, what ``ros2 run <package> <name>`` execs."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = Path(get_package_prefix(package))
    except PackageNotFoundError:
        raise FlightError(f"package {package!r} is not installed (run `make build` and "
                          "source tools/ros_env.sh)") from None
    exe = prefix / "lib" / package / name
    if not os.access(exe, os.X_OK):
        raise FlightError(f"{exe}: not an executable")
    return exe


def _float(x: float) -> str:
    """A ROS parameter literal that parses as a double (60 -> '60.0')."""
    s = repr(float(x))
    return s if any(c in s for c in ".en") else s + ".0"


def commands(opts: FlightOptions, bag_dir: Path) -> dict[str, list[str]]:
    """The command line of each process."""
    cfg = config_dir()
    delta = _float(opts.sample_interval_s)
    common_sim = ["-p", "use_sim_time:=true"]

    def params_file(name: str) -> list[str]:
        path = cfg / name
        return ["--params-file", str(path)] if path.is_file() else []

    args = {
        "recorder": ["-p", f"bag_path:={bag_dir}", "-p", "stop_on_final:=true"],
        "flight_plan": params_file("flight_plan_node.yaml") + common_sim + [
            "-p", f"sample_interval:={delta}"],
        "energy_manager": params_file("energy_manager.yaml") + common_sim + [
            "-p", f"params_set:={opts.params_set}", "-p", f"architecture:={opts.architecture}",
            "-p", f"sample_interval:={delta}", "-p", f"solver:={opts.solver}"],
        "plant_sim": params_file("plant_sim.yaml") + [
            "-p", f"params_set:={opts.params_set}", "-p", f"architecture:={opts.architecture}",
            "-p", f"sample_interval:={delta}", "-p", "lockstep:=true",
            "-p", f"max_steps:={opts.max_steps}",
            "-p", f"setpoint_timeout:={_float(opts.setpoint_timeout_s)}",
            "-p", f"start_delay:={_float(opts.start_delay_s)}"],
    }
    out = {}
    for name, package, exe, _ in PROCESSES:
        out[name] = [str(executable(package, exe)), "--ros-args", *args[name],
                     *opts.extra_args.get(name, [])]
    return out


# ---------------------------------------------------------------------------- processes


@dataclass
class Child:
    """A started process and its log file."""

    name: str
    popen: subprocess.Popen[bytes]
    log_path: Path
    ready_text: str = ""
    """A line fragment its log shows once the node is up (empty: not waited for)."""

    def log_has(self, text: str) -> bool:
        try:
            return text in self.log_path.read_text(encoding="utf-8", errors="replace")
        except OSError:
            return False

    def tail(self, lines: int = 15) -> str:
        try:
            text = self.log_path.read_text(encoding="utf-8", errors="replace")
        except OSError:
            return ""
        return "\n".join(text.splitlines()[-lines:])


def start(name: str, cmd: list[str], env: dict[str, str], log_dir: Path) -> Child:
    log_path = log_dir / f"{name}.log"
    with log_path.open("wb") as log:
        log.write((" ".join(cmd) + "\n").encode())
        log.flush()
        # A session of its own: a Ctrl-C in the terminal reaches this script, which then stops
        # the children in order, rather than every process at once.
        popen = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=log,
                                 stderr=subprocess.STDOUT, start_new_session=True)
    return Child(name, popen, log_path)


def stop(children: list[Child], timeout_s: float) -> dict[str, int | None]:
    """Stop every child still running, by PID: SIGINT, then SIGTERM, then SIGKILL."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        running = [c for c in children if c.popen.poll() is None]
        if not running:
            break
        for c in running:
            try:
                c.popen.send_signal(sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + timeout_s
        for c in running:
            try:
                c.popen.wait(timeout=max(deadline - time.monotonic(), 0.01))
            except subprocess.TimeoutExpired:
                pass
    return {c.name: c.popen.poll() for c in children}


def _wait_ready(children: list[Child], deadline: float) -> None:
    """Wait until every child's log shows its ready line; fail if one exits or time runs out."""
    while True:
        for c in children:
            rc = c.popen.poll()
            if rc is not None:
                raise FlightError(f"{c.name} exited with {rc} while starting:\n{c.tail()}")
        if all(c.log_has(c.ready_text) for c in children if c.ready_text):
            return
        if time.monotonic() > deadline:
            late = [c.name for c in children if c.ready_text and not c.log_has(c.ready_text)]
            raise FlightError(f"{', '.join(late)} not up in time")
        time.sleep(0.05)


def _wait_matched(children: list[Child], deadline: float) -> float:
    """Wait until the recorder's log says it matched a publisher on every recorded topic.

    DDS discovery between processes started at different times can take up to one
    participant announcement period (about 3 s with Fast DDS defaults); the plant's start_delay
    must cover it, or the bag misses the first messages. Returns the time (monotonic) of the
    match; on timeout raises FlightError.
    """
    recorder = children[0]
    topics = [_topic(t) for t in (interfaces.STATE_TOPIC, interfaces.SETPOINT_TOPIC,
                                  interfaces.DIAGNOSTICS_TOPIC, interfaces.PROFILE_TOPIC,
                                  interfaces.CLOCK_TOPIC)]
    while True:
        if all(recorder.log_has(f"matched {t}: 1 publisher") for t in topics):
            return time.monotonic()
        for c in children:
            rc = c.popen.poll()
            if rc not in (None, 0):
                raise FlightError(f"{c.name} exited with {rc} while starting:\n{c.tail()}")
        if time.monotonic() > deadline:
            missing = [t for t in topics if not recorder.log_has(f"matched {t}: 1 publisher")]
            raise FlightError(f"the recorder matched no publisher on {', '.join(missing)}")
        time.sleep(0.02)


def _interrupt(signum: int, _frame: Any) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def fly_processes(opts: FlightOptions, run_dir: Path) -> dict[str, Any]:
    """Run the four processes until the recorder has the final state; returns timing facts."""
    bag_dir = run_dir / "bag"
    log_dir = run_dir / "logs"
    log_dir.mkdir(parents=True, exist_ok=True)
    env = ros_environment()
    cmds = commands(opts, bag_dir)
    children: list[Child] = []
    t0 = time.monotonic()
    previous = signal.signal(signal.SIGTERM, _interrupt)  # a SIGTERM stops the children too
    try:
        deadline = t0 + opts.timeout_s
        # The recorder first, so that it is subscribed before anything is published; then the
        # others at once (the plant waits out its start_delay before its first state).
        for name, _, _, ready in PROCESSES:
            children.append(start(name, cmds[name], env, log_dir))
            children[-1].ready_text = ready
            if name == "recorder":
                _wait_ready(children, deadline)
        _wait_ready(children, deadline)
        plant_up = time.monotonic()
        matched = _wait_matched(children, deadline)
        in_time = matched < plant_up + opts.start_delay_s
        if not in_time:
            print(f"flight: warning: the recorder matched every publisher only "
                  f"{matched - plant_up:.1f} s after the plant was up (start_delay "
                  f"{opts.start_delay_s:g} s): the bag may miss the first messages",
                  file=sys.stderr)
        recorder = children[0]
        while True:
            code = recorder.popen.poll()
            if code is not None:
                if code != 0:
                    raise FlightError(f"recorder exited with {code}:\n{recorder.tail()}")
                break
            for c in children[1:]:
                rc = c.popen.poll()
                if rc not in (None, 0):
                    raise FlightError(f"{c.name} exited with {rc}:\n{c.tail()}")
            if time.monotonic() > deadline:
                raise FlightError(f"no final state recorded within {opts.timeout_s:g} s; "
                                  f"plant log:\n{children[-1].tail()}")
            time.sleep(0.1)
        flight_s = time.monotonic() - t0
    finally:
        codes = stop(list(reversed(children)), opts.stop_timeout_s)
        signal.signal(signal.SIGTERM, previous)
    return {"flight_wall_time_s": flight_s, "exit_codes": codes,
            "recorder_matched_s": matched - t0, "recorder_matched_before_flight": in_time,
            "ros_domain_id": int(env["ROS_DOMAIN_ID"]),
            "commands": {k: " ".join(v) for k, v in cmds.items()}}


# ---------------------------------------------------------------------------- bag and summary


def read_bag(bag_dir: Path) -> tuple[dict[str, int], dict[str, list[Any]]]:
    """Message counts per topic and the decoded messages of each topic (rosbags AnyReader)."""
    from rosbags.highlevel import AnyReader

    counts: Counter[str] = Counter()
    messages: dict[str, list[Any]] = {}
    with AnyReader([bag_dir]) as reader:
        for conn, _stamp, raw in reader.messages():
            counts[conn.topic] += 1
            messages.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return dict(counts), messages


def _topic(name: str) -> str:
    return name if name.startswith("/") else "/" + name


def unique_by_step(msgs: list[Any]) -> list[Any]:
    """First message of each step, in step order (re-sent copies dropped)."""
    seen: dict[int, Any] = {}
    for m in msgs:
        seen.setdefault(int(m.step), m)
    return [seen[k] for k in sorted(seen)]


def summarize(scenario: Scenario, bag_dir: Path) -> dict[str, Any]:
    """The figures of a recorded flight, from the bag alone (plus the scenario's bounds)."""
    counts, messages = read_bag(bag_dir)
    states = unique_by_step(messages.get(_topic(interfaces.STATE_TOPIC), []))
    diagnostics = unique_by_step(messages.get(_topic(interfaces.DIAGNOSTICS_TOPIC), []))
    if not states:
        raise FlightError(f"{bag_dir}: no AircraftState recorded")
    mission = Mission(scenario)
    e_lo, e_up = (x * 1e6 for x in scenario.battery.energy_bounds_mj)
    e_margin = min(min(s.battery_energy - e_lo, e_up - s.battery_energy) for s in states)
    p_margin = math.inf
    by_step = {int(s.step): s for s in states}
    for s in states:
        nxt = by_step.get(int(s.step) + 1)
        if s.final or nxt is None or s.step >= mission.n_steps:
            continue
        b = mission.program_at(int(s.step), s.mass, s.battery_energy / 1e6).bounds
        pb = nxt.battery_power  # the power applied over step k is reported with state k+1
        p_margin = min(p_margin, pb - b.battery_power_low_mw[0] * 1e6,
                       b.battery_power_up_mw[0] * 1e6 - pb)
    first, last = states[0], states[-1]
    recorded = [int(s.step) for s in states]
    initial_mass = float(first.mass) if first.step == 0 else scenario.aircraft.initial_mass_kg
    iters = [int(d.iterations) for d in diagnostics]
    times = [float(d.solve_time) for d in diagnostics]
    bag_bytes = sum(p.stat().st_size for p in bag_dir.rglob("*") if p.is_file())
    return {
        "steps_flown": int(last.step),
        "final_state_recorded": bool(last.final),
        "states_complete": recorded == list(range(int(last.step) + 1)),
        "final_time_s": float(last.time),
        "initial_mass_kg": initial_mass,
        "final_mass_kg": float(last.mass),
        "fuel_burnt_kg": float(initial_mass - last.mass),
        "final_battery_energy_j": float(last.battery_energy),
        "final_battery_energy_mj": float(last.battery_energy / 1e6),
        "min_energy_margin_j": float(e_margin),
        "min_energy_margin_mj": float(e_margin / 1e6),
        "energy_bounds_j": [e_lo, e_up],
        "min_battery_power_margin_w": float(p_margin) if math.isfinite(p_margin) else None,
        "min_battery_power_margin_mw": float(p_margin / 1e6) if math.isfinite(p_margin)
        else None,
        "solves": len(diagnostics),
        "solver_iterations_total": int(sum(iters)),
        "solver_iterations_max": int(max(iters, default=0)),
        "solve_time_total_s": float(sum(times)),
        "solve_time_max_s": float(max(times, default=0.0)),
        "fallbacks": int(sum(bool(d.fallback) for d in diagnostics)),
        "solver_status_counts": dict(Counter(SolverStatus(int(d.status)).label
                                             for d in diagnostics)),
        "message_counts": dict(sorted(counts.items())),
        "bag_size_bytes": int(bag_bytes),
    }


def run_flight(opts: FlightOptions) -> dict[str, Any]:
    """Fly, record, summarise: writes runs/<name>/summary.json and runs/latest; returns it."""
    t0 = time.monotonic()
    name = opts.run_name()
    runs_dir = Path(opts.runs_dir)
    run_dir = runs_dir / name
    if run_dir.exists():
        raise FlightError(f"{run_dir}: exists already")
    scenario = load_scenario(opts.params_set, architecture=opts.architecture,
                             sample_interval_s=opts.sample_interval_s)
    run_dir.mkdir(parents=True)
    facts = fly_processes(opts, run_dir)
    summary: dict[str, Any] = {
        "name": name, "architecture": opts.architecture, "params_set": opts.params_set,
        "sample_interval_s": opts.sample_interval_s, "max_steps": opts.max_steps,
        "solver": opts.solver, "mission_steps": Mission(scenario).n_steps,
        "ros_domain_id": facts["ros_domain_id"],
    }
    summary.update(summarize(scenario, run_dir / "bag"))
    if opts.compare_offline and opts.max_steps == 0:
        from hybrid_em.studies.closed_loop import fly

        offline = fly(scenario, opts.solver)
        summary["offline_fuel_burnt_kg"] = float(offline.fuel_kg)
        summary["fuel_vs_offline_rel"] = float(summary["fuel_burnt_kg"] / offline.fuel_kg - 1.0)
    summary["bag"] = str(run_dir / "bag")
    summary["flight_wall_time_s"] = facts["flight_wall_time_s"]
    summary["recorder_matched_s"] = facts["recorder_matched_s"]
    summary["recorder_matched_before_flight"] = facts["recorder_matched_before_flight"]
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


def _margin(value: float | None, unit: str, tol: float) -> str:
    if value is None:
        return "n/a"
    verdict = "within bounds" if value >= -tol else "BOUND VIOLATED"
    # A margin within the tolerance is the optimum sitting on its bound: print it as 0.
    shown = 0.0 if abs(value) <= tol else value
    return f"{shown:.6g} {unit} ({verdict})"


def format_summary(s: dict[str, Any]) -> str:
    """The summary as a few human-readable lines."""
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
        f"  bag                 {s['bag']} ({s['bag_size_bytes'] / 1024:.1f} KiB)",
    ]
    lines += [f"    {topic:32s} {n:6d}" for topic, n in s["message_counts"].items()]
    lines.append(f"  wall time           {s['wall_time_s']:.1f} s "
                 f"(flight {s['flight_wall_time_s']:.1f} s), ROS_DOMAIN_ID {s['ros_domain_id']}")
    return "\n".join(lines)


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
    except (FlightError, ValueError) as exc:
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

