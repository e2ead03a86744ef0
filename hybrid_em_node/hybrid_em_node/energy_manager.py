"""Node ``energy_manager``: the shrinking-horizon MPC of the paper as a ROS 2 managed node.

On every AircraftState on :data:`interfaces.STATE_TOPIC` it asks the core's
:class:`hybrid_em.session.MpcSession` (one solve per step, a new flight on a lower step, a
refused state holding the last valid plan) and publishes the answer as a PowerSplitSetpoint, a
SolverDiagnostics and a diagnostic_msgs/DiagnosticArray on /diagnostics; the final state asks
for nothing. This node only converts messages to the core and back.

Lifecycle (rclpy's managed node): ``configure`` loads and checks the scenario and the settings
and compiles the ADMM kernel (a failure is logged and refused: the node stays unconfigured);
``activate`` starts answering, ``deactivate`` stops (the plant's timeout policy then flies the
steps); ``cleanup`` and ``shutdown`` release everything. With ``autostart`` (read-only) the node
configures and activates itself at start-up. Transitions: ``ros2 lifecycle set`` or the services
``/energy_manager/change_state`` and ``/energy_manager/get_state``.

Settings: config/solver.yaml (parameter ``solver_config``) is the one default; each planner
parameter given (params file, ``-p``, set_parameters) overrides its key, one left unset does
not. Run-time changes apply from the next solve on.

The solve runs in the subscription callback (blocking; a lockstep plant waits for the answer).
``main`` spins a SingleThreadedExecutor: rclpy's MultiThreadedExecutor was measured to add
0.1-2 s of latency to single messages.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from hybrid_em.mission import Mission
from hybrid_em.mpc import PLANNERS, MpcSettings, ShrinkingHorizonMPC, load_mpc_settings
from hybrid_em.params import ConfigError, Scenario, config_dir, load_scenario
from hybrid_em.session import Answer, MpcSession
from hybrid_em_msgs.msg import AircraftState, PowerSplitSetpoint, SolverDiagnostics

from . import conversions, interfaces, parameters
from .node_main import run_node
from .parameters import ParamSpec

#: Planner parameters: ROS name -> (key in solver.yaml, factor from the ROS unit to the YAML's).
OVERRIDES: dict[str, tuple[str, float]] = {
    "solver": ("solver", 1.0), "warm_start": ("warm_start", 1.0),
    "fallback_solver": ("fallback_solver", 1.0),
    "energy_reserve": ("energy_reserve_mj", 1.0 / conversions.J_PER_MJ),
    "eps_rel": ("admm.eps_rel", 1.0), "max_iterations": ("admm.max_iterations", 1.0),
    "penalty_update_interval": ("admm.penalty_update_interval", 1.0),
}
_UNSET = " Unset: the solver_config file's value."

PARAMETERS: tuple[ParamSpec, ...] = (
    *parameters.scenario_specs("plant"),
    ParamSpec("solver_config", "",
              "MPC and ADMM settings (hybrid_em.mpc.load_mpc_settings); empty: the package's "
              "solver.yaml (path)", read_only=True),
    ParamSpec("autostart", True,
              "Configure and activate at start-up, without lifecycle transitions (1)",
              read_only=True),
    ParamSpec("solver", None, "Planner: 'admm' (Section V), 'oracle' (CVXPY reference) or "
              "'constant_mass' (ADMM with the mass frozen over the horizon) (1)." + _UNSET,
              value_type=str, choices=PLANNERS),
    ParamSpec("eps_rel", None, "ADMM relative tolerance on the primal and dual residuals (1)."
              + _UNSET, value_type=float, low=1e-12, high=1e-1),
    ParamSpec("max_iterations", None, "ADMM iteration limit per solve (1)." + _UNSET,
              value_type=int, low=1, high=10_000_000),
    ParamSpec("penalty_update_interval", None, "ADMM iterations between adaptive penalty "
              "updates; 0 switches them off (1)." + _UNSET, value_type=int, low=0,
              high=1_000_000),
    ParamSpec("warm_start", None, "Start each ADMM solve from the previous step's iterate, "
              "shifted (1)." + _UNSET, value_type=bool),
    ParamSpec("fallback_solver", None, "Solver tried when the primary plan is unusable and no "
              "previous plan can be held; 'none' goes straight to battery idle (1)." + _UNSET,
              value_type=str, choices=("oracle", "none")),
    ParamSpec("energy_reserve", None, "Battery energy per system kept above E_low when "
              "planning, a margin for measurement noise and model mismatch (J)." + _UNSET,
              value_type=float, low=0.0, high=1e12),
)


@dataclass(frozen=True)
class EnergyManagerConfig:
    """Snapshot of the energy manager's parameters (see PARAMETERS for units and ranges)."""

    params_set: str
    """Parameter set name or scenario YAML path."""
    architecture: str
    """'parallel' or 'series'."""
    sample_interval_s: float
    """Decision interval delta (s)."""
    solver_config: Path
    """The MPC settings file."""
    overrides: dict[str, Any]
    """solver.yaml keys set by ROS parameters (in the YAML's units)."""

    @classmethod
    def from_values(cls, v: dict[str, Any]) -> "EnergyManagerConfig":
        path = Path(v["solver_config"]) if v["solver_config"] else config_dir() / "solver.yaml"
        overrides = {key: v[name] if factor == 1.0 else v[name] * factor
                     for name, (key, factor) in OVERRIDES.items() if v[name] is not None}
        return cls(str(v["params_set"]), str(v["architecture"]), float(v["sample_interval"]),
                   path, overrides)

    def mpc_settings(self) -> MpcSettings:
        """The core's MPC settings (ConfigError naming the key on a value the core refuses)."""
        return load_mpc_settings(self.solver_config, self.overrides)

    def scenario(self) -> Scenario:
        """The scenario planned for (ConfigError naming the key or file)."""
        try:
            return load_scenario(self.params_set, architecture=self.architecture,
                                 sample_interval_s=self.sample_interval_s)
        except ConfigError as exc:
            raise ConfigError(f"params_set={self.params_set!r}: {exc}") from None


class EnergyManagerNode(LifecycleNode):
    """Answers every AircraftState with a PowerSplitSetpoint and diagnostics while active."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("energy_manager", **kwargs)
        parameters.declare(self, PARAMETERS)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self.config = EnergyManagerConfig.from_values(parameters.values(self, PARAMETERS))
        self.session: MpcSession | None = None
        self.active = False
        self.configure_error = ""
        """Why the last configure was refused ('' if it was not)."""
        self._flight_over = False
        self._entities: list[Any] = []
        if self.get_parameter("autostart").value:
            start(self)

    @property
    def mpc(self) -> ShrinkingHorizonMPC | None:
        return None if self.session is None else self.session.mpc

    @property
    def solves(self) -> int:
        return 0 if self.session is None else self.session.solves

    @property
    def rejections(self) -> int:
        return 0 if self.session is None else self.session.rejections

    # ------------------------------------------------------------------ lifecycle

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        from hybrid_em.solvers.admm import compile_kernel

        config = EnergyManagerConfig.from_values(parameters.values(self, PARAMETERS))
        try:
            scenario = config.scenario()
            mission = Mission(scenario)
            _ = mission.program  # build the mission's program now: its errors surface here
            settings = config.mpc_settings()
        except ValueError as exc:  # ConfigError, ProgramError
            self.configure_error = str(exc)
            self.get_logger().error(f"configure refused: {exc}")
            return TransitionCallbackReturn.FAILURE
        self.configure_error = ""
        self.config, self.scenario, self.mission = config, scenario, mission
        self.session = MpcSession(ShrinkingHorizonMPC(mission, settings))
        seconds = compile_kernel()
        stream = interfaces.qos("stream")
        self._setpoint_pub = self.create_lifecycle_publisher(
            PowerSplitSetpoint, interfaces.SETPOINT_TOPIC, stream)
        self._diagnostics_pub = self.create_lifecycle_publisher(
            SolverDiagnostics, interfaces.DIAGNOSTICS_TOPIC, stream)
        self._ros_diagnostics_pub = self.create_lifecycle_publisher(
            DiagnosticArray, interfaces.ROS_DIAGNOSTICS_TOPIC, stream)
        self._entities = [self._setpoint_pub, self._diagnostics_pub, self._ros_diagnostics_pub,
                          self.create_subscription(AircraftState, interfaces.STATE_TOPIC,
                                                   self._on_state, stream)]
        self.get_logger().info(
            f"configured: {scenario.name} {scenario.architecture}, delta "
            f"{scenario.sample_interval_s:g} s, {mission.n_steps} steps, solver "
            f"{settings.solver} ({config.solver_config}); ADMM kernel ready in {seconds:.2f} s")
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = True
        self.get_logger().info("active: answering states")
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        self.get_logger().info("inactive: states are not answered")
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release()
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release()
        return super().on_shutdown(state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def _release(self) -> None:
        self.active = False
        for entity in self._entities:
            if entity in self.subscriptions:
                self.destroy_subscription(entity)
            else:
                self.destroy_lifecycle_publisher(entity)
        self._entities = []
        self.session = None

    # ------------------------------------------------------------------ parameters

    def _on_set_parameters(self, params: list[Any]) -> Any:
        return parameters.on_set_result(
            self, PARAMETERS, params, True,
            lambda v: EnergyManagerConfig.from_values(v).mpc_settings())

    def _on_parameters_set(self, params: list[Any]) -> None:
        self.config = EnergyManagerConfig.from_values(parameters.values(self, PARAMETERS))
        if self.session is not None:
            self.session.update_settings(self.config.mpc_settings())
        names = ", ".join(f"{p.name}={p.value!r}" for p in params)
        self.get_logger().info(f"parameters set: {names}")

    # ------------------------------------------------------------------ states

    def _on_state(self, msg: AircraftState) -> None:
        if not self.active or self.session is None:
            return
        if msg.final:
            if not self._flight_over:
                self._flight_over = True
                self.get_logger().info(
                    f"final state at step {msg.step}: flight over after {self.solves} solves, "
                    f"{self.rejections} rejected states")
            return
        self._flight_over = False
        step = int(msg.step)
        try:
            state = conversions.state_from_msg(msg)
            architecture = conversions.architecture_name(msg.architecture)
        except conversions.MessageError as exc:
            answer = self.session.refuse(step, f"rejected AircraftState at step {step}: {exc}")
        else:
            answer = self.session.handle(step, state.mass_kg, state.energy_mj, architecture)
        self._publish(answer)

    def _publish(self, answer: Answer) -> None:
        if answer.setpoint is not None and answer.plan is not None:
            self._setpoint_pub.publish(self._stamp(conversions.setpoint_to_msg(
                answer.setpoint, answer.plan, PowerSplitSetpoint(),
                self.scenario.sample_interval_s)))
        if answer.repeated:  # a re-sent state: its diagnostics are out already
            return
        diagnostics = self._stamp(conversions.diagnostics_to_msg(answer, SolverDiagnostics()))
        self._diagnostics_pub.publish(diagnostics)
        status = conversions.fill_diagnostic_status(
            DiagnosticStatus(), answer, diagnostics, self.scenario.battery.energy_bounds_mj,
            KeyValue)
        self._ros_diagnostics_pub.publish(DiagnosticArray(header=diagnostics.header,
                                                          status=[status]))
        if answer.reason:
            log = self.get_logger().error if answer.decision is None else \
                self.get_logger().warning
            log(f"step {answer.step}: {answer.message}; {answer.reason}")

    def _stamp(self, msg: Any) -> Any:
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = "mission"
        return msg


def start(node: EnergyManagerNode) -> None:
    """Configure and activate ``node`` in-process (what ``autostart`` does); ConfigError with
    the reason if it refuses to configure."""
    if node.trigger_configure() != TransitionCallbackReturn.SUCCESS:
        raise ConfigError(node.configure_error or "configure failed")
    if node.trigger_activate() != TransitionCallbackReturn.SUCCESS:
        raise ConfigError("energy_manager: activate failed")


def main(args: list[str] | None = None) -> int:
    """Entry point ``energy_manager``: spin the node until shutdown."""
    return run_node(EnergyManagerNode, args)


if __name__ == "__main__":
    sys.exit(main())
