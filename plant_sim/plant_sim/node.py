"""Node ``plant_sim``: the aircraft and its powertrain, flown one sample interval at a time.

Publishes the (measured) AircraftState on :data:`interfaces.STATE_TOPIC` at the start of every
step of simulated time, stamped with that sim time, and /clock, and applies the
PowerSplitSetpoints from :data:`interfaces.SETPOINT_TOPIC` over the step. The physics is the
core's (:func:`hybrid_em.plant.make_plant`): the prediction model, or the point-mass dynamics
with model mismatch and sensor noise.

Two modes:

- **lockstep** (default): publish state k, wait for the setpoint with ``step == k`` (older ones
  are ignored), fly the step, publish state k+1, and so on, as fast as setpoints come. While it
  waits, the state is re-published every ``republish_period`` (a late-joining energy manager
  still gets it; it de-duplicates by step). After ``setpoint_timeout`` of wall time without an
  answer, ``timeout_policy`` decides: 'hold_last' flies the step with the last valid setpoint,
  'battery_idle' with no battery power (gas turbine alone).
- **free-running**: sim time advances at ``real_time_factor`` sim seconds per wall second; at
  the end of each step it is flown with the setpoint received for it, or else as the timeout
  policy says.

A setpoint with a NaN or infinite field (or the wrong architecture) is rejected with a warning
naming the field, and the last valid setpoint is held for that step. The last state has
``final=True`` (the end of the mission, or ``max_steps``); the node then stops stepping, logs a
summary and stays up until shut down.

All of it is a timer-driven state machine on the steady (wall) clock: no callback blocks, and
the plant itself integrates with fixed sub-steps, never wall-clock deltas.
"""

from __future__ import annotations

import dataclasses
import enum
import sys
from dataclasses import dataclass
from typing import Any

from hybrid_em_node.parameters import ParamSpec
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg

from hybrid_em.mission import Mission
from hybrid_em.params import Scenario, load_flight_plan, load_scenario
from hybrid_em.plant import PHYSICS, Plant, PlantSettings, PlantState, make_plant
from hybrid_em.setpoint import Setpoint
from hybrid_em_msgs.msg import AircraftState, PowerSplitSetpoint
from hybrid_em_node import conversions, interfaces, parameters

#: Period of the state machine's timer (wall s): the resolution of timeouts and free running.
TICK_S = 0.005
#: Reliable, keep-last 1: matches rclpy's best-effort /clock subscription and reliable ones.
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
TIMEOUT_POLICIES = ("hold_last", "battery_idle")
#: Warnings that may repeat every step are throttled to one per this many wall seconds.
WARN_THROTTLE_S = 2.0

PARAMETERS: tuple[ParamSpec, ...] = (
    *parameters.scenario_specs("energy manager"),
    ParamSpec("flight_plan_file", "",
              "YAML file with the guidance waypoints (hybrid_em flight_plan format); empty: "
              "the parameter set's flight plan (path)", read_only=True),
    ParamSpec("lockstep", True,
              "Wait for the setpoint of each step before flying it (true), or run sim time "
              "at real_time_factor (false) (1)", read_only=True),
    ParamSpec("setpoint_timeout", 10.0,
              "Lockstep: wall time to wait for the setpoint of a step before applying "
              "timeout_policy (s)", low=0.001, high=3600.0),
    ParamSpec("timeout_policy", "hold_last",
              "Setpoint missing in time: 'hold_last' flies the step with the last valid "
              "setpoint, 'battery_idle' with no battery power (gas turbine alone) (1)",
              choices=TIMEOUT_POLICIES),
    ParamSpec("real_time_factor", 60.0,
              "Free-running: simulated seconds per wall second (1)",
              read_only=True, low=0.001, high=1e6),
    ParamSpec("republish_period", 1.0,
              "Lockstep: wall time between re-publications of the state waited on (s)",
              low=0.01, high=3600.0),
    ParamSpec("physics", "prediction_model",
              "Plant physics: the MPC's prediction model, or the point-mass dynamics of "
              "Section II-A with an inner flight loop (1)", read_only=True, choices=PHYSICS),
    ParamSpec("integration_step", 1.0,
              "Point mass: fixed integration sub-step (s)", read_only=True,
              low=0.001, high=3600.0),
    ParamSpec("atmosphere", "scenario",
              "Point mass: air density; 'scenario' keeps the parameter set's model, "
              "'cruise_reference' one density, 'isa' rho(h) (1)",
              read_only=True, choices=("scenario", "cruise_reference", "isa")),
    ParamSpec("thrust_term", False,
              "Point mass: include T sin(alpha) in the lift balance (1)", read_only=True),
    ParamSpec("drag_error", 0.0,
              "Point mass: fractional bias on the drag coefficient C_D (1)",
              read_only=True, low=-0.5, high=0.5),
    ParamSpec("fuel_map_error", 0.0,
              "Point mass: fractional bias on the fuel flow (1)",
              read_only=True, low=-0.5, high=0.5),
    ParamSpec("mass_noise_std", 0.0,
              "Standard deviation of the noise on the measured mass and fuel mass (kg)",
              read_only=True, low=0.0, high=1000.0),
    ParamSpec("energy_noise_std", 0.0,
              "Standard deviation of the noise on the measured battery energy, per system (MJ)",
              read_only=True, low=0.0, high=1000.0),
    ParamSpec("seed", 0, "Seed of the sensor noise (1)", read_only=True,
              low=0, high=2**31 - 1),
    ParamSpec("start_delay", 1.0,
              "Wall time before the first state is published, so that subscribers can "
              "match (s)", read_only=True, low=0.0, high=3600.0),
    ParamSpec("max_steps", 0,
              "Steps to fly: 0 for the whole mission; fewer end the mission early (1)",
              read_only=True, low=0, high=10_000_000),
)


@dataclass(frozen=True)
class PlantSimConfig:
    """Snapshot of the node's parameters (see PARAMETERS for units and ranges)."""

    params_set: str
    """Parameter set name or scenario YAML path."""
    architecture: str
    """'parallel' or 'series'."""
    sample_interval_s: float
    """The plant's step, delta (s)."""
    flight_plan_file: str
    """Waypoint YAML; empty for the parameter set's."""
    lockstep: bool
    """Wait for each step's setpoint (True) or free-run (False)."""
    setpoint_timeout_s: float
    """Lockstep: wall time to wait for a setpoint (s)."""
    timeout_policy: str
    """'hold_last' or 'battery_idle'."""
    real_time_factor: float
    """Free-running: sim seconds per wall second."""
    republish_period_s: float
    """Lockstep: wall time between re-publications while waiting (s)."""
    physics: str
    """'prediction_model' or 'point_mass'."""
    integration_step_s: float
    """Point-mass sub-step (s)."""
    atmosphere: str
    """'scenario', 'cruise_reference' or 'isa'."""
    thrust_term: bool
    drag_error: float
    fuel_map_error: float
    mass_noise_std_kg: float
    energy_noise_std_mj: float
    seed: int
    start_delay_s: float
    """Wall time before the first state (s)."""
    max_steps: int
    """0: the whole mission."""

    @classmethod
    def from_values(cls, v: dict[str, Any]) -> "PlantSimConfig":
        return cls(
            params_set=str(v["params_set"]), architecture=str(v["architecture"]),
            sample_interval_s=float(v["sample_interval"]),
            flight_plan_file=str(v["flight_plan_file"]), lockstep=bool(v["lockstep"]),
            setpoint_timeout_s=float(v["setpoint_timeout"]),
            timeout_policy=str(v["timeout_policy"]),
            real_time_factor=float(v["real_time_factor"]),
            republish_period_s=float(v["republish_period"]), physics=str(v["physics"]),
            integration_step_s=float(v["integration_step"]), atmosphere=str(v["atmosphere"]),
            thrust_term=bool(v["thrust_term"]), drag_error=float(v["drag_error"]),
            fuel_map_error=float(v["fuel_map_error"]),
            mass_noise_std_kg=float(v["mass_noise_std"]),
            energy_noise_std_mj=float(v["energy_noise_std"]), seed=int(v["seed"]),
            start_delay_s=float(v["start_delay"]), max_steps=int(v["max_steps"]))

    def plant_settings(self) -> PlantSettings:
        """The core's plant settings (raises ConfigError on a combination the core refuses)."""
        return PlantSettings(
            physics=self.physics,  # type: ignore[arg-type]
            integration_step_s=self.integration_step_s,
            atmosphere=None if self.atmosphere == "scenario" else self.atmosphere,
            thrust_term=self.thrust_term, drag_error=self.drag_error,
            fuel_map_error=self.fuel_map_error, mass_noise_std_kg=self.mass_noise_std_kg,
            energy_noise_std_mj=self.energy_noise_std_mj, seed=self.seed)

    def scenario(self) -> Scenario:
        """The scenario flown (raises ConfigError naming the offending key)."""
        scenario = load_scenario(self.params_set, architecture=self.architecture,
                                 sample_interval_s=self.sample_interval_s)
        if self.flight_plan_file:
            scenario = scenario.replace(flight_plan=load_flight_plan(self.flight_plan_file))
        return scenario


class Phase(enum.Enum):
    """Where the state machine is."""

    STARTING = "starting"
    """Waiting out start_delay; nothing published yet."""
    WAITING = "waiting"
    """Lockstep: state k published, waiting for its setpoint."""
    RUNNING = "running"
    """Free-running: sim time advancing."""
    DONE = "done"
    """The final state is out; no more stepping."""


@dataclass(frozen=True)
class FlightStats:
    """Counters of a flight, for the summary and for tests."""

    steps: int = 0
    setpoints_applied: int = 0
    timeouts: int = 0
    rejected: int = 0
    held: int = 0
    """Steps flown with a held (last valid) setpoint after a rejection or a timeout."""
    idle: int = 0
    """Steps flown with no battery power (no setpoint yet, or the battery_idle policy)."""


class PlantSimNode(Node):
    """Simulates the aircraft: publishes its state and /clock, applies power-split setpoints."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("plant_sim", **kwargs)
        self._declared = False
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self._declare_parameters()
        self._declared = True
        self.config = PlantSimConfig.from_values(parameters.values(self, PARAMETERS))
        self.scenario = self.config.scenario()
        self.mission = Mission(self.scenario)
        self.plant: Plant = make_plant(self.mission, self.config.plant_settings())
        self.n_steps = self.mission.n_steps
        if 0 < self.config.max_steps < self.n_steps:
            self.n_steps = self.config.max_steps
        self.phase = Phase.STARTING
        self.stats = FlightStats()
        self.state: PlantState = self.plant.state
        self.states: list[PlantState] = []
        """Every state published once (not the re-publications), in order."""
        self._last_valid: Setpoint | None = None
        self._answer: Setpoint | None = None
        """Free-running: what to fly the current step with (its setpoint, or a held one)."""

        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        now = self._wall()
        self._created_at = now
        self._step_started_at = now
        self._published_at = now
        self._flight_started_at = now

        stream = interfaces.qos("stream")
        self._clock_pub = self.create_publisher(ClockMsg, interfaces.CLOCK_TOPIC, CLOCK_QOS)
        self._state_pub = self.create_publisher(AircraftState, interfaces.STATE_TOPIC, stream)
        self._setpoint_sub = self.create_subscription(
            PowerSplitSetpoint, interfaces.SETPOINT_TOPIC, self._on_setpoint, stream)
        self._timer = self.create_timer(TICK_S, self._on_tick, clock=self._steady)
        mode = "lockstep" if self.config.lockstep else \
            f"free-running x{self.config.real_time_factor:g}"
        self.get_logger().info(
            f"{self.scenario.name} {self.scenario.architecture}, delta "
            f"{self.scenario.sample_interval_s:g} s, {self.n_steps} steps, physics "
            f"{self.config.physics}, {mode}")

    # ------------------------------------------------------------------ parameters

    def _declare_parameters(self) -> None:
        """Every parameter, with its descriptor (description with units, range, read-only)."""
        parameters.declare(self, PARAMETERS)

    def _on_set_parameters(self, params: list[Any]) -> SetParametersResult:
        return parameters.on_set_result(
            self, PARAMETERS, params, self._declared,
            lambda v: PlantSimConfig.from_values(v).plant_settings())

    def _on_parameters_set(self, params: list[Any]) -> None:
        if not self._declared or not hasattr(self, "plant"):
            return
        self.config = PlantSimConfig.from_values(parameters.values(self, PARAMETERS))
        names = ", ".join(f"{p.name}={p.value!r}" for p in params)
        self.get_logger().info(f"parameters set: {names}")

    # ------------------------------------------------------------------ state machine

    def _wall(self) -> float:
        return self._steady.now().nanoseconds * 1e-9

    def _on_tick(self) -> None:
        if not self.context.ok():
            return
        now = self._wall()
        if self.phase is Phase.STARTING:
            if now - self._created_at >= self.config.start_delay_s:
                self._flight_started_at = now
                self._begin_step(now)
                self.phase = Phase.WAITING if self.config.lockstep else Phase.RUNNING
        elif self.phase is Phase.WAITING:
            if now - self._step_started_at >= self.config.setpoint_timeout_s:
                self.stats = dataclasses.replace(self.stats, timeouts=self.stats.timeouts + 1)
                self.get_logger().warning(
                    f"no setpoint for step {self.state.step} within "
                    f"{self.config.setpoint_timeout_s:g} s: {self.config.timeout_policy}",
                    throttle_duration_sec=WARN_THROTTLE_S)
                self._fly(self._fallback(), now)
            elif now - self._published_at >= self.config.republish_period_s:
                self._publish(self.state, now)
        elif self.phase is Phase.RUNNING:
            self._run_free(now)

    def _run_free(self, now: float) -> None:
        """Free-running: sim time follows the wall clock; fly the step when its time is up."""
        delta = self.scenario.sample_interval_s
        wall_per_step = delta / self.config.real_time_factor
        elapsed = now - self._step_started_at
        if elapsed < wall_per_step:
            self._publish_clock(self.state.time_s + delta * elapsed / wall_per_step)
            return
        if self._answer is None:
            self.stats = dataclasses.replace(self.stats, timeouts=self.stats.timeouts + 1)
            self.get_logger().warning(
                f"no setpoint for step {self.state.step} by the end of the step: "
                f"{self.config.timeout_policy}", throttle_duration_sec=WARN_THROTTLE_S)
            setpoint = self._fallback()
        else:
            setpoint = self._answer
        # Keep to the schedule; if far behind (a slow machine), restart it from now.
        start = self._step_started_at + wall_per_step
        self._fly(setpoint, start if now - start < wall_per_step else now)

    def _on_setpoint(self, msg: PowerSplitSetpoint) -> None:
        if self.phase not in (Phase.WAITING, Phase.RUNNING):
            return
        k = self.state.step
        if msg.step != k:
            if msg.step > k:
                self.get_logger().warning(
                    f"setpoint for step {msg.step} ignored: the plant is at step {k}",
                    throttle_duration_sec=WARN_THROTTLE_S)
            return  # an older step's (already flown): ignore
        if self.phase is Phase.RUNNING and self._answer is not None:
            return  # this step is answered already
        try:
            setpoint = conversions.setpoint_from_msg(msg)
            if setpoint.architecture != self.scenario.architecture:
                raise conversions.MessageError(
                    f"PowerSplitSetpoint.architecture={setpoint.architecture!r}: the plant is "
                    f"{self.scenario.architecture}")
        except conversions.MessageError as exc:
            self.stats = dataclasses.replace(self.stats, rejected=self.stats.rejected + 1)
            self.get_logger().warning(
                f"setpoint for step {k} rejected ({exc}); holding the last valid setpoint",
                throttle_duration_sec=WARN_THROTTLE_S)
            setpoint = self._held()
        else:
            self._last_valid = setpoint
            self.stats = dataclasses.replace(
                self.stats, setpoints_applied=self.stats.setpoints_applied + 1)
        if self.phase is Phase.WAITING:
            self._fly(setpoint, self._wall())
        else:
            self._answer = setpoint

    def _held(self) -> Setpoint | None:
        """The last valid setpoint, counted as held (None: the battery idles)."""
        if self._last_valid is None:
            self.stats = dataclasses.replace(self.stats, idle=self.stats.idle + 1)
        else:
            self.stats = dataclasses.replace(self.stats, held=self.stats.held + 1)
        return self._last_valid

    def _fallback(self) -> Setpoint | None:
        """What the timeout policy flies a step with."""
        if self.config.timeout_policy == "hold_last":
            return self._held()
        self.stats = dataclasses.replace(self.stats, idle=self.stats.idle + 1)
        return None

    def _fly(self, setpoint: Setpoint | None, now: float) -> None:
        """Fly the current step with ``setpoint`` and publish the next state."""
        if setpoint is not None:
            # The step flown is the plant's; a held setpoint keeps its powers only.
            setpoint = dataclasses.replace(setpoint, step=self.state.step)
        self.plant.advance(setpoint)
        self.stats = dataclasses.replace(self.stats, steps=self.stats.steps + 1)
        self._begin_step(now)

    def _begin_step(self, now: float) -> None:
        """Publish the plant's current state as the start of a step (or the end of the flight)."""
        state = self.plant.state
        if state.step >= self.n_steps and not state.final:
            state = dataclasses.replace(state, final=True)
        self.state = state
        self.states.append(state)
        self._answer = None
        self._step_started_at = now
        self._publish(state, now)
        if state.final:
            self.phase = Phase.DONE
            self._log_summary(now)

    def _publish_clock(self, sim_time_s: float) -> None:
        self._clock_pub.publish(ClockMsg(clock=_stamp(sim_time_s)))

    def _publish(self, state: PlantState, now: float) -> None:
        msg = conversions.state_to_msg(state, AircraftState(), self.scenario.architecture,
                                       self.scenario.aircraft.n_systems)
        msg.header.stamp = _stamp(state.time_s)
        self._publish_clock(state.time_s)
        self._state_pub.publish(msg)
        self._published_at = now

    # ------------------------------------------------------------------ summary

    def summary(self) -> dict[str, Any]:
        """The flight so far: steps, fuel, battery energy, counters (true state if noisy)."""
        true = getattr(self.plant, "true_state", self.plant.state)
        initial = self.scenario.aircraft.initial_mass_kg
        return {
            "steps": self.stats.steps, "time_s": true.time_s, "final": self.state.final,
            "fuel_burnt_kg": initial - true.mass_kg, "final_mass_kg": true.mass_kg,
            "final_energy_mj": true.energy_mj, "setpoints_applied": self.stats.setpoints_applied,
            "timeouts": self.stats.timeouts, "rejected": self.stats.rejected,
            "held": self.stats.held, "idle": self.stats.idle,
        }

    def _log_summary(self, now: float) -> None:
        s = self.summary()
        self.get_logger().info(
            f"flight over after {s['steps']} steps ({s['time_s']:g} s sim, "
            f"{now - self._flight_started_at:.2f} s wall): fuel burnt {s['fuel_burnt_kg']:.3f} "
            f"kg, final mass {s['final_mass_kg']:.3f} kg, battery {s['final_energy_mj']:.3f} MJ "
            f"per system; setpoints {s['setpoints_applied']}, timeouts {s['timeouts']}, "
            f"rejected {s['rejected']}, held {s['held']}, idle {s['idle']}")


def _stamp(sim_time_s: float) -> Any:
    return Time(nanoseconds=round(sim_time_s * 1e9)).to_msg()


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT/SIGTERM (ros2/demos style, with our own signal handling)."""
    from hybrid_em_node.node_main import run_node

    return run_node(PlantSimNode, args)


if __name__ == "__main__":
    sys.exit(main())
