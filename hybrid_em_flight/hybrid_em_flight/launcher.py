"""Launching a flight's node processes: start, readiness from the ROS graph, stop.

Each node runs as its own process exactly as ``ros2 run`` would exec it (the command lines are
the ROS-free :func:`.flight_setup.commands`), all with the same loopback-only DDS
environment and ROS_DOMAIN_ID. :func:`fly_processes`:

1. starts all four at once: ``recorder``, ``flight_plan``, ``energy_manager`` and, with
   ``hold_plant`` (the default), ``plant_sim`` with ``hold_start:=true``: it comes up and joins
   the graph like the others but publishes no state until the launcher clears that parameter;
2. asks the energy manager (a managed node) to configure as soon as its lifecycle service is
   there, then to activate (:func:`graph_readiness.activate_managed`): its solver kernel loads
   while the others are still starting;
3. waits until the launcher's graph probe sees every endpoint of the three and the plant's, and
   the energy manager answers a parameter request;
4. then releases the plant (``hold_start:=false`` over its parameter service; without
   ``hold_plant`` its executable is started only now), which publishes state 0 once its state
   publisher has matched the energy manager's and the recorder's subscriptions;
5. waits for the recorder to exit (it stops after the final state), then stops every process
   still running by PID: SIGINT, then SIGTERM, then SIGKILL after timeouts.

With ``amendments`` (``flight --amend FILE``) the probe also sends them to the flight-plan node,
each at its step boundary, pausing the plant there (:mod:`.amending`): those due at step 0
before step 4's release, the others while step 5 waits.

The time of each phase is kept (``phases``: per process its start, imports done and node up, as
the nodes report them, :data:`node_main.TIMING_DIR_ENV`, and when the probe first saw it; the
energy manager's configure and activate; the release). With a fault plan the probe also relays
the faulted links and watches the step, and the wait of step 5 spins it while the ROS-free
:class:`~.faults.FaultSupervisor` kills and restarts nodes (see :mod:`.fault_injection`); the
plant's setpoint timeout is then short, and the bags of killed recorders are repaired at the end.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

from hybrid_em_ros.node_main import TIMING_DIR_ENV
from hybrid_em_ros.recording import repair_summary

from hybrid_em.amendments import Amendment

from . import flight_setup
from .amending import AmendmentClient, plant_arguments
from .fault_injection import FaultInjection
from .faults import relay_endpoints
from .flight_setup import ENDPOINTS, HOLD_PARAMETER, PROBE_NODE, FlightOptions, endpoints
from .graph_readiness import (
    GraphProbe,
    activate_managed,
    set_parameter,
    wait_for_endpoints,
    wait_until_responsive,
)
from .processes import (
    Child,
    FlightError,
    check_running,
    ros_environment,
    start,
    stop,
    wait_for_exit,
)

__all__ = ["FlightError", "FlightOptions", "commands", "executable", "fly_processes"]

#: Flights with amendments: the probe's spin slice (s) while the flight runs.
AMEND_POLL_S = 0.01
#: Fault flights: the probe's spin slice (s), the resolution of kills and restarts.
FAULT_POLL_S = 0.01
#: Fault flights: how long after the probe saw the final state a recorder may take to exit
#: before the flight is ended anyway (a recorder restarted too late never sees it).
FINAL_GRACE_S = 5.0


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


def share(package: str) -> Path:
    """``<prefix>/share/<package>``, where an installed package's config and launch files are."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        return Path(get_package_share_directory(package))
    except PackageNotFoundError:
        raise FlightError(f"package {package!r} is not installed (run `make build` and "
                          "source tools/ros_env.sh)") from None


def dds_profile() -> Path:
    """The loopback-only Fast DDS profile every process of a flight runs with."""
    return share("hybrid_em_flight") / "config" / "fastdds_loopback.xml"


def commands(opts: FlightOptions, bag_dir: Path) -> dict[str, list[str]]:
    """The command line of each process, with the installed executables and params files."""
    return flight_setup.commands(opts, bag_dir, executable, share)


def _interrupt(signum: int, _frame: Any) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def fly_processes(opts: FlightOptions, run_dir: Path,
                  amendments: Sequence[Amendment] = (),
                  while_stopping: Callable[[], Any] | None = None) -> dict[str, Any]:
    """Run the four processes until the recorder has the final state; returns timing facts.

    Times in the facts are seconds since the launch (the first process started); the launch
    itself is ``launch_time_ns`` (wall clock, the bag's time base). A fault flight adds
    ``faults`` (what was injected), ``bags`` (every bag directory written) and ``repairs``
    (the killed recorders' bags, repaired). With ``amendments``: ``amendments`` (each
    revision, the amendments not reached) and ``final_plan`` (the FlightPlan flown last).
    ``while_stopping`` (a flight without faults): run in a thread while the processes stop
    (their shutdown takes most of a second), once the recorder has closed its bag with the
    final state; its value is ``facts["while_stopping"]`` (its exception is raised from
    here).
    """
    scenario = None
    if amendments:
        opts, scenario = _amendment_options(opts, amendments)
    bag_dir = run_dir / "bag"
    log_dir = run_dir / "logs"
    log_dir.mkdir(parents=True, exist_ok=True)
    env = ros_environment(dds_profile())
    env[TIMING_DIR_ENV] = str(log_dir)
    cmds = commands(opts, bag_dir)
    # What a restart runs: a restarted plant is never held.
    plain = commands(dataclasses.replace(opts, hold_plant=False), bag_dir)
    expected = relay_endpoints(opts.faults, ENDPOINTS, PROBE_NODE) \
        if opts.faults else endpoints(opts.namespace)
    children: list[Child] = []
    # The launcher's own participant first: it is announcing before any child exists.
    probe = GraphProbe(env, PROBE_NODE, opts.ros_namespace)  # addresses its namespace's nodes
    client = None if scenario is None else AmendmentClient(
        probe.node, lambda t: probe.executor.spin_once(timeout_sec=t), scenario, amendments)
    launch_ns = time.time_ns()
    t0 = time.monotonic()
    deadline = t0 + opts.timeout_s
    ready_deadline = min(deadline, t0 + opts.ready_timeout_s)
    phases: dict[str, float] = {}
    injection: FaultInjection | None = None
    overlapped: Future[Any] | None = None
    exiting: list[Child] = []
    if opts.faults:
        injection = FaultInjection(opts.faults, probe, plain, env, log_dir, run_dir, t0,
                                   deadline, children=children, bags=[bag_dir])
    previous = signal.signal(signal.SIGTERM, _interrupt)  # a SIGTERM stops the children too
    try:
        first = ["recorder", "flight_plan", "energy_manager"]
        # The energy manager first: its start-up (the solver kernel's load) is the longest.
        for name in ["energy_manager", "recorder", "flight_plan"] + (
                ["plant_sim"] if opts.hold_plant else []):
            children.append(start(name, cmds[name], env, log_dir))
            phases[f"{name}.started"] = time.monotonic()
        if injection is not None:  # a kill may fire from the first state on
            injection.supervisor.current.update({c.name: c for c in children})

        def alive() -> None:
            if injection is not None:  # a node killed by the plan (from state 0 on) is no error
                injection.supervisor.check()
            else:
                check_running(children)
            _discovered(probe, children, phases)

        em: dict[str, float] = {}
        lifecycle = activate_managed(probe, "energy_manager", ready_deadline, alive, em)
        phases.update({f"energy_manager.{k}": v for k, v in em.items()})
        others = [e for name in (*first, PROBE_NODE) for e in expected.get(name, ())]
        wait_for_endpoints(probe.node, others, ready_deadline, check=alive,
                           what="recorder, flight_plan and energy_manager")
        ready = wait_until_responsive(probe, "energy_manager", ready_deadline, alive)
        if not opts.hold_plant:
            children.append(start("plant_sim", cmds["plant_sim"], env, log_dir))
            phases["plant_sim.started"] = time.monotonic()
            if injection is not None:
                injection.supervisor.current["plant_sim"] = children[-1]

        def alive_and_watching() -> None:
            alive()
            # A fault flight's probe relays and watches states from the first one on.
            if injection is not None:
                probe.executor.spin_once(timeout_sec=0.0)

        plant_ready = wait_for_endpoints(probe.node, expected["plant_sim"], ready_deadline,
                                         check=alive_and_watching, what="plant_sim")
        if client is not None:
            client.wait_ready(ready_deadline, alive_and_watching)
            client.before_release(ready_deadline, alive_and_watching)
        if opts.hold_plant:
            phases["plant_sim.released"] = set_parameter(
                probe, "plant_sim", HOLD_PARAMETER, False, ready_deadline, alive_and_watching)
        plant_started = phases.get("plant_sim.released", phases["plant_sim.started"])
        if injection is None:
            by_name = {c.name: c for c in children}
            others = [c for c in children if c.name != "recorder"]

            def late() -> str:
                return (f"no final state recorded within {opts.timeout_s:g} s; plant log:\n"
                        f"{by_name['plant_sim'].tail()}")

            if client is None:
                # Done once the recorder has closed its bag: the others stop while it exits.
                if wait_for_exit(by_name["recorder"], others, deadline, late,
                                 finished=lambda: _finished(log_dir, by_name["recorder"])):
                    exiting.append(by_name["recorder"])
            else:
                _fly_with_amendments(client, by_name["recorder"], others, deadline, late)
        else:
            injection.supervisor.current.update({c.name: c for c in children})
            _fly_with_faults(injection, deadline, opts.timeout_s)
        flight_s = time.monotonic() - t0
        if while_stopping is not None and injection is None:
            meanwhile = ThreadPoolExecutor(max_workers=1, thread_name_prefix="while_stopping")
            overlapped = meanwhile.submit(while_stopping)
            meanwhile.shutdown(wait=False)
    finally:
        stop(list(reversed(children)), opts.stop_timeout_s, exiting)
        # Per node, its last process (a restarted one's, not the killed one's).
        codes = {c.name: c.popen.poll() for c in children}
        probe.close()
        signal.signal(signal.SIGTERM, previous)
    for c in exiting:  # finished its work, then did not exit cleanly by itself
        if codes[c.name] != 0:
            raise FlightError(f"{c.name} exited with {codes[c.name]}:\n{c.tail()}")
    phases.update(_reported(log_dir, children))
    plants = [c for c in children if c.name == "plant_sim"]
    facts: dict[str, Any] = {
        "plant_log": str(plants[-1].log_path) if plants else "",
        "launch_time_ns": launch_ns, "flight_wall_time_s": flight_s,
        "ready_s": ready - t0, "plant_started_s": plant_started - t0,
        "plant_ready_s": plant_ready - t0,
        "phases_s": {k: v - t0 for k, v in sorted(phases.items(), key=lambda kv: kv[1])},
        "lifecycle": lifecycle, "exit_codes": codes,
        "ros_domain_id": int(env["ROS_DOMAIN_ID"]),
        "commands": {k: " ".join(v) for k, v in cmds.items()}}
    if client is not None:
        facts["amendments"] = client.report()
        facts["final_plan"] = client.mission.scenario.flight_plan
    if overlapped is not None:
        facts["while_stopping"] = overlapped.result()
    if injection is not None:
        facts["faults"] = injection.report()
        facts["bags"] = [str(b) for b in injection.supervisor.bags]
        facts["repairs"] = [repair_summary(b) for b in injection.supervisor.killed_bags]
    return facts


def _amendment_options(opts: FlightOptions, amendments: Sequence[Amendment]
                       ) -> tuple[FlightOptions, Any]:
    """The options of a flight with amendments (the plant paused before the first one, the
    probe among its states' readers) and its scenario; FlightError for a flight that cannot
    take them (a free-running plant, faults, a plant not held at the start)."""
    from hybrid_em.params import load_scenario

    if opts.real_time_factor > 0 or opts.faults or not opts.hold_plant:
        raise FlightError("--amend: needs a lockstep flight without faults, its plant held at "
                          "the start")
    scenario = load_scenario(opts.params_set, architecture=opts.architecture,
                             sample_interval_s=opts.sample_interval_s)
    # The energy manager's and the recorder's subscriptions of the states, and the probe's.
    extra = [*opts.extra_args.get("plant_sim", []), *plant_arguments(scenario, amendments, 3)]
    return dataclasses.replace(opts, extra_args={**opts.extra_args, "plant_sim": extra}), \
        scenario


def _fly_with_amendments(client: AmendmentClient, recorder: Child, others: list[Child],
                         deadline: float, late: Callable[[], str]) -> None:
    """Until the recorder exits (status 0): spin the probe, sending each amendment when the
    plant is paused for it; FlightError when a process fails or at the deadline."""
    def alive() -> None:
        check_running(others, allowed=(None, 0))

    while recorder.popen.poll() is None:
        alive()
        if time.monotonic() >= deadline:
            raise FlightError(late())
        client.poll(deadline, alive)
        client.spin(AMEND_POLL_S)
    if recorder.popen.returncode != 0:
        raise FlightError(f"{recorder.name} exited with {recorder.popen.returncode}:\n"
                          f"{recorder.tail()}")


def _discovered(probe: GraphProbe, children: list[Child], phases: dict[str, float]) -> None:
    """Note when the probe first sees each child's node in the graph."""
    names = {c.name for c in children} - {k.split(".")[0] for k in phases
                                           if k.endswith(".discovered")}
    if names:
        now = time.monotonic()
        for seen in probe.node_names() & names:
            phases[f"{seen}.discovered"] = now


def _finished(log_dir: Path, child: Child) -> bool:
    """Whether ``child``'s node reported ``finished`` (destroyed: the recorder's bag closed)."""
    path = log_dir / f"{child.name}-{child.popen.pid}.timing.json"
    try:
        return "finished" in json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False


def _reported(log_dir: Path, children: list[Child]) -> dict[str, float]:
    """The start-up phases the nodes reported (node_main's timing files), as monotonic
    times."""
    out: dict[str, float] = {}
    offset = time.monotonic() - time.time()
    for c in children:
        path = log_dir / f"{c.name}-{c.popen.pid}.timing.json"
        if c.name in {k.split(".")[0] for k in out} or not path.is_file():
            continue
        for key, wall in json.loads(path.read_text(encoding="utf-8")).items():
            if key != "finished":  # the start-up's phases only
                out[f"{c.name}.{key}"] = wall + offset
    return out


def _fly_with_faults(injection: FaultInjection, deadline: float, timeout_s: float) -> None:
    """A fault flight: spin the probe (relays, step watch) and fire the kills and restarts
    until the flight is over (:meth:`FaultSupervisor.finished`)."""
    sup, watch = injection.supervisor, injection.watch
    while True:
        sup.check()
        sup.poll()
        if sup.finished(watch.final_at, FINAL_GRACE_S, time.monotonic()):
            return
        if time.monotonic() >= deadline:
            raise FlightError(f"no final state within {timeout_s:g} s (last step seen "
                              f"{watch.step}); plant log:\n{sup.current['plant_sim'].tail()}")
        injection.probe.executor.spin_once(timeout_sec=FAULT_POLL_S)
