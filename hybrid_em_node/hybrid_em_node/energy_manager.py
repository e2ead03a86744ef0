"""Node ``energy_manager``: the shrinking-horizon MPC of the paper as a ROS 2 node.

On every AircraftState on :data:`interfaces.STATE_TOPIC` it plans the rest of the mission from
the measured (step, mass, battery energy) with :class:`hybrid_em.mpc.ShrinkingHorizonMPC` and
publishes the first step of the plan as a PowerSplitSetpoint (answering that step) and a
SolverDiagnostics. The rules:

- one solve per step: a state re-published for a step already answered (a plant in lockstep
  re-sends while it waits) gets the same setpoint again, without a new solve; a state whose step
  is below the last one answered starts a new flight (the controller is reset);
- the final state (``final=True``) asks for nothing and is ignored;
- a state that cannot be used (a NaN or infinite field, a step outside the mission, the wrong
  architecture, a solve that raises) is rejected with a diagnostics message (status ERROR) that
  says why, and the last valid plan is held: its element for this step is published as the
  setpoint, if there is one.

The solve runs in the subscription callback (blocking CPU work; acceptable because a lockstep
plant waits for the answer, and a solve takes milliseconds to a few tenths of a second). Nothing
else blocks: parameter changes are validated at once and applied before the next solve.
``main`` spins a SingleThreadedExecutor: rclpy's MultiThreadedExecutor was measured to add
0.1-2 s of latency to single messages (a 60-step lockstep flight took 1.6-17 s of wall time
instead of 0.4 s). The subscription keeps a callback group of its own, so a multi-threaded
executor can still be used (parameter services then answer during a solve).
"""

from __future__ import annotations

import dataclasses
import sys
import threading
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node

from hybrid_em.mission import Mission
from hybrid_em.mpc import PLANNERS, MpcDecision, MpcSettings, ShrinkingHorizonMPC
from hybrid_em.params import ConfigError, load_scenario
from hybrid_em.result import SolveResult, SolverStatus
from hybrid_em.setpoint import Setpoint
from hybrid_em.solvers.admm import AdmmSettings, compile_kernel
from hybrid_em_msgs.msg import AircraftState, PowerSplitSetpoint, SolverDiagnostics

from . import conversions, interfaces, parameters
from .node_main import run_node
from .parameters import ParamSpec

_ADMM = AdmmSettings()

PARAMETERS: tuple[ParamSpec, ...] = (
    *parameters.scenario_specs("plant"),
    ParamSpec("solver", "admm",
              "Planner: 'admm' (Section V), 'oracle' (CVXPY reference) or 'constant_mass' "
              "(ADMM with the mass frozen over the horizon) (1)",
              choices=PLANNERS),
    ParamSpec("eps_rel", _ADMM.eps_rel,
              "ADMM relative tolerance on the primal and dual residuals (1)",
              low=1e-12, high=1e-1),
    ParamSpec("max_iterations", _ADMM.max_iterations,
              "ADMM iteration limit per solve (1)", low=1, high=10_000_000),
    ParamSpec("penalty_update_interval", _ADMM.penalty_update_interval,
              "ADMM iterations between adaptive penalty updates; 0 switches them off (1)",
              low=0, high=1_000_000),
    ParamSpec("warm_start", True,
              "Start each ADMM solve from the previous step's iterate, shifted (1)"),
    ParamSpec("fallback_solver", "oracle",
              "Solver tried when the primary plan is unusable and no previous plan can be "
              "held; 'none' goes straight to battery idle (1)",
              choices=("oracle", "none")),
    ParamSpec("energy_reserve", 0.0,
              "Battery energy per system kept above E_low when planning, a margin for "
              "measurement noise and model mismatch (J)", low=0.0, high=1e12),
)
STRUCTURAL = tuple(s.name for s in PARAMETERS if s.read_only)


@dataclass(frozen=True)
class EnergyManagerConfig:
    """Snapshot of the energy manager's parameters (see PARAMETERS for units and ranges)."""

    params_set: str
    """Parameter set name or scenario YAML path."""
    architecture: str
    """'parallel' or 'series'."""
    sample_interval_s: float
    """Decision interval delta (s)."""
    solver: str
    """Planner name (hybrid_em.mpc.PLANNERS)."""
    eps_rel: float
    """ADMM relative tolerance."""
    max_iterations: int
    """ADMM iteration limit per solve."""
    penalty_update_interval: int
    """ADMM adaptive penalty interval (0: off)."""
    warm_start: bool
    """Warm-start ADMM from the previous step."""
    fallback_solver: str
    """'oracle' or 'none'."""
    energy_reserve_j: float
    """Planning margin above E_low, per system (J)."""

    @classmethod
    def from_values(cls, v: dict[str, Any]) -> "EnergyManagerConfig":
        return cls(params_set=str(v["params_set"]), architecture=str(v["architecture"]),
                   sample_interval_s=float(v["sample_interval"]), solver=str(v["solver"]),
                   eps_rel=float(v["eps_rel"]), max_iterations=int(v["max_iterations"]),
                   penalty_update_interval=int(v["penalty_update_interval"]),
                   warm_start=bool(v["warm_start"]),
                   fallback_solver=str(v["fallback_solver"]),
                   energy_reserve_j=float(v["energy_reserve"]))

    def mpc_settings(self) -> MpcSettings:
        """The core's MPC settings (raises ValueError on a combination the core refuses)."""
        admm = dataclasses.replace(_ADMM, eps_rel=self.eps_rel,
                                   max_iterations=self.max_iterations,
                                   penalty_update_interval=self.penalty_update_interval)
        return MpcSettings(solver=self.solver, admm=admm, warm_start=self.warm_start,
                           fallback_solver=self.fallback_solver,
                           energy_reserve_mj=self.energy_reserve_j / conversions.J_PER_MJ)


def shifted_plan(plan: SolveResult, shift: int) -> SolveResult:
    """A plan with its first ``shift`` steps dropped (the plan as seen ``shift`` steps later)."""
    def cut(x: Any) -> Any:
        return x[shift:] if hasattr(x, "__len__") and len(x) == plan.horizon else x

    fields = {f.name: cut(getattr(plan, f.name)) for f in dataclasses.fields(plan)
              if f.name not in ("solver", "status", "message")}
    fields["fuel_kg"] = float(plan.fuel_kg) if shift == 0 else float("nan")
    return dataclasses.replace(plan, **fields)


class EnergyManagerNode(Node):
    """Answers every AircraftState with a PowerSplitSetpoint and a SolverDiagnostics."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("energy_manager", **kwargs)
        self._declared = False
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        parameters.declare(self, PARAMETERS)
        self._declared = True
        self.config = EnergyManagerConfig.from_values(parameters.values(self, PARAMETERS))
        try:
            scenario = load_scenario(self.config.params_set,
                                     architecture=self.config.architecture,
                                     sample_interval_s=self.config.sample_interval_s)
        except ConfigError as exc:
            raise ConfigError(f"params_set={self.config.params_set!r}: {exc}") from None
        self.scenario = scenario
        self.mission = Mission(scenario)
        _ = self.mission.program  # build the mission's program now: config errors surface here
        self.mpc = ShrinkingHorizonMPC(self.mission, self.config.mpc_settings())
        self._lock = threading.Lock()
        self._last_step: int | None = None
        self._last_setpoint: PowerSplitSetpoint | None = None
        self._plan: SolveResult | None = None
        self._plan_step: int | None = None
        self._rejected_step: int | None = None
        self._pending_settings: MpcSettings | None = None
        self.solves = 0
        self.rejections = 0
        self._flight_over = False

        stream = interfaces.qos("stream")
        self._setpoint_pub = self.create_publisher(PowerSplitSetpoint,
                                                   interfaces.SETPOINT_TOPIC, stream)
        self._diagnostics_pub = self.create_publisher(SolverDiagnostics,
                                                      interfaces.DIAGNOSTICS_TOPIC, stream)
        self._state_sub = self.create_subscription(
            AircraftState, interfaces.STATE_TOPIC, self._on_state, stream,
            callback_group=MutuallyExclusiveCallbackGroup())
        self.get_logger().info(
            f"{scenario.name} {scenario.architecture}, delta {scenario.sample_interval_s:g} s, "
            f"{self.mission.n_steps} steps, solver {self.config.solver}")
        # Compile the ADMM kernel as soon as the executor runs, not inside the first step.
        self._warm_up_timer = self.create_timer(0.0, self._warm_up)

    def _warm_up(self) -> None:
        self._warm_up_timer.cancel()
        self.destroy_timer(self._warm_up_timer)
        seconds = compile_kernel()
        self.get_logger().info(f"ADMM kernel ready in {seconds:.2f} s")

    # ------------------------------------------------------------------ parameters

    def _on_set_parameters(self, params: list[Any]) -> SetParametersResult:
        return parameters.on_set_result(
            self, PARAMETERS, params, self._declared,
            lambda v: EnergyManagerConfig.from_values(v).mpc_settings())

    def _on_parameters_set(self, params: list[Any]) -> None:
        if not self._declared or not hasattr(self, "mpc"):
            return
        self.config = EnergyManagerConfig.from_values(parameters.values(self, PARAMETERS))
        # Applied before the next solve, never in the middle of one (another thread).
        self._pending_settings = self.config.mpc_settings()
        names = ", ".join(f"{p.name}={p.value!r}" for p in params)
        self.get_logger().info(f"parameters set: {names}")

    # ------------------------------------------------------------------ states

    def _on_state(self, msg: AircraftState) -> None:
        if msg.final:
            if not self._flight_over:
                self._flight_over = True
                self.get_logger().info(
                    f"final state at step {msg.step}: flight over after {self.solves} solves, "
                    f"{self.rejections} rejected states")
            return
        self._flight_over = False
        with self._lock:
            self._handle_state(msg)

    def _handle_state(self, msg: AircraftState) -> None:
        if self._pending_settings is not None:
            self.mpc.settings, self._pending_settings = self._pending_settings, None
        step = int(msg.step)
        if step == self._last_step:
            if self._last_setpoint is not None:  # the plant is still waiting: answer again
                self._setpoint_pub.publish(self._last_setpoint)
            return
        if self._last_step is not None and step < self._last_step:
            self.get_logger().info(f"step {step} after {self._last_step}: a new flight, reset")
            self.mpc.reset()
            self._plan = self._plan_step = None
        try:
            state = conversions.state_from_msg(msg)
            self._check_state(msg)
            decision = self.mpc.step(step, state.mass_kg, state.energy_mj)
        except ValueError as exc:  # MessageError, ProgramError, ConfigError are ValueErrors
            self._reject(step, msg, f"rejected AircraftState at step {step}: {exc}")
            return
        self._answer(decision)

    def _check_state(self, msg: AircraftState) -> None:
        n = self.mission.n_steps
        if not 0 <= msg.step < n:
            raise conversions.MessageError(
                f"AircraftState.step={msg.step}: the mission has steps 0..{n - 1}")
        arch = conversions.architecture_name(msg.architecture)
        if arch != self.scenario.architecture:
            raise conversions.MessageError(
                f"AircraftState.architecture={arch!r}: this energy manager plans for "
                f"{self.scenario.architecture!r}")

    def _answer(self, decision: MpcDecision) -> None:
        step = decision.step
        setpoint = conversions.setpoint_to_msg(decision.setpoint, decision.result,
                                               PowerSplitSetpoint(),
                                               self.scenario.sample_interval_s)
        self._stamp(setpoint)
        diagnostics = conversions.diagnostics_to_msg(
            step, decision.result, SolverDiagnostics(), fallback=decision.fallback,
            fallback_reason=decision.fallback_reason,
            n_systems=self.scenario.aircraft.n_systems)
        self._stamp(diagnostics)
        self._plan, self._plan_step = decision.result, step
        self._last_step, self._last_setpoint = step, setpoint
        self.solves += 1
        self._setpoint_pub.publish(setpoint)
        self._diagnostics_pub.publish(diagnostics)
        if decision.fallback:
            self.get_logger().warning(f"step {step}: {decision.fallback_reason}")
        else:
            self.get_logger().debug(
                f"step {step}: {decision.result.solver} {decision.result.status.label}, "
                f"{decision.result.iterations} it, {decision.result.solve_time_s:.3f} s")

    def _reject(self, step: int, msg: AircraftState, why: str) -> None:
        self.rejections += 1
        held = self._held_setpoint(step)
        reason = "holding the last valid plan" if held is not None else \
            "no valid plan to hold: no setpoint sent"
        diagnostics = SolverDiagnostics()
        diagnostics.step = step
        diagnostics.solver = self.config.solver
        diagnostics.status = int(SolverStatus.ERROR)
        diagnostics.message = why
        diagnostics.fallback = True
        diagnostics.fallback_reason = reason
        if held is not None:
            diagnostics.horizon_length = len(held.fuel_rate_plan)
        self._stamp(diagnostics)
        if self._rejected_step != step:  # once per step, not on every re-sent copy
            self._diagnostics_pub.publish(diagnostics)
            self.get_logger().error(f"{why}; {reason}")
        self._rejected_step = step
        if held is not None:
            self._last_step, self._last_setpoint = step, held
            self._setpoint_pub.publish(held)

    def _held_setpoint(self, step: int) -> PowerSplitSetpoint | None:
        """The last valid plan's element for ``step``, or None if there is none."""
        if self._plan is None or self._plan_step is None:
            return None
        shift = step - self._plan_step
        if not 0 <= shift < self._plan.horizon:
            return None
        plan = shifted_plan(self._plan, shift)
        sp = Setpoint.from_result(plan, step)
        msg = conversions.setpoint_to_msg(sp, plan, PowerSplitSetpoint(),
                                          self.scenario.sample_interval_s)
        return self._stamp(msg)

    def _stamp(self, msg: Any) -> Any:
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = "mission"
        return msg


def main(args: list[str] | None = None) -> int:
    """Entry point ``energy_manager``: spin the node until shutdown."""
    return run_node(EnergyManagerNode, args)


if __name__ == "__main__":
    sys.exit(main())
