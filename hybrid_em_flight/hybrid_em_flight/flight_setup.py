"""What a flight of separate node processes runs (``make flight``): its options, the processes
and their command lines, and the graph endpoints each must show before the flight starts.

ROS-free: the command lines are strings (``<exe> --ros-args ...``, what ``ros2 run`` execs), the
executables are found by the caller (``executable(package, name)``), and the topic names are the
hybrid_em_msgs interfaces' (``hybrid_em_ros.interfaces``, checked equal by the tests).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

from hybrid_em import names
from hybrid_em.units import J_PER_MJ, W_PER_MW

from .faults import RELAY_CONSUMERS, FaultPlan, remap_args
from .readiness import Endpoint, EndpointKind

#: The topics as the graph shows them in a flight in the root namespace.
STATE, SETPOINT, DIAGNOSTICS, PROFILE, CLOCK = (
    names.absolute(t) for t in (names.STATE_TOPIC, names.SETPOINT_TOPIC,
                                names.DIAGNOSTICS_TOPIC, names.PROFILE_TOPIC, names.CLOCK_TOPIC))

#: The noisy plant's true states (ground truth for the record).
TRUE_STATE = names.absolute(names.TRUE_STATE_TOPIC)

#: A flight namespace: one ROS name token, which is also the folder of its outputs.
NAMESPACE_PATTERN = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
#: The absolute topics that a flight in a namespace moves into it (``-r /clock:=/ac1/clock``):
#: each aircraft has its own simulated time and its own ROS diagnostics.
NAMESPACED_GLOBALS = (names.CLOCK_TOPIC, names.ROS_DIAGNOSTICS_TOPIC)


def ros_namespace(namespace: str) -> str:
    """The ROS namespace of a flight's ``namespace`` option: '/' for '', else '/<namespace>'."""
    return "/" + namespace if namespace else "/"


def topic(name: str, namespace: str = "") -> str:
    """A hybrid-em topic as the graph shows it in the flight of ``namespace`` ('' the root one):
    the node-relative ones in it, and /clock and /diagnostics moved into it
    (:data:`NAMESPACED_GLOBALS`)."""
    ns = ros_namespace(namespace)
    if name in NAMESPACED_GLOBALS and namespace:
        return ns + name
    return names.absolute(name, ns)


def namespace_args(namespace: str) -> list[str]:
    """The ``--ros-args`` that put a node of the flight in ``namespace`` ('' none): ``__ns`` and
    the remaps of :data:`NAMESPACED_GLOBALS`."""
    if not namespace:
        return []
    out = ["-r", f"__ns:={ros_namespace(namespace)}"]
    for name in NAMESPACED_GLOBALS:
        out += ["-r", f"{name}:={topic(name, namespace)}"]
    return out

#: Node processes: name -> (package, executable), in start order.
PROCESSES = {
    names.RECORDER_NODE: ("hybrid_em_node", "recorder"),
    names.FLIGHT_PLAN_NODE: ("hybrid_em_node", "flight_plan"),
    names.ENERGY_MANAGER_NODE: ("hybrid_em_node", "energy_manager"),
    names.PLANT_NODE: ("plant_sim", "plant_sim"),
}
#: The ROS params file of each node process: (package, file under its share/<package>/).
PARAMS_FILES = {
    names.FLIGHT_PLAN_NODE: ("hybrid_em_node", "config/flight_plan.yaml"),
    names.ENERGY_MANAGER_NODE: ("hybrid_em_node", "config/energy_manager.yaml"),
    names.PLANT_NODE: ("plant_sim", "config/plant_sim.yaml"),
}
#: Name of the launcher's probe node (a fault flight's relays are its endpoints).
PROBE_NODE = "flight_launcher"
#: The plant's parameter that holds its first state back until the launcher clears it.
HOLD_PARAMETER = "hold_start"
#: The plant's parameter bounding how many steps it runs ahead of the recorder, and its value in
#: a flight: one step, so that a killed recorder has every state up to its kill on disk and its
#: restart finds the flight waiting (it gets the steps so far from the publishers' history).
LEAD_PARAMETER, RECORDER_LEAD = "recorder_lead", 1


def endpoints(namespace: str = "") -> dict[str, tuple[Endpoint, ...]]:
    """What each node of the flight in ``namespace`` ('' the root one) must have in the graph
    before the flight may start (the nodes of that namespace, on its topics)."""
    ns = ros_namespace(namespace)
    state, setpoint, diagnostics, profile, clock = (
        topic(t, namespace) for t in (names.STATE_TOPIC, names.SETPOINT_TOPIC,
                                      names.DIAGNOSTICS_TOPIC, names.PROFILE_TOPIC,
                                      names.CLOCK_TOPIC))

    def e(node: str, kind: EndpointKind, on: str) -> Endpoint:
        return Endpoint(node, kind, on, ns)

    return {
        "recorder": tuple(e("recorder", "subscription", t)
                          for t in (state, setpoint, diagnostics, profile, clock)),
        "flight_plan": (e("flight_plan", "publisher", profile),),
        "energy_manager": (e("energy_manager", "subscription", state),
                           e("energy_manager", "publisher", setpoint),
                           e("energy_manager", "publisher", diagnostics)),
        "plant_sim": (e("plant_sim", "publisher", state),
                      e("plant_sim", "publisher", clock),
                      e("plant_sim", "subscription", setpoint)),
    }


#: What each node must have in the graph before a flight in the root namespace may start.
ENDPOINTS: dict[str, tuple[Endpoint, ...]] = endpoints()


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
    start_delay_s: float = 0.0
    """The plant's start_delay (s), after its release: besides it, the plant waits until its
    state publisher has matched the energy manager's and the recorder's subscriptions
    (wait_for_subscribers); the energy manager's setpoint publisher matching the plant's
    subscription is seen by the probe before the release, and re-publication of the state
    covers a miss."""
    setpoint_timeout_s: float = 60.0
    """The plant's setpoint_timeout: generous, so that a slow first solve (JIT compilation,
    a loaded machine) is waited for rather than flown with the timeout policy (s)."""
    solver: str = "admm"
    """energy_manager solver."""
    time_budget_s: float = 0.0
    """energy_manager time_budget: wall time per solve (s); 0: none (its configured one)."""
    compare_offline: bool = True
    """Also fly the mission offline (hybrid_em.studies.closed_loop.fly); report the difference."""
    republish_period_s: float = 0.25
    """The plant's republish_period: how soon a state nobody answered goes out again (s), the
    cost of a first state that found the energy manager not yet matched."""
    hold_plant: bool = True
    """Start the plant's process with the others, its first state held (HOLD_PARAMETER) until
    the others are ready, so that its start-up and discovery overlap theirs; False: start its
    executable only then."""
    stop_timeout_s: float = 5.0
    """Per-signal wait when stopping processes (SIGINT, then SIGTERM, then SIGKILL)."""
    extra_args: dict[str, list[str]] = field(default_factory=dict)
    """More ``--ros-args`` arguments per process name (e.g. ``{"plant_sim": ["-p", "x:=1"]}``)."""
    faults: FaultPlan = field(default_factory=FaultPlan)
    """Kills, drops and delays to inject (hybrid_em_flight.faults); empty: a clean flight."""
    fault_setpoint_timeout_s: float = 1.0
    """The plant's setpoint_timeout in a fault flight (s): short, so that steps without an
    energy manager are flown on the timeout policy within a bounded wall time."""
    timeout_policy: str = ""
    """The plant's timeout_policy ('hold_last' or 'battery_idle'); empty: its configured one."""
    disturbed: int | None = None
    """A disturbed flight (:func:`disturbed_plant`) of this seed: the point-mass plant with the
    drag and fuel-map errors, sensor and report noise and power disturbance the
    disturbed-flights study draws for its first flight with this seed, and the energy manager
    with that study's estimator settings; None: the configured plant."""
    solver_config: str = ""
    """The energy manager's solver_config (a YAML path); empty: its configured one."""
    namespace: str = ""
    """The flight's ROS namespace (one name token, e.g. 'ac1'): every node and topic of the
    flight under /<namespace> (also its /clock and /diagnostics, :data:`NAMESPACED_GLOBALS`),
    the launcher's requests to the nodes there, its outputs in runs/<name>/<namespace>/;
    '' (the default): the root namespace, outputs in runs/<name>/."""
    real_time_factor: float = 0.0
    """0: the plant flies in lockstep (state k, then the setpoint of step k; never more than
    RECORDER_LEAD steps ahead of the recorder); > 0: it runs free at this many simulated
    seconds per wall second, each step flown with the setpoint received for it by its end."""

    def __post_init__(self) -> None:
        if self.namespace and not NAMESPACE_PATTERN.fullmatch(self.namespace):
            raise ValueError(f"namespace={self.namespace!r}: must be one ROS name token (a "
                             "letter, then letters, digits or '_'), e.g. ac1")
        if self.namespace and self.faults:
            raise ValueError(f"namespace={self.namespace!r}: a fault flight (kills, drops, "
                             "delays) runs in the root namespace only")
        if not (math.isfinite(self.real_time_factor) and self.real_time_factor >= 0):
            raise ValueError(f"real_time_factor={self.real_time_factor!r}: must be >= 0 "
                             "(0: lockstep)")
        if self.disturbed is not None and not 0 <= self.disturbed <= MAX_DISTURBED_SEED:
            raise ValueError(f"disturbed={self.disturbed!r}: must be a seed within 0 and "
                             f"{MAX_DISTURBED_SEED}")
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
        if not (math.isfinite(self.time_budget_s) and self.time_budget_s >= 0):
            raise ValueError(f"time_budget_s={self.time_budget_s}: must be >= 0 (0: none)")
        if not self.start_delay_s >= 0:
            raise ValueError(f"start_delay_s={self.start_delay_s}: must be >= 0")
        if self.timeout_policy not in ("", "hold_last", "battery_idle"):
            raise ValueError(f"timeout_policy={self.timeout_policy!r}: must be hold_last or "
                             "battery_idle (or empty: the plant's own)")
        unknown = {f.topic for f in self.faults.links} - set(RELAY_CONSUMERS)
        if unknown:
            raise ValueError(f"faults: no relay for {sorted(unknown)}; topics with one: "
                             f"{list(RELAY_CONSUMERS)}")
        unknown = set(self.extra_args) - set(PROCESSES)
        if unknown:
            raise ValueError(f"extra_args: unknown process(es) {sorted(unknown)}; "
                             f"must be among {list(PROCESSES)}")

    @property
    def ros_namespace(self) -> str:
        """The flight's ROS namespace ('/' or '/<namespace>')."""
        return ros_namespace(self.namespace)

    def output_dir(self, name: str) -> Path:
        """Where the flight of run ``name`` writes: runs_dir/name[/namespace]."""
        run = Path(self.runs_dir) / name
        return run / self.namespace if self.namespace else run

    def run_name(self) -> str:
        if self.name:
            return self.name
        params = Path(self.params_set).stem if self.params_set.endswith(".yaml") \
            else self.params_set
        stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
        return f"{self.architecture}-{params}-d{self.sample_interval_s:g}-{stamp}"


#: The largest --disturbed seed: its plant seed (seed * 1_000_003) stays within the plant's range.
MAX_DISTURBED_SEED = 2**40

#: The plant's noise and disturbance parameters: (ROS name, PlantSettings field, factor from the
#: core's unit to the parameter's).
PLANT_DISTURBANCE_PARAMETERS = (
    ("physics", "physics", None), ("drag_error", "drag_error", 1.0),
    ("fuel_map_error", "fuel_map_error", 1.0), ("mass_noise_std", "mass_noise_std_kg", 1.0),
    ("energy_noise_std", "energy_noise_std_mj", J_PER_MJ),
    ("fuel_rate_noise_std", "fuel_rate_noise_std_kg_s", 1.0),
    ("drive_power_noise_std", "drive_power_noise_std_mw", W_PER_MW),
    ("battery_power_noise_std", "battery_power_noise_std_mw", W_PER_MW),
    ("power_disturbance_std", "power_disturbance_std", 1.0),
    ("power_disturbance_time", "power_disturbance_time_s", 1.0), ("seed", "seed", 0))


def point_latest(runs_dir: Path, name: str) -> None:
    """Point ``runs_dir/latest`` at the run ``name``, atomically (the flights of a fleet finish
    at the same time)."""
    import os

    fresh = Path(runs_dir) / f".latest-{os.getpid()}"
    fresh.unlink(missing_ok=True)
    fresh.symlink_to(name)
    os.replace(fresh, Path(runs_dir) / "latest")


def disturbed_plant(seed: int) -> dict[str, Any]:
    """The PlantSettings fields of a disturbed flight: the first flight of
    ``hybrid-em study disturbed-flights --seed SEED`` (its drag and fuel-map errors, its plant
    seed, sensor and report noise, power disturbance), integrated in Python as the plant node
    does."""
    from hybrid_em.studies.disturbed_flights import first_flight, plant_of

    drag, fuel, plant_seed = first_flight(seed)
    plant = plant_of(drag, fuel, plant_seed, {"physics": "point_mass"})
    plant["compiled"] = False
    return plant


def disturbed_controller() -> dict[str, Any]:
    """The MpcSettings keys of a disturbed flight's energy manager: the disturbed-flights
    study's controller (estimator on, its sensor model, reserve and drag offset, the propulsor
    bound over each step)."""
    from hybrid_em.studies.disturbed_flights import controller

    return controller()


def plant_args(plant: dict[str, Any]) -> list[str]:
    """``-p`` arguments setting the plant node's noise and disturbance parameters from
    PlantSettings fields (SI units)."""
    out = []
    for name, key, factor in PLANT_DISTURBANCE_PARAMETERS:
        if key not in plant:
            continue
        value = plant[key]
        literal = str(value) if factor is None else str(int(value)) if factor == 0 \
            else ros_double(float(value) * factor)
        out += ["-p", f"{name}:={literal}"]
    return out


def ros_double(x: float) -> str:
    """A ROS parameter literal that parses as a double (60 -> '60.0')."""
    s = repr(float(x))
    return s if any(c in s for c in ".en") else s + ".0"


def commands(opts: FlightOptions, bag_dir: Path, executable: Callable[[str, str], Path],
             share: Callable[[str], Path]) -> dict[str, list[str]]:
    """The command line of each process; ``executable(package, name)`` is the installed file
    that ``ros2 run package name`` execs, ``share(package)`` the package's share directory
    (where its params file is, :data:`PARAMS_FILES`)."""
    delta = ros_double(opts.sample_interval_s)
    common_sim = ["-p", "use_sim_time:=true"]
    # The flight plan node is the one source of the mission: both fly and plan by its profile.
    served = ["-p", "mission_source:=profile"]
    timeout = opts.fault_setpoint_timeout_s if opts.faults else opts.setpoint_timeout_s
    policy = ["-p", f"timeout_policy:={opts.timeout_policy}"] if opts.timeout_policy else []
    hold = ["-p", f"{HOLD_PARAMETER}:=true"] if opts.hold_plant else []
    remaps = remap_args(opts.faults)

    def params_file(node: str) -> list[str]:
        package, name = PARAMS_FILES[node]
        path = share(package) / name
        return ["--params-file", str(path)] if path.is_file() else []

    args = {
        "recorder": ["-p", f"bag_path:={bag_dir}", "-p", "stop_on_final:=true"],
        "flight_plan": params_file(names.FLIGHT_PLAN_NODE) + common_sim + [
            "-p", f"sample_interval:={delta}", "-p", f"params_set:={opts.params_set}",
            "-p", f"architecture:={opts.architecture}"],
        # autostart:=false: the energy manager waits for the launcher's configure and
        # activate through the lifecycle services.
        "energy_manager": params_file(names.ENERGY_MANAGER_NODE) + common_sim + [
            "-p", f"params_set:={opts.params_set}", "-p", f"architecture:={opts.architecture}",
            "-p", f"sample_interval:={delta}", "-p", f"solver:={opts.solver}",
            "-p", "autostart:=false", *served,
            *(["-p", f"time_budget:={ros_double(opts.time_budget_s)}"]
              if opts.time_budget_s > 0 else []),
            *(["-p", f"solver_config:={opts.solver_config}"] if opts.solver_config else [])],
        "plant_sim": params_file(names.PLANT_NODE) + [
            "-p", f"params_set:={opts.params_set}", "-p", f"architecture:={opts.architecture}",
            "-p", f"sample_interval:={delta}", *served,
            *(["-p", "lockstep:=false", "-p",
               f"real_time_factor:={ros_double(opts.real_time_factor)}"]
              if opts.real_time_factor > 0 else ["-p", "lockstep:=true"]),
            "-p", f"max_steps:={opts.max_steps}",
            "-p", f"setpoint_timeout:={ros_double(timeout)}",
            "-p", f"start_delay:={ros_double(opts.start_delay_s)}",
            # The subscriptions of the state to be matched: the energy manager's and the
            # recorder's; in a fault flight also the probe's step watch (and the relay's in
            # place of the energy manager's when the state's link is relayed).
            "-p", f"wait_for_subscribers:={3 if opts.faults else 2}",
            # Never more than a step ahead of the recorder (a fault flight's launcher sets 0
            # once it has killed the recorder for good).
            "-p", f"recorder_lead:={RECORDER_LEAD}",
            "-p", f"republish_period:={ros_double(opts.republish_period_s)}", *policy, *hold,
            *(plant_args(disturbed_plant(opts.disturbed)) if opts.disturbed is not None
              else [])],
    }
    placed = namespace_args(opts.namespace)
    return {name: [str(executable(package, exe)), "--ros-args", *placed, *args[name],
                   *remaps.get(name, []), *opts.extra_args.get(name, [])]
            for name, (package, exe) in PROCESSES.items()}
