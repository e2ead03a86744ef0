"""Node ``energy_manager``: the shrinking-horizon MPC of the paper as a ROS 2 managed node.

Each AircraftState goes to the core's :class:`hybrid_em.session.MpcSession` (one solve per step,
a new flight on a lower step or a new flight_id, a state of another mission or an implausible
one refused, a refused state holding the last valid plan, the output guard); its answer goes
out as a PowerSplitSetpoint (with the scenario's fingerprint and the flight answered, which the
plant checks), a SolverDiagnostics and a DiagnosticArray on /diagnostics. Warnings about
answers are throttled per kind (a refusal's kind is the field it names).

Lifecycle: ``configure`` loads and checks the scenario and settings and compiles the ADMM kernel
(refused, with the reason logged, on a bad one); ``activate`` starts answering; ``deactivate``
stops (the plant's timeout policy flies the steps); ``cleanup``/``shutdown`` release everything.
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

import sys
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from hybrid_em_ros.node_main import run_node
from hybrid_em_ros.parameters import ParamSpec
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from hybrid_em.mission import Mission
from hybrid_em.mpc import (
    PLANNERS,
    MpcSettings,
    ShrinkingHorizonMPC,
    check_settings,
    load_mpc_settings,
)
from hybrid_em.params import PARAMETER_SETS, ConfigError, Scenario, config_dir, load_scenario
from hybrid_em.session import Answer, MpcSession
from hybrid_em.throttle import Throttle
from hybrid_em.units import J_PER_MJ
from hybrid_em_msgs.msg import AircraftState, PowerSplitSetpoint, SolverDiagnostics
from hybrid_em_ros import conversions, interfaces, parameters

from .lifecycle_guard import guard_change_state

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

    @classmethod
    def from_values(cls, v: dict[str, Any]) -> EnergyManagerConfig:
        path = Path(v["solver_config"]) if v["solver_config"] else config_dir() / "solver.yaml"
        overrides = {key: v[name] if factor == 1 else v[name] * factor
                     for name, key, factor in OVERRIDES if v[name] is not None}
        if overrides.get("time_budget_s") == 0:  # a ROS parameter cannot be null
            overrides["time_budget_s"] = None
        return cls(str(v["params_set"]), str(v["architecture"]), float(v["sample_interval"]),
                   path, overrides)

    def mpc_settings(self) -> MpcSettings:
        """The core's MPC settings (ConfigError naming the key on a value the core refuses)."""
        return load_mpc_settings(self.solver_config, self.overrides)

    def scenario(self) -> Scenario:
        parameters.check_yaml_file("params_set", self.params_set, allow_names=PARAMETER_SETS)
        try:
            return load_scenario(self.params_set, architecture=self.architecture,
                                 sample_interval_s=self.sample_interval_s)
        except ConfigError as exc:
            raise ConfigError(f"params_set={self.params_set!r}: {exc}") from None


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
        self.preload: threading.Thread | None = None
        """The thread importing the fallback's CVXPY, started by configure (None: not needed)."""
        self._throttle = Throttle(WARN_THROTTLE_S)
        """One warning per kind of answer (a refusal by the field it names) per period."""
        if self.get_parameter("autostart").value:
            start(self)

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
            check_settings(self.session.mpc.mission, settings)

    def _config(self, v: dict[str, Any] | None = None) -> EnergyManagerConfig:
        return EnergyManagerConfig.from_values(v or parameters.values(self, PARAMETERS))

    def _on_parameters_set(self, params: list[Any]) -> None:
        self.config = self._config()
        if self.session is not None:
            self.session.update_settings(self.config.mpc_settings())
        self.get_logger().info("parameters set: " + ", ".join(f"{p.name}={p.value!r}"
                                                               for p in params))

    # ------------------------------------------------------------------ lifecycle

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        from hybrid_em.solvers.admm import compile_kernel

        config = self._config()
        try:
            scenario = config.scenario()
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
        seconds = compile_kernel()
        self.preload = preload_fallback(settings)
        stream, history = interfaces.qos("stream"), interfaces.qos("history")
        self._entities = [self.create_lifecycle_publisher(cls, topic, history) for cls, topic in (
            (PowerSplitSetpoint, interfaces.SETPOINT_TOPIC),
            (SolverDiagnostics, interfaces.DIAGNOSTICS_TOPIC),
            (DiagnosticArray, interfaces.ROS_DIAGNOSTICS_TOPIC))]
        self._entities.append(self.create_subscription(AircraftState, interfaces.STATE_TOPIC,
                                                       self._on_state, stream))
        self.get_logger().info(
            f"configured: {scenario.name} {scenario.architecture}, delta "
            f"{scenario.sample_interval_s:g} s, {mission.n_steps} steps, solver "
            f"{settings.solver} ({config.solver_config}); ADMM kernel ready in {seconds:.2f} s")
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = True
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
                if self.session else 0, flight_id)))
        if answer.repeated:  # a re-sent state: its diagnostics are out already
            return
        diagnostics = self._stamp(conversions.diagnostics_to_msg(answer, SolverDiagnostics()))
        diagnostics_pub.publish(diagnostics)
        status = conversions.diagnostic_status(answer, diagnostics, DiagnosticStatus(), KeyValue,
                                               self.scenario.battery.energy_bounds_mj)
        array_pub.publish(DiagnosticArray(header=diagnostics.header, status=[status]))
        if answer.reason:
            suffix = self._throttle.allow(answer.kind, self._steady.now().nanoseconds * 1e-9)
            if suffix is not None:
                self.get_logger().warning(
                    f"step {answer.step}: {answer.message}; {answer.reason}{suffix}")

    def _stamp(self, msg: Any) -> Any:
        msg.header.stamp = self.get_clock().now().to_msg()  # frame_id empty: nothing spatial
        return msg


def preload_fallback(settings: MpcSettings) -> threading.Thread | None:
    """Import the CVXPY reference when it may be needed (the fallback, or the planner), in a
    thread started now: imported on the first infeasible state, it takes seconds (more than a
    fault flight's setpoint timeout) to answer that state; imported inside configure, it would
    add those seconds to every start-up. A state that needs it before the import is done waits
    for Python's import lock."""
    if settings.fallback_solver != "oracle" and settings.solver != "oracle":
        return None

    def load() -> None:
        import cvxpy  # noqa: F401

    thread = threading.Thread(target=load, name="preload-cvxpy", daemon=True)
    thread.start()
    return thread


def start(node: EnergyManagerNode) -> None:
    """Configure and activate ``node`` in-process (what ``autostart`` does); ConfigError with
    the reason if it refuses to configure."""
    if node.trigger_configure() != TransitionCallbackReturn.SUCCESS:
        raise ConfigError(node.configure_error or "configure failed")
    node.trigger_activate()


def main(args: list[str] | None = None) -> int:
    """Entry point ``energy_manager``: spin the node until shutdown."""
    return run_node(EnergyManagerNode, args)


if __name__ == "__main__":
    sys.exit(main())
