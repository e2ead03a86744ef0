"""Launching a flight's node processes: environment, command lines, start, readiness, stop.

Each node runs as its own process exactly as ``ros2 run`` would exec it
(``install/<pkg>/lib/<pkg>/<exe> --ros-args ...``), all with the same loopback-only DDS
environment and ROS_DOMAIN_ID. :func:`fly_processes`:

1. starts ``recorder``, ``flight_plan`` and ``energy_manager`` at once;
2. brings the energy manager (a managed node) to ACTIVE through its lifecycle services
   (:func:`graph_readiness.activate_managed`: configure, then activate);
3. waits until the launcher's graph probe sees every endpoint of the three (the recorder's five
   subscriptions, the profile publisher, the energy manager's state subscription and its two
   publishers), and until the energy manager answers a parameter request (it is spinning and
   its solver kernel is warm: :func:`graph_readiness.wait_until_responsive`);
4. only then lets ``plant_sim`` (lockstep) join the graph: everyone it talks to is up and
   announcing, so its discovery takes a few announcement rounds (tools/dds/fastdds_loopback.xml),
   which its ``start_delay`` covers; the wait for its endpoints is reported, and its lockstep
   re-publication is the safety net if its first state still finds no subscriber. With
   ``preload_plant`` (the default) its process was started in step 1 already, by a stub that
   imports the node's modules (1-2 s of a node's start-up, scipy and the core) and then waits
   for the launcher's go on stdin before it runs the installed executable itself, unchanged;
   without it the executable is started only now, exactly as ``ros2 run`` would;
5. waits for the recorder to exit (it stops after the final state), then stops every process
   still running by PID: SIGINT, then SIGTERM, then SIGKILL after timeouts.

With a fault plan (``FlightOptions.faults``) the probe also relays the faulted links and watches
the step, and the wait of step 5 spins it while :class:`faults.FaultSupervisor` kills and
restarts nodes (see :mod:`hybrid_em_node.faults`); the flight ends when the recorder exits, or,
with no recorder left running, when the probe sees the final state. The plant's setpoint
timeout is then short (``fault_setpoint_timeout_s``), so that a dead energy manager costs a
second per step, not a minute. The bags of killed recorders are repaired at the end.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

from hybrid_em.faults import FaultPlan
from hybrid_em.params import config_dir
from hybrid_em.processes import (
    Child,
    FlightError,
    check_running,
    preload_command,
    ros_environment,
    start,
    stop,
)
from hybrid_em.recording import BagError, repair_bag

from . import faults as fault_injection
from . import interfaces
from .graph_readiness import (
    Endpoint,
    GraphProbe,
    activate_managed,
    wait_for_endpoints,
    wait_until_responsive,
)

#: The module whose import a preloaded plant does ahead of the go.
PLANT_MODULE = "plant_sim.node"

#: Node processes: name -> (package, executable), in start order.
PROCESSES = {
    "recorder": ("hybrid_em_node", "recorder"),
    "flight_plan": ("hybrid_em_node", "flight_plan"),
    "energy_manager": ("hybrid_em_node", "energy_manager"),
    "plant_sim": ("plant_sim", "plant_sim"),
}


#: Slice of the wait for the recorder's exit (s): how soon another child's failure is seen.
EXIT_POLL_S = 0.1
#: Fault flights: the probe's spin slice (s), the resolution of kills and restarts.
FAULT_POLL_S = 0.01
#: Fault flights: how long after the probe saw the final state a recorder may take to exit
#: before the flight is ended anyway (a recorder restarted too late never sees it).
FINAL_GRACE_S = 5.0
#: Name of the launcher's probe node (the relays' endpoints are its own).
PROBE_NODE = "flight_launcher"


def _topic(name: str) -> str:
    return name if name.startswith("/") else "/" + name


STATE, SETPOINT, DIAGNOSTICS, PROFILE, CLOCK = (_topic(t) for t in (
    interfaces.STATE_TOPIC, interfaces.SETPOINT_TOPIC, interfaces.DIAGNOSTICS_TOPIC,
    interfaces.PROFILE_TOPIC, interfaces.CLOCK_TOPIC))

#: What each node must have in the graph before the flight may start.
ENDPOINTS: dict[str, tuple[Endpoint, ...]] = {
    "recorder": tuple(Endpoint("recorder", "subscription", t)
                      for t in (STATE, SETPOINT, DIAGNOSTICS, PROFILE, CLOCK)),
    "flight_plan": (Endpoint("flight_plan", "publisher", PROFILE),),
    "energy_manager": (Endpoint("energy_manager", "subscription", STATE),
                       Endpoint("energy_manager", "publisher", SETPOINT),
                       Endpoint("energy_manager", "publisher", DIAGNOSTICS)),
    "plant_sim": (Endpoint("plant_sim", "publisher", STATE),
                  Endpoint("plant_sim", "publisher", CLOCK),
                  Endpoint("plant_sim", "subscription", SETPOINT)),
}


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
    """Wall-time budget for the flight itself (launch to final state recorded)."""
    ready_timeout_s: float = 300.0
    """Budget for the processes to come up (launch to every endpoint in the graph and the
    energy manager active): generous, since its configure compiles the ADMM kernel when numba's
    cache does not hold it yet (a minute or more on two loaded cores)."""
    start_delay_s: float = 0.2
    """The plant's start_delay (s): besides it, the plant waits until its state publisher has
    matched the energy manager's and the recorder's subscriptions (wait_for_subscribers), so
    this only covers the reverse direction (the energy manager's setpoint publisher matching
    the plant's subscription; re-publication of the state covers a miss). Measured on a loaded
    2-core machine: a participant joining three running ones matched them 0-0.4 s after
    creating its endpoints with the loopback profile's 0.1 s announcements."""
    setpoint_timeout_s: float = 60.0
    """The plant's setpoint_timeout: generous, so that a slow first solve (JIT compilation,
    a loaded machine) is waited for rather than flown with the timeout policy (s)."""
    solver: str = "admm"
    """energy_manager solver."""
    compare_offline: bool = True
    """Also fly the mission offline (hybrid_em.studies.closed_loop.fly); report the difference."""
    republish_period_s: float = 0.25
    """The plant's republish_period: how soon a state nobody answered goes out again (s), the
    cost of a first state that found the energy manager not yet matched."""
    preload_plant: bool = True
    """Start the plant's process with the others, held after its imports until the others are
    ready (see the module docstring); False: start its executable only then."""
    stop_timeout_s: float = 5.0
    """Per-signal wait when stopping processes (SIGINT, then SIGTERM, then SIGKILL)."""
    extra_args: dict[str, list[str]] = field(default_factory=dict)
    """More ``--ros-args`` arguments per process name (e.g. ``{"plant_sim": ["-p", "x:=1"]}``)."""
    faults: FaultPlan = field(default_factory=FaultPlan)
    """Kills, drops and delays to inject (hybrid_em.faults); empty: a clean flight."""
    fault_setpoint_timeout_s: float = 1.0
    """The plant's setpoint_timeout in a fault flight (s): short, so that steps without an
    energy manager are flown on the timeout policy within a bounded wall time."""
    timeout_policy: str = ""
    """The plant's timeout_policy ('hold_last' or 'battery_idle'); empty: its configured one."""

    def __post_init__(self) -> None:
        if self.architecture not in ("parallel", "series"):
            raise ValueError(f"architecture={self.architecture!r}: must be parallel or series")
        if not (math.isfinite(self.sample_interval_s) and self.sample_interval_s > 0):
            raise ValueError(f"sample_interval_s={self.sample_interval_s!r}: must be > 0")
        if self.max_steps < 0:
            raise ValueError(f"max_steps={self.max_steps}: must be >= 0")
        for name in ("timeout_s", "ready_timeout_s", "republish_period_s",
                     "fault_setpoint_timeout_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}={getattr(self, name)}: must be > 0")
        if not self.start_delay_s >= 0:
            raise ValueError(f"start_delay_s={self.start_delay_s}: must be >= 0")
        if self.timeout_policy not in ("", "hold_last", "battery_idle"):
            raise ValueError(f"timeout_policy={self.timeout_policy!r}: must be hold_last or "
                             "battery_idle (or empty: the plant's own)")
        unknown = {f.topic for f in self.faults.links} - set(fault_injection.RELAYABLE)
        if unknown:
            raise ValueError(f"faults: no relay for {sorted(unknown)}; topics with one: "
                             f"{list(fault_injection.RELAYABLE)}")
        unknown = set(self.extra_args) - set(PROCESSES)
        if unknown:
            raise ValueError(f"extra_args: unknown process(es) {sorted(unknown)}; "
                             f"must be among {list(PROCESSES)}")

    def run_name(self) -> str:
        if self.name:
            return self.name
        params = Path(self.params_set).stem if self.params_set.endswith(".yaml") \
            else self.params_set
        stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
        return f"{self.architecture}-{params}-d{self.sample_interval_s:g}-{stamp}"


# ---------------------------------------------------------------------------- environment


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
    timeout = opts.fault_setpoint_timeout_s if opts.faults else opts.setpoint_timeout_s
    policy = ["-p", f"timeout_policy:={opts.timeout_policy}"] if opts.timeout_policy else []
    remaps = fault_injection.remap_args(opts.faults)

    def params_file(name: str) -> list[str]:
        path = cfg / name
        return ["--params-file", str(path)] if path.is_file() else []

    args = {
        "recorder": ["-p", f"bag_path:={bag_dir}", "-p", "stop_on_final:=true"],
        "flight_plan": params_file("flight_plan_node.yaml") + common_sim + [
            "-p", f"sample_interval:={delta}"],
        # autostart:=false: the energy manager waits for the launcher's configure and
        # activate (activate_managed) through the lifecycle services.
        "energy_manager": params_file("energy_manager.yaml") + common_sim + [
            "-p", f"params_set:={opts.params_set}", "-p", f"architecture:={opts.architecture}",
            "-p", f"sample_interval:={delta}", "-p", f"solver:={opts.solver}",
            "-p", "autostart:=false"],
        "plant_sim": params_file("plant_sim.yaml") + [
            "-p", f"params_set:={opts.params_set}", "-p", f"architecture:={opts.architecture}",
            "-p", f"sample_interval:={delta}", "-p", "lockstep:=true",
            "-p", f"max_steps:={opts.max_steps}",
            "-p", f"setpoint_timeout:={_float(timeout)}",
            "-p", f"start_delay:={_float(opts.start_delay_s)}",
            # The subscriptions of the state to be matched: the energy manager's and the
            # recorder's; in a fault flight also the probe's step watch (and the relay's in
            # place of the energy manager's when the state's link is relayed).
            "-p", f"wait_for_subscribers:={3 if opts.faults else 2}",
            "-p", f"republish_period:={_float(opts.republish_period_s)}", *policy],
    }
    return {name: [str(executable(package, exe)), "--ros-args", *args[name],
                   *remaps.get(name, []), *opts.extra_args.get(name, [])]
            for name, (package, exe) in PROCESSES.items()}


def _interrupt(signum: int, _frame: Any) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def fly_processes(opts: FlightOptions, run_dir: Path) -> dict[str, Any]:
    """Run the four processes until the recorder has the final state; returns timing facts.

    Times in the facts are seconds since the launch (the first process started); the launch
    itself is ``launch_time_ns`` (wall clock, the bag's time base). A fault flight adds
    ``faults`` (what was injected, :meth:`faults.FaultSupervisor.report`), ``bags`` (every bag
    directory written) and ``repairs`` (the killed recorders' bags, repaired).
    """
    bag_dir = run_dir / "bag"
    log_dir = run_dir / "logs"
    log_dir.mkdir(parents=True, exist_ok=True)
    env = ros_environment(config_dir().parent / "tools" / "dds" / "fastdds_loopback.xml")
    cmds = commands(opts, bag_dir)
    plain = {k: list(v) for k, v in cmds.items()}  # what a restart runs (never the preload)
    expected = fault_injection.endpoints(opts.faults, ENDPOINTS, PROBE_NODE) if opts.faults \
        else dict(ENDPOINTS)
    children: list[Child] = []
    # The launcher's own participant first: it is announcing before any child exists, and
    # its start-up does not compete with theirs for the CPU.
    probe = GraphProbe(env, PROBE_NODE)
    launch_ns = time.time_ns()
    t0 = time.monotonic()
    deadline = t0 + opts.timeout_s
    ready_deadline = min(deadline, t0 + opts.ready_timeout_s)
    supervisor: fault_injection.FaultSupervisor | None = None
    if opts.faults:
        supervisor = fault_injection.FaultSupervisor(
            opts.faults, probe, {}, plain, env, log_dir, run_dir, t0, deadline,
            children=children, bags=[bag_dir])
        supervisor.start_relays()
    previous = signal.signal(signal.SIGTERM, _interrupt)  # a SIGTERM stops the children too
    try:
        for name in ("recorder", "flight_plan", "energy_manager"):
            children.append(start(name, cmds[name], env, log_dir))
        if opts.preload_plant:
            cmds["plant_sim"] = preload_command(cmds["plant_sim"], PLANT_MODULE)
            held = start("plant_sim", cmds["plant_sim"], env, log_dir, held=True)
            children.append(held)

        def alive() -> None:
            check_running(children)

        lifecycle = activate_managed(probe, "energy_manager", ready_deadline, alive)
        others = [e for name in ("recorder", "flight_plan", "energy_manager", PROBE_NODE)
                  for e in expected.get(name, ())]
        wait_for_endpoints(probe.node, others, ready_deadline, check=alive,
                           what="recorder, flight_plan and energy_manager")
        # The energy manager answers only after its start-up (the solver kernel's warm-up),
        # so that the first state does not wait for it.
        ready = wait_until_responsive(probe, "energy_manager", ready_deadline, alive)
        if opts.preload_plant:
            held.go()
        else:
            children.append(start("plant_sim", cmds["plant_sim"], env, log_dir))
        plant_started = time.monotonic()

        def alive_and_watching() -> None:
            alive()
            # A fault flight's probe relays and watches states from the first one on.
            if supervisor is not None:
                probe.executor.spin_once(timeout_sec=0.0)

        plant_ready = wait_for_endpoints(probe.node, expected["plant_sim"], ready_deadline,
                                         check=alive_and_watching, what="plant_sim")
        if supervisor is None:
            _wait_for_recorder(children, deadline, opts.timeout_s)
        else:
            supervisor.current.update({c.name: c for c in children})
            _fly_with_faults(supervisor, deadline, opts.timeout_s)
        flight_s = time.monotonic() - t0
    finally:
        stop(list(reversed(children)), opts.stop_timeout_s)
        # Per node, its last process (a restarted one's, not the killed one's).
        codes = {c.name: c.popen.poll() for c in children}
        probe.close()
        signal.signal(signal.SIGTERM, previous)
    facts: dict[str, Any] = {
        "launch_time_ns": launch_ns, "flight_wall_time_s": flight_s,
        "ready_s": ready - t0, "plant_started_s": plant_started - t0,
        "plant_ready_s": plant_ready - t0,
        "lifecycle": lifecycle, "exit_codes": codes,
        "ros_domain_id": int(env["ROS_DOMAIN_ID"]),
        "commands": {k: " ".join(v) for k, v in cmds.items()}}
    if supervisor is not None:
        facts["faults"] = supervisor.report()
        facts["bags"] = [str(b) for b in supervisor.bags]
        facts["repairs"] = [_repair(b) for b in supervisor.killed_bags]
    return facts


def _wait_for_recorder(children: list[Child], deadline: float, timeout_s: float) -> None:
    """A clean flight: block on the recorder's exit (children[0]), in slices that let the
    others' exits be noticed too (the launcher must not take CPU from the nodes)."""
    recorder = children[0]
    while True:
        check_running(children[1:], allowed=(None, 0))
        left = deadline - time.monotonic()
        if left <= 0:
            raise FlightError(f"no final state recorded within {timeout_s:g} s; "
                              f"plant log:\n{children[-1].tail()}")
        try:
            recorder.popen.wait(timeout=min(EXIT_POLL_S, left))
            break
        except subprocess.TimeoutExpired:
            pass
    if recorder.popen.returncode != 0:
        raise FlightError(f"recorder exited with {recorder.popen.returncode}:\n"
                          f"{recorder.tail()}")


def _fly_with_faults(sup: fault_injection.FaultSupervisor, deadline: float,
                     timeout_s: float) -> None:
    """A fault flight: spin the probe (relays, step watch) and fire the kills and restarts
    until the current recorder exits after the final state, or, with no recorder left or to
    come, until the probe has seen the final state (FINAL_GRACE_S after it at the latest)."""
    watch = sup.watch
    if watch is None:
        raise FlightError("fault flight: the supervisor's relays were not started")
    while True:
        sup.check()
        sup.poll()
        recorder = sup.current["recorder"]
        if recorder.popen.poll() == 0:
            return
        recorder_gone = "recorder" in sup.down() and not sup.restart_pending("recorder")
        if watch.final_at is not None and (
                recorder_gone or time.monotonic() - watch.final_at >= FINAL_GRACE_S):
            return
        if time.monotonic() >= deadline:
            raise FlightError(f"no final state within {timeout_s:g} s (last step seen "
                              f"{watch.step}); plant log:\n{sup.current['plant_sim'].tail()}")
        sup.probe.executor.spin_once(timeout_sec=FAULT_POLL_S)


def _repair(bag: Path) -> dict[str, Any]:
    """Repair a killed recorder's bag (hybrid_em.recording.repair_bag); what it found."""
    try:
        report = repair_bag(bag)
    except BagError as exc:
        return {"bag": str(bag), "repaired": False, "error": str(exc)}
    return {"bag": str(bag), "repaired": report.repaired, "messages": report.messages,
            "lost_bytes": report.lost_bytes,
            "backup": None if report.backup is None else str(report.backup)}
