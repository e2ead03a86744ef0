"""Node ``energy_manager``: the shrinking-horizon MPC of the paper as a ROS 2 managed node.

Each AircraftState goes to the core's :class:`hybrid_em.session.MpcSession` (one solve per step,
a new flight on a lower step or a new flight_id, a state of another mission or an implausible
one refused, a refused state holding the last valid plan, the output guard); its answer goes
out as a PowerSplitSetpoint (with the scenario's fingerprint and the flight answered, which the
plant checks), a SolverDiagnostics and a DiagnosticArray on /diagnostics. Warnings about
answers are throttled per kind (a refusal's kind is the field it names).

The flight plan (``mission_source``): 'profile' takes the flight_plan node's served profile
(configure waits for it up to ``profile_timeout`` and fails naming the topic when none comes);
'file' (standalone) reads ``flight_plan_file``, or the parameter set's plan when that is empty.
Only one is read: with 'profile', ``flight_plan_file`` is ignored.

Lifecycle: ``configure`` loads and checks the scenario and settings and loads the solvers the
settings may use (refused, with the reason logged, on a bad one): the ADMM kernel's cached code,
the fallback (program (30) on Clarabel's own interface, no CVXPY) and, for the 'oracle' planner,
CVXPY; the seconds it took are ``solver_load_s`` on every /diagnostics status, outside every
step's ``solve_time``. Without ``autostart`` the solvers are loaded at the node's first spin,
while it is being discovered, and configure finds them loaded. ``activate`` starts answering;
``deactivate`` stops (the plant's timeout policy flies the steps); ``cleanup``/``shutdown``
release everything.
``autostart`` (read-only) configures and activates at start-up; otherwise ``ros2 lifecycle set``
or the services ``/energy_manager/change_state`` and ``/energy_manager/get_state``. A transition
the current state does not offer (``activate`` twice, an unknown id) is answered
``success=false`` and logged; the node stays in its state (:mod:`.lifecycle_guard`).

Planner settings: the ``solver_config`` YAML is the one default; a planner parameter that is set
overrides its key, one left unset does not. Changes apply from the next solve on. The solve runs
in the subscription callback, under a SingleThreadedExecutor (rclpy's MultiThreadedExecutor was
measured to add 0.1-2 s of latency to single messages).
"""

from __future__ import annotations

import gc
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from hybrid_em_ros.node_main import run_node
from hybrid_em_ros.parameters import ParamSpec
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from hybrid_em.flight_identity import foreign_flight
from hybrid_em.mission import Mission
from hybrid_em.params import (
    ConfigError,
    FlightPlan,
    Scenario,
    config_dir,
    load_flight_plan,
)
from hybrid_em.planners import PLANNERS
from hybrid_em.throttle import Throttle
from hybrid_em.units import J_PER_MJ
from hybrid_em_msgs.msg import (
    AircraftState,
    GuidanceProfile,
    PowerSplitSetpoint,
    SolverDiagnostics,
)
from hybrid_em_ros import conversions, interfaces, parameters

from .lifecycle_guard import guard_change_state

if TYPE_CHECKING:  # imported where used: the planner's modules import numba (see load_solvers)
    from hybrid_em.mpc import MpcSettings
    from hybrid_em.session import Answer, MpcSession

_UNSET = " Unset: solver_config's value."
#: One warning per kind of answer per this many wall seconds (the plant's period too).
WARN_THROTTLE_S = 2.0
#: Planner parameters: (ROS name, key in solver.yaml, factor from the ROS unit to the YAML's).
OVERRIDES = (("solver", "solver", 1), ("eps_rel", "admm.eps_rel", 1),
             ("max_iterations", "admm.max_iterations", 1),
             ("penalty_update_interval", "admm.penalty_update_interval", 1),
             ("warm_start", "warm_start", 1), ("fallback_solver", "fallback_solver", 1),
             ("energy_reserve", "energy_reserve_mj", 1 / J_PER_MJ),
             ("time_budget", "time_budget_s", 1))

PARAMETERS: tuple[ParamSpec, ...] = (
    *parameters.scenario_specs("plant"),
    *parameters.mission_source_specs(),
    ParamSpec("flight_plan_file", "",
              "mission_source 'file': YAML file with the guidance waypoints (hybrid_em "
              "flight_plan format); empty: the parameter set's flight plan (path)",
              read_only=True),
    ParamSpec("solver_config", "", "MPC and ADMM settings (hybrid_em.mpc.load_mpc_settings); "
              "empty: the package's solver.yaml (path)", read_only=True),
    ParamSpec("autostart", False, "Configure and activate at start-up, without lifecycle "
              "transitions (1)", read_only=True),
    ParamSpec("solver", None, "Planner: 'admm' (Section V), 'oracle' (CVXPY reference) or "
              "'constant_mass' (ADMM, mass frozen over the horizon) (1)." + _UNSET,
              value_type=str, choices=PLANNERS),
    ParamSpec("eps_rel", None, "ADMM relative tolerance on the residuals (1)." + _UNSET,
              value_type=float, low=1e-12, high=1e-1),
    ParamSpec("max_iterations", None, "ADMM iteration limit per solve (1)." + _UNSET,
              value_type=int, low=1, high=10_000_000),
    ParamSpec("penalty_update_interval", None, "ADMM iterations between adaptive penalty "
              "updates; 0: none (1)." + _UNSET, value_type=int, low=0, high=1_000_000),
    ParamSpec("warm_start", None, "Start each ADMM solve from the previous step's iterate (1)."
              + _UNSET, value_type=bool),
    ParamSpec("fallback_solver", None, "Tried when the primary plan is unusable and none can be "
              "held; 'none': battery idle (1)." + _UNSET, value_type=str,
              choices=("oracle", "none")),
    ParamSpec("energy_reserve", None, "Battery energy per system kept above E_low when "
              "planning, for noise and model mismatch (J)." + _UNSET, value_type=float,
              low=0.0, high=1e12),
    ParamSpec("time_budget", None, "Wall time per solve; when it runs out the best feasible "
              "plan so far is applied (status time_limit), else the held plan or the safe "
              "default; 0: no deadline (s)." + _UNSET, value_type=float, low=0.0, high=3600.0),
)


@dataclass(frozen=True)
class EnergyManagerConfig:
    """Snapshot of the energy manager's parameters (see PARAMETERS for units and ranges)."""

    params_set: str
    """Parameter set name or scenario YAML path."""
    architecture: str
    sample_interval_s: float
    solver_config: Path
    """The MPC settings file."""
    overrides: dict[str, Any]
    """Its keys set by ROS parameters (in the YAML's units)."""
    mission_source: str = "file"
    """'profile': the served profile's flight plan; 'file': flight_plan_file's."""
    flight_plan_file: str = ""
    """Waypoint YAML for mission_source 'file'; empty for the parameter set's."""
    profile_timeout_s: float = 10.0
    """Wall time configure waits for the served profile (s)."""

    @classmethod
    def from_values(cls, v: dict[str, Any]) -> EnergyManagerConfig:
        path = Path(v["solver_config"]) if v["solver_config"] else config_dir() / "solver.yaml"
        overrides = {key: v[name] if factor == 1 else v[name] * factor
                     for name, key, factor in OVERRIDES if v[name] is not None}
        if overrides.get("time_budget_s") == 0:  # a ROS parameter cannot be null
            overrides["time_budget_s"] = None
        return cls(str(v["params_set"]), str(v["architecture"]), float(v["sample_interval"]),
                   path, overrides, str(v["mission_source"]), str(v["flight_plan_file"]),
                   float(v["profile_timeout"]))

    def mpc_settings(self) -> MpcSettings:
        """The core's MPC settings (ConfigError naming the key on a value the core refuses)."""
        from hybrid_em.mpc import load_mpc_settings

        return load_mpc_settings(self.solver_config, self.overrides)

    def scenario(self) -> Scenario:
        """The scenario with the parameter set's flight plan, or flight_plan_file's when
        mission_source is 'file' and it is given (ConfigError naming the key)."""
        scenario = parameters.load_params_set(self.params_set, self.architecture,
                                              self.sample_interval_s)
        if self.mission_source == "file" and self.flight_plan_file:
            parameters.check_yaml_file("flight_plan_file", self.flight_plan_file)
            try:
                plan = load_flight_plan(self.flight_plan_file)
            except ConfigError as exc:
                raise ConfigError(f"flight_plan_file: {exc}") from None
            scenario = scenario.replace(flight_plan=plan)
        return scenario


class EnergyManagerNode(LifecycleNode):
    """Answers every AircraftState with a setpoint and diagnostics while active."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("energy_manager", **kwargs)
        guard_change_state(self)  # an invalid transition is refused, never fatal
        parameters.declare(self, PARAMETERS)
        self.add_on_set_parameters_callback(lambda params: parameters.on_set_result(
            self, PARAMETERS, params, True, self._validate))
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self.config = self._config()
        self.session: MpcSession | None = None
        self.active = False
        self.configure_error = ""
        """Why the last configure was refused ('' if it was not)."""
        self._entities: list[Any] = []
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._answered_state: tuple[tuple[int, int], tuple[float, float, float]] | None = None
        """(flight_id, step) and (mass, energy, fuel) of the last state answered."""
        self.differing_states = 0
        """States for an answered step that differed from the one answered."""
        self.foreign_states, self._followed = 0, None
        """States of another flight_id mid-mission refused (flight_identity.foreign_flight)."""
        self._throttle = Throttle(WARN_THROTTLE_S)
        """One warning per kind of answer (a refusal by the field it names) per period."""
        self.solver_load_s: dict[str, float] = {}
        """Seconds each solver took to load in this process ('admm', 'fallback', 'oracle'),
        before any step that uses it."""
        self._early_load = None
        if self.get_parameter("autostart").value:
            start(self)
        else:  # at the first spin, while the launcher discovers the node (steady: no /clock)
            self._early_load = self.create_timer(0.0, self._load_early, clock=self._steady)

    @property
    def solves(self) -> int:
        return self.session.solves if self.session else 0

    @property
    def rejections(self) -> int:
        return self.session.rejections if self.session else 0

    def _validate(self, v: dict[str, Any]) -> None:
        """Refuse parameter values the core refuses (ConfigError naming the key)."""
        settings = self._config(v).mpc_settings()
        if self.session is not None:
            from hybrid_em.mpc import check_settings

            check_settings(self.session.mpc.mission, settings)

    def _config(self, v: dict[str, Any] | None = None) -> EnergyManagerConfig:
        return EnergyManagerConfig.from_values(v or parameters.values(self, PARAMETERS))

    def _on_parameters_set(self, params: list[Any]) -> None:
        self.config = self._config()
        if self.session is not None:
            settings = self.config.mpc_settings()
            self._load_solvers(settings)  # a planner switched to: loaded before its first step
            self.session.update_settings(settings)
        self.get_logger().info("parameters set: " + ", ".join(f"{p.name}={p.value!r}"
                                                               for p in params))

    # ------------------------------------------------------------------ lifecycle

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        from hybrid_em.mpc import ShrinkingHorizonMPC
        from hybrid_em.session import MpcSession

        config = self._config()
        try:
            scenario = config.scenario()
            if config.mission_source == "profile":
                scenario = scenario.replace(flight_plan=self._served_plan(config))
            mission = Mission(scenario)
            _ = mission.program  # build the mission's program now: its errors surface here
            settings = config.mpc_settings()
            mpc = ShrinkingHorizonMPC(mission, settings)  # checks the settings on the mission
        except (ValueError, OSError) as exc:  # ConfigError, ProgramError; a directory, say
            self.configure_error = str(exc)
            self.get_logger().error(f"configure refused: {exc}")
            return TransitionCallbackReturn.FAILURE
        self.config, self.scenario, self.configure_error = config, scenario, ""
        self.session = MpcSession(mpc)
        self._load_solvers(settings)
        stream, history = interfaces.qos("stream"), interfaces.qos("history")
        self._entities = [self.create_lifecycle_publisher(cls, topic, history) for cls, topic in (
            (PowerSplitSetpoint, interfaces.SETPOINT_TOPIC),
            (SolverDiagnostics, interfaces.DIAGNOSTICS_TOPIC),
            (DiagnosticArray, interfaces.ROS_DIAGNOSTICS_TOPIC))]
        self._entities.append(self.create_subscription(AircraftState, interfaces.STATE_TOPIC,
                                                       self._on_state, stream))
        if config.mission_source == "profile":
            self._entities.append(self.create_subscription(
                GuidanceProfile, interfaces.PROFILE_TOPIC, self._on_profile,
                interfaces.qos("latched")))
        self.get_logger().info(
            f"configured: {scenario.name} {scenario.architecture}, delta "
            f"{scenario.sample_interval_s:g} s, {mission.n_steps} steps, solver "
            f"{settings.solver} ({config.solver_config}); solvers loaded in "
            + ", ".join(f"{k} {v:.3f} s" for k, v in self.solver_load_s.items()))
        return super().on_configure(state)

    def _load_early(self) -> None:
        """Once, at the first spin: load the solvers the parameters' settings name, while the
        node is being discovered and asked to configure; configure then finds them loaded
        (and a bad setting is left to configure to refuse, with its reason)."""
        if self._early_load is not None:
            self._early_load.cancel()
            self.destroy_timer(self._early_load)
            self._early_load = None
        try:
            settings = self._config().mpc_settings()
        except (ValueError, OSError):
            return
        self._load_solvers(settings)

    def _load_solvers(self, settings: MpcSettings) -> None:
        """Load the solvers ``settings`` may use that this process has not loaded yet, timing
        each into :attr:`solver_load_s` (:func:`load_solvers`)."""
        self.solver_load_s.update(load_solvers(settings, set(self.solver_load_s)))

    def _served_plan(self, config: EnergyManagerConfig) -> FlightPlan:
        """The flight plan of the served profile: the latest heard, or the transient-local one
        waited for up to profile_timeout (ConfigError naming what is missing)."""
        from rclpy.wait_for_message import wait_for_message

        ok, msg = wait_for_message(GuidanceProfile, self, interfaces.PROFILE_TOPIC,
                                   qos_profile=interfaces.qos("latched"),
                                   time_to_wait=config.profile_timeout_s)
        if not ok or msg is None:
            raise ConfigError(
                f"profile_timeout={config.profile_timeout_s:g} s: no GuidanceProfile on "
                f"{self.resolve_topic_name(interfaces.PROFILE_TOPIC)} (mission_source "
                "'profile' needs the flight_plan node's profile; is it running?)")
        try:
            return conversions.plan_from_msg(msg)
        except conversions.MessageError as exc:
            raise ConfigError(f"mission_source='profile': {exc}") from None

    def _on_profile(self, msg: GuidanceProfile) -> None:
        """A served profile: a newer revision of the plan is planned on from the next state."""
        try:
            plan = conversions.plan_from_msg(msg)
        except conversions.MessageError as exc:
            self.get_logger().error(f"flight plan refused: {exc}")
            return
        self._follow(plan)

    def _follow(self, plan: FlightPlan) -> None:
        """Rebuild the rest of the mission on ``plan`` when it is a newer revision of the plan
        planned on (its first changes the current ones): the MPC replans the shrinking horizon
        from the next state, its warm start carried over where the flight is unchanged."""
        if self.session is None:
            return
        old = self.session.mpc.mission
        current = old.scenario.flight_plan
        if plan.plan_id != current.plan_id or plan.revision <= current.revision:
            return
        from hybrid_em.amendments import amendment_of  # only a new revision needs these
        from hybrid_em.retiming import step_correspondence

        if plan.changes[:current.revision] != current.changes:
            self.get_logger().error(
                f"flight plan {plan.plan_id!r} revision {plan.revision}: its changes do not "
                f"extend revision {current.revision}'s; kept revision {current.revision}")
            return
        try:
            new = Mission(old.scenario.replace(flight_plan=plan))
            old_steps = step_correspondence(old, new, _ChangesMap(
                [amendment_of(c) for c in plan.changes[current.revision:]]))
            self.session.replace_mission(new, old_steps)
        except ValueError as exc:
            self.get_logger().error(f"flight plan {plan.plan_id!r} revision {plan.revision} "
                                    f"refused: {exc}; kept revision {current.revision}")
            return
        self.scenario = new.scenario
        self.get_logger().info(
            f"flight plan {plan.plan_id!r} revision {plan.revision}: {new.n_steps} steps "
            f"({plan.duration_s:g} s), {int((old_steps >= 0).sum())} carried over")

    def _catch_up(self, msg: AircraftState) -> None:
        """A state on a newer revision of the plan than the one planned on (its profile not
        heard yet): wait for the served profile (bounded) and follow it."""
        from rclpy.wait_for_message import wait_for_message

        identity = self.session.identity if self.session else None
        if identity is None or self.config.mission_source != "profile" \
                or msg.plan_id != identity.plan_id or msg.plan_revision <= identity.plan_revision:
            return
        ok, profile = wait_for_message(GuidanceProfile, self, interfaces.PROFILE_TOPIC,
                                       qos_profile=interfaces.qos("latched"),
                                       time_to_wait=self.config.profile_timeout_s)
        if ok and profile is not None:
            self._on_profile(profile)

    freeze_heap_on_activate = False
    """Freeze the heap out of the garbage collector on activation (set by the process's own
    entry point, never in a process that hosts other nodes or tests): the collections a
    step's allocations trigger then scan the flight's objects only, not the imports and the
    solvers loaded (the same as ``hybrid-em simulate`` and the bench)."""

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = True
        if self.freeze_heap_on_activate:
            gc.freeze()
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release the session, publishers and subscription (also on shutdown and error)."""
        self.active = False
        for entity in self._entities:
            if entity in self.subscriptions:
                self.destroy_subscription(entity)
            else:
                self.destroy_lifecycle_publisher(entity)
        self._entities, self.session = [], None
        return TransitionCallbackReturn.SUCCESS

    on_shutdown = on_error = on_cleanup

    # ------------------------------------------------------------------ states

    def _on_state(self, msg: AircraftState) -> None:
        if not self.active or self.session is None or msg.final:  # the final asks for nothing
            return
        why = foreign_flight(self._followed, int(msg.flight_id), int(msg.step))
        if why:  # another aircraft's: never answered, never a reset of this flight's plan
            self.foreign_states += 1
            suffix = self._throttle.allow("flight_id", self._steady.now().nanoseconds * 1e-9)
            if suffix is not None:
                self.get_logger().warning(f"state for step {msg.step} refused: {why}{suffix}")
            return
        self._followed = int(msg.flight_id)
        self._catch_up(msg)
        answer = conversions.answer_state(self.session, msg)
        self._note_differing(answer, msg)
        self._publish(answer, int(msg.flight_id))

    def _note_differing(self, answer: Answer, msg: AircraftState) -> None:
        """A state for a step already answered that differs from the one answered gets the
        answer given (the step is not solved twice), with a throttled warning."""
        seen = (int(msg.flight_id), int(msg.step))
        values = (float(msg.mass), float(msg.battery_energy), float(msg.fuel_mass))
        if not answer.repeated:
            self._answered_state = (seen, values)
            return
        if self._answered_state is None or self._answered_state[0] != seen \
                or self._answered_state[1] == values:
            return  # a re-sent copy of the state answered
        self.differing_states += 1
        suffix = self._throttle.allow("differing", self._steady.now().nanoseconds * 1e-9)
        if suffix is not None:
            (mass, energy, fuel), (m0, e0, f0) = values, self._answered_state[1]
            self.get_logger().warning(
                f"step {msg.step}: a different state for a step already answered (mass "
                f"{mass:.3f} kg, energy {energy:.6g} J, fuel {fuel:.3f} kg; answered: "
                f"{m0:.3f} kg, {e0:.6g} J, {f0:.3f} kg): the answer given stands{suffix}")

    def _publish(self, answer: Answer, flight_id: int = 0) -> None:
        setpoint_pub, diagnostics_pub, array_pub = self._entities[:3]
        if answer.setpoint is not None and answer.plan is not None:
            setpoint_pub.publish(self._stamp(conversions.setpoint_to_msg(
                answer.setpoint, answer.plan, PowerSplitSetpoint(),
                self.scenario.sample_interval_s, self.session.identity.fingerprint
                if self.session else 0, flight_id, *self._plan_identity())))
        if answer.repeated:  # a re-sent state: its diagnostics are out already
            return
        diagnostics = self._stamp(conversions.diagnostics_to_msg(answer, SolverDiagnostics(),
                                                                 flight_id))
        diagnostics_pub.publish(diagnostics)
        status = conversions.diagnostic_status(answer, diagnostics, DiagnosticStatus(), KeyValue,
                                               self.scenario.battery.energy_bounds_mj)
        # Loaded before the first step that uses them, outside every solve_time_s.
        status.values.append(KeyValue(key="solver_load_s",
                                      value=f"{sum(self.solver_load_s.values()):.6g}"))
        array_pub.publish(DiagnosticArray(header=diagnostics.header, status=[status]))
        if answer.reason:
            suffix = self._throttle.allow(answer.kind, self._steady.now().nanoseconds * 1e-9)
            if suffix is not None:
                self.get_logger().warning(
                    f"step {answer.step}: {answer.message}; {answer.reason}{suffix}")

    def _plan_identity(self) -> tuple[str, int]:
        """The flight plan (id, revision) the session plans on."""
        if self.session is None:
            return "", 0
        return self.session.identity.plan_id, self.session.identity.plan_revision

    def _stamp(self, msg: Any) -> Any:
        msg.header.stamp = self.get_clock().now().to_msg()  # frame_id empty: nothing spatial
        return msg


class _ChangesMap:
    """The time map of several amendments applied in order: a time of the last revision onto
    the first (None where any of them has no counterpart)."""

    def __init__(self, amendments: list[Any]) -> None:
        self.amendments = amendments

    def old_time_s(self, t_s: float) -> float | None:
        t: float | None = t_s
        for amendment in reversed(self.amendments):
            if t is None:
                return None
            t = amendment.old_time_s(t)
        return t


def load_solvers(settings: MpcSettings, loaded: set[str] | frozenset[str] = frozenset()
                 ) -> dict[str, float]:
    """Load what the steps planned with ``settings`` may need, except the names in ``loaded``;
    returns the seconds each took: 'admm' (the kernel's cached code, every planner but the
    oracle; hybrid_em.solvers.admm.compile_kernel), 'fallback' (Clarabel and a first solve,
    when the fallback is on; hybrid_em.solvers.fallback.load) and 'oracle' (CVXPY and a first
    solve, for the 'oracle' planner). Loaded at the first failed step instead, the fallback
    would take its load inside that step; CVXPY loaded in a thread competes with the first
    steps for the interpreter (a step's latency up to 0.1 s)."""
    seconds: dict[str, float] = {}
    if settings.solver != "oracle" and "admm" not in loaded:
        from hybrid_em.solvers.admm import compile_kernel

        seconds["admm"] = compile_kernel()
    if settings.fallback_solver == "oracle" and settings.solver != "oracle" \
            and "fallback" not in loaded:
        from hybrid_em.solvers import fallback

        seconds["fallback"] = fallback.load()
    if settings.solver == "oracle" and "oracle" not in loaded:
        seconds["oracle"] = _load_oracle()
    return seconds


def _load_oracle() -> float:
    """Import CVXPY and solve a 6-step instance with the oracle once; the seconds it took."""
    from hybrid_em.params import Scenario
    from hybrid_em.solvers.oracle import solve_oracle

    t0 = time.perf_counter()
    solve_oracle(Mission(Scenario(sample_interval_s=600.0)).program)
    return time.perf_counter() - t0


def start(node: EnergyManagerNode) -> None:
    """Configure and activate ``node`` in-process (what ``autostart`` does); ConfigError with
    the reason if it refuses to configure."""
    if node.trigger_configure() != TransitionCallbackReturn.SUCCESS:
        raise ConfigError(node.configure_error or "configure failed")
    node.trigger_activate()


def main(args: list[str] | None = None) -> int:
    """Entry point ``energy_manager``: spin the node until shutdown."""
    EnergyManagerNode.freeze_heap_on_activate = True  # this process hosts this node only
    return run_node(EnergyManagerNode, args)


if __name__ == "__main__":
    sys.exit(main())
