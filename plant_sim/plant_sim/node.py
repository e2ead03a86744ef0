"""Node ``plant_sim``: the aircraft and its powertrain, flown one sample interval at a time.

Publishes the (measured) AircraftState on :data:`interfaces.STATE_TOPIC` at the start of every
step of simulated time, stamped with that sim time, and /clock, and applies the
PowerSplitSetpoints from :data:`interfaces.SETPOINT_TOPIC` over the step. A thin adapter: the
physics is the core's :func:`hybrid_em.plant.make_plant` (the prediction model, or the
point-mass dynamics with model mismatch and sensor noise), and when to step and with what
(lockstep or free-running, timeouts, held and rejected setpoints, the final state) is
:class:`hybrid_em.plant.stepping.PlantStepper`'s, driven by a timer on the steady (wall) clock.
No callback blocks; the plant integrates with fixed sub-steps, never wall-clock deltas.

With noisy sensors the true state goes out beside each measured one on
:data:`hybrid_em.names.TRUE_STATE_TOPIC` (for the record; the energy manager never reads it).

The flight plan (``mission_source``): 'profile' flies the flight_plan node's served profile (no
state goes out before it is heard; an error is logged after ``profile_timeout``); 'file'
(standalone) reads ``flight_plan_file``, or the parameter set's plan when that is empty. Only one
is read: with 'profile', ``flight_plan_file`` is ignored. States carry the plan's id and
revision; a setpoint planned on another revision is refused like any other mismatch.

Amendments in flight (a launcher's ``flight --amend``): with ``pause_at_step`` the plant stops
at that step once its state is out, and flies it only when the launcher moves the parameter on
(it amends the flight plan meanwhile, so the amendment takes effect at the next step boundary
exactly as offline); with ``min_plan_revision`` it flies no step before it has heard that
revision of the served profile. While stopped it holds setpoints back, times nothing out and
re-publishes nothing, as while it waits for its recorder.

Every state carries the flight's ``flight_id`` (new at each start: ``resume`` is not supported
yet) and the scenario's fingerprint, with the physical limits and excursions of the step; a
setpoint of another flight is ignored, one planned for another mission (sample interval,
fingerprint) rejected with an error and the step flown battery idle (the stepper's rules).
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from typing import Any

from hybrid_em_ros.parameters import ParamSpec
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import UInt64

from hybrid_em import names
from hybrid_em.flight_identity import ACCOUNT_PREFIX, RecorderGate
from hybrid_em.mission import Mission
from hybrid_em.params import ConfigError, Scenario, load_flight_plan
from hybrid_em.plant import PHYSICS, PlantSettings, PlantState, make_plant
from hybrid_em.plant.consistency import new_flight_id
from hybrid_em.plant.stepping import (
    TIMEOUT_POLICIES,
    Action,
    Log,
    Phase,
    PlantStepper,
    PublishClock,
    PublishState,
    SteppingSettings,
)
from hybrid_em.units import J_PER_MJ, W_PER_MW
from hybrid_em_msgs.msg import AircraftState, GuidanceProfile, PowerSplitSetpoint
from hybrid_em_ros import conversions, interfaces, parameters

__all__ = ["PARAMETERS", "Phase", "PlantSimConfig", "PlantSimNode", "main"]

#: Period of the stepper's timer (wall s): the resolution of timeouts and free running.
TICK_S = 0.005
#: Reliable, keep-last 1: matches rclpy's best-effort /clock subscription and reliable ones.
#: A wait for the recorder is logged once it has lasted this long (wall s): a normal step
#: waits a few milliseconds for the recorder's progress.
RECORDER_WAIT_LOG_S = 1.0

PARAMETERS: tuple[ParamSpec, ...] = (
    *parameters.scenario_specs("energy manager"),
    *parameters.mission_source_specs(),
    ParamSpec("flight_plan_file", "",
              "mission_source 'file': YAML file with the guidance waypoints (hybrid_em "
              "flight_plan format); empty: the parameter set's flight plan (path)",
              read_only=True),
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
    ParamSpec("real_time_factor", 60.0, "Free-running: simulated seconds per wall second (1)",
              read_only=True, low=0.001, high=1e6),
    ParamSpec("republish_period", 1.0,
              "Lockstep: wall time between re-publications of the state waited on (s)",
              low=0.01, high=3600.0),
    ParamSpec("physics", "prediction_model",
              "Plant physics: the MPC's prediction model, or the point-mass dynamics of "
              "Section II-A with an inner flight loop (1)", read_only=True, choices=PHYSICS),
    ParamSpec("integration_step", 1.0, "Point mass: fixed integration sub-step (s)",
              read_only=True, low=0.001, high=3600.0),
    ParamSpec("atmosphere", "scenario",
              "Point mass: air density; 'scenario' keeps the parameter set's model, "
              "'cruise_reference' one density, 'isa' rho(h) (1)",
              read_only=True, choices=("scenario", "cruise_reference", "isa")),
    ParamSpec("thrust_term", False,
              "Point mass: include T sin(alpha) in the lift balance (1)", read_only=True),
    ParamSpec("drag_error", 0.0, "Point mass: fractional bias on the drag coefficient C_D (1)",
              read_only=True, low=-0.5, high=0.5),
    ParamSpec("fuel_map_error", 0.0, "Point mass: fractional bias on the fuel flow (1)",
              read_only=True, low=-0.5, high=0.5),
    ParamSpec("mass_noise_std", 0.0,
              "Standard deviation of the noise on the measured mass and fuel mass (kg)",
              read_only=True, low=0.0, high=1000.0),
    ParamSpec("energy_noise_std", 0.0,
              "Standard deviation of the noise on the measured battery energy, per system (J)",
              read_only=True, low=0.0, high=1e9),
    ParamSpec("fuel_rate_noise_std", 0.0,
              "Standard deviation of the noise on the reported fuel flow, per system (kg/s)",
              read_only=True, low=0.0, high=100.0),
    ParamSpec("drive_power_noise_std", 0.0,
              "Standard deviation of the noise on the reported shaft powers (drive and gas "
              "turbine), per system (W)", read_only=True, low=0.0, high=1e9),
    ParamSpec("battery_power_noise_std", 0.0,
              "Standard deviation of the noise on the reported battery power, per system (W)",
              read_only=True, low=0.0, high=1e9),
    ParamSpec("power_disturbance_std", 0.0,
              "Point mass: relative standard deviation of the power-demand disturbance, a "
              "seeded Ornstein-Uhlenbeck process on the drive power; 0: none (1)",
              read_only=True, low=0.0, high=0.5),
    ParamSpec("power_disturbance_time", 120.0,
              "Point mass: correlation time of the power-demand disturbance (s)",
              read_only=True, low=0.001, high=1e6),
    ParamSpec("seed", 0, "Seed of the sensor noise and the power-demand disturbance (1)",
              read_only=True, low=0, high=2**62),
    ParamSpec("start_delay", 1.0,
              "Wall time before the first state is published, so that subscribers can "
              "match (s)", read_only=True, low=0.0, high=3600.0),
    ParamSpec("hold_start", False,
              "Publish no state while true: a launcher starts the plant with the other nodes "
              "and clears this once they are ready, so that the plant's start-up overlaps "
              "theirs (1)"),
    ParamSpec("wait_for_subscribers", 0,
              "Before the first state, also wait until this many subscriptions of the state "
              "topic are matched (a flight with an energy manager and a recorder: 2), so that "
              "no state goes out before its readers can hear it (1)",
              read_only=True, low=0, high=100),
    ParamSpec("recorder_lead", 0,
              "Lockstep: steps the plant may run ahead of the recorder's progress (the last "
              "state of this flight it recorded); 0: no recorder required. A killed "
              "recorder's restart then finds the flight waiting for it; a launcher sets 0 "
              "when the recorder is gone for good (1)", low=0, high=1_000_000),
    ParamSpec("pause_at_step", -1,
              "Lockstep: the step at which the plant stops once its state is out: it flies it "
              "only after this is set to another step (a launcher amends the flight plan "
              "meanwhile); no timeout, no re-publication while stopped; -1: none (1)",
              low=-1, high=10_000_000),
    ParamSpec("min_plan_revision", 0,
              "Lockstep: the plant flies no step (nor publishes its first state) before it has "
              "heard this revision of the served flight plan, however long that takes (a "
              "launcher raises it with an accepted amendment) (1)", low=0, high=1_000_000),
    ParamSpec("max_steps", 0,
              "Steps to fly: 0 for the whole mission; fewer end the mission early (1)",
              read_only=True, low=0, high=10_000_000),
    ParamSpec("resume", False,
              "Resume a flight after a restart (not supported yet: true is refused); false: "
              "a restarted plant starts a new flight, marked by a new flight_id in its "
              "states (1)", read_only=True),
)


@dataclass(frozen=True)
class PlantSimConfig:
    """Snapshot of the node's parameters as the core's settings (units in PARAMETERS)."""

    params_set: str
    """Parameter set name or scenario YAML path."""
    architecture: str
    sample_interval_s: float
    flight_plan_file: str
    """Waypoint YAML; empty for the parameter set's."""
    plant: PlantSettings
    stepping: SteppingSettings
    mission_source: str = "file"
    """'profile': the served profile's flight plan; 'file': flight_plan_file's."""
    profile_timeout_s: float = 10.0
    """Wall time after which a plant still without the served profile logs an error (s)."""

    @classmethod
    def from_values(cls, v: dict[str, Any]) -> PlantSimConfig:
        """From the parameter values (raises ConfigError on what the core refuses)."""
        atmosphere = str(v["atmosphere"])
        plant = PlantSettings(
            physics=str(v["physics"]),  # type: ignore[arg-type]
            integration_step_s=float(v["integration_step"]),
            atmosphere=None if atmosphere == "scenario" else atmosphere,
            thrust_term=bool(v["thrust_term"]), drag_error=float(v["drag_error"]),
            fuel_map_error=float(v["fuel_map_error"]),
            mass_noise_std_kg=float(v["mass_noise_std"]),
            energy_noise_std_mj=float(v["energy_noise_std"]) / J_PER_MJ,
            fuel_rate_noise_std_kg_s=float(v["fuel_rate_noise_std"]),
            drive_power_noise_std_mw=float(v["drive_power_noise_std"]) / W_PER_MW,
            battery_power_noise_std_mw=float(v["battery_power_noise_std"]) / W_PER_MW,
            power_disturbance_std=float(v["power_disturbance_std"]),
            power_disturbance_time_s=float(v["power_disturbance_time"]), seed=int(v["seed"]))
        stepping = SteppingSettings(
            lockstep=bool(v["lockstep"]), setpoint_timeout_s=float(v["setpoint_timeout"]),
            timeout_policy=str(v["timeout_policy"]),  # type: ignore[arg-type]
            real_time_factor=float(v["real_time_factor"]),
            republish_period_s=float(v["republish_period"]),
            start_delay_s=float(v["start_delay"]), max_steps=int(v["max_steps"]))
        return cls(params_set=str(v["params_set"]), architecture=str(v["architecture"]),
                   sample_interval_s=float(v["sample_interval"]),
                   flight_plan_file=str(v["flight_plan_file"]), plant=plant, stepping=stepping,
                   mission_source=str(v["mission_source"]),
                   profile_timeout_s=float(v["profile_timeout"]))

    def scenario(self) -> Scenario:
        """The scenario flown (raises ConfigError naming the offending key); with
        mission_source 'profile' its flight plan is replaced by the served one."""
        scenario = parameters.load_params_set(self.params_set, self.architecture,
                                              self.sample_interval_s)
        if self.mission_source == "file" and self.flight_plan_file:
            parameters.check_yaml_file("flight_plan_file", self.flight_plan_file)
            scenario = scenario.replace(flight_plan=load_flight_plan(self.flight_plan_file))
        return scenario


class PlantSimNode(Node):
    """Simulates the aircraft: publishes its state and /clock, applies power-split setpoints."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("plant_sim", **kwargs)
        parameters.declare(self, PARAMETERS)
        # Declared first: the callbacks only see changes after start-up (rclpy has applied the
        # descriptors' types, ranges and read-only flags by then).
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        if self.get_parameter("resume").value:
            raise ConfigError("resume=true: resuming a flight is not supported yet; a restarted "
                              "plant starts a new flight (a new flight_id in its states)")
        self.config = PlantSimConfig.from_values(parameters.values(self, PARAMETERS))
        self.scenario = self.config.scenario()
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.flight_id = new_flight_id()
        self.mission: Mission | None = None
        """The mission flown (None until the served profile is heard, mission_source
        'profile')."""
        self.stepper: PlantStepper | None = None
        self.plant: Any = None
        self.fingerprint = 0
        self._created_at = self._wall()
        self._profile_missing_logged = False
        self._profile_sub = None
        if self.config.mission_source == "profile":
            self._profile_sub = self.create_subscription(
                GuidanceProfile, interfaces.PROFILE_TOPIC, self._on_profile,
                interfaces.qos("latched"))
        else:
            self._start_mission(self.scenario)
        stream = interfaces.qos("stream")
        self._clock_pub = self.create_publisher(ClockMsg, interfaces.CLOCK_TOPIC,
                                                 interfaces.qos("clock"))
        self._state_pub = self.create_publisher(AircraftState, interfaces.STATE_TOPIC,
                                                interfaces.qos("history"))
        self._true_pub = self.create_publisher(
            AircraftState, names.TRUE_STATE_TOPIC, interfaces.qos("history")) \
            if self.config.plant.noisy else None
        """The true state beside the measured one, when the sensors are noisy (the record's
        ground truth)."""
        self._setpoint_sub = self.create_subscription(
            PowerSplitSetpoint, interfaces.SETPOINT_TOPIC, self._on_setpoint, stream)
        lead = int(self.get_parameter("recorder_lead").value)
        self.gate = RecorderGate(self.flight_id, lead if self.config.stepping.lockstep else 0)
        """The bound on running ahead of the recorder (lockstep only)."""
        self._behind_since: float | None = None
        """Wall time the recorder's progress started holding the flight back (None: it is
        not)."""
        self._wait_logged = False
        self._accounted = False
        self._stashed: list[PowerSplitSetpoint] = []
        """Setpoints held back while the gate is closed, handed to the stepper once it opens."""
        self._progress_sub = self.create_subscription(
            UInt64, interfaces.RECORDER_PROGRESS_TOPIC, self._on_progress,
            interfaces.qos("latched"))
        self._wait_for_subscribers = int(self.get_parameter("wait_for_subscribers").value)
        self.held = bool(self.get_parameter("hold_start").value)
        self.pause_at_step = int(self.get_parameter("pause_at_step").value)
        self.min_plan_revision = int(self.get_parameter("min_plan_revision").value)
        self._stopped: tuple[int, float | None] | None = None
        """The step the plant last stopped at (pause_at_step), and when it was released
        (wall s; None: not yet)."""
        self._timer = self.create_timer(TICK_S, self._on_tick, clock=self._steady)
        if self.stepper is None:
            self.get_logger().info(
                f"waiting for the flight plan on "
                f"{self.resolve_topic_name(interfaces.PROFILE_TOPIC)} (mission_source "
                f"'profile'); flight_id {self.flight_id:#010x}")

    def _start_mission(self, scenario: Scenario) -> None:
        """Build the mission, the plant and its stepper on ``scenario`` (logged)."""
        self.scenario = scenario
        self.mission = Mission(scenario)
        self.stepper = PlantStepper(make_plant(self.mission, self.config.plant),
                                    self.config.stepping, self._wall(), self.flight_id)
        self.plant = self.stepper.plant
        self.fingerprint = self.stepper.identity.fingerprint
        cfg = self.config.stepping
        mode = "lockstep" if cfg.lockstep else f"free-running x{cfg.real_time_factor:g}"
        plan = scenario.flight_plan
        self.get_logger().info(
            f"{scenario.name} {scenario.architecture}, delta "
            f"{scenario.sample_interval_s:g} s, {self.stepper.n_steps} steps, physics "
            f"{self.config.plant.physics}, {mode}; flight plan {plan.plan_id!r} revision "
            f"{plan.revision}; flight_id {self.flight_id:#010x}, scenario "
            f"fingerprint {self.fingerprint:#010x}")

    def _on_profile(self, msg: GuidanceProfile) -> None:
        """The served profile: the first one starts the mission on its flight plan; a newer
        revision of that plan is flown from the next step boundary on."""
        try:
            plan = conversions.plan_from_msg(msg)
            scenario = self.config.scenario().replace(flight_plan=plan)
        except ValueError as exc:  # MessageError, ConfigError
            self.get_logger().error(f"flight plan refused: {exc}")
            return
        if self.stepper is None:
            self._start_mission(scenario)
            return
        current = self.stepper.pending_plan()
        if plan.plan_id != current.plan_id or plan.revision <= current.revision:
            return
        mission = Mission(scenario)
        try:
            self.stepper.switch_mission(mission)
        except ValueError as exc:
            self.get_logger().error(f"flight plan {plan.plan_id!r} revision {plan.revision} "
                                    f"refused: {exc}")
            return
        self.scenario, self.mission = scenario, mission
        self.get_logger().info(
            f"flight plan {plan.plan_id!r} revision {plan.revision}: flown from the step after "
            f"{self.stepper.state.step} ({plan.duration_s:g} s)")

    # The stepper's view, for tests and the in-process flight.
    phase = property(lambda self: Phase.STARTING if self.stepper is None else
                     self.stepper.phase)
    stats = property(lambda self: self.stepper.stats)
    state = property(lambda self: self.stepper.state)
    states = property(lambda self: self.stepper.states)

    def summary(self) -> dict[str, Any]:
        """The flight so far (see PlantStepper.summary)."""
        return self.stepper.summary()

    # ------------------------------------------------------------------ parameters

    def _on_set_parameters(self, params: list[Any]) -> Any:
        return parameters.on_set_result(self, PARAMETERS, params, True,
                                        PlantSimConfig.from_values)

    def _on_parameters_set(self, params: list[Any]) -> None:
        self.held = bool(self.get_parameter("hold_start").value)
        self.pause_at_step = int(self.get_parameter("pause_at_step").value)
        self.min_plan_revision = int(self.get_parameter("min_plan_revision").value)
        if self.config.stepping.lockstep:
            self.gate.lead = int(self.get_parameter("recorder_lead").value)
        self.config = PlantSimConfig.from_values(parameters.values(self, PARAMETERS))
        if self.stepper is not None:
            self.stepper.settings = self.config.stepping
        names = ", ".join(f"{p.name}={p.value!r}" for p in params)
        self.get_logger().info(f"parameters set: {names}")

    # ------------------------------------------------------------------ stepping

    def _wall(self) -> float:
        return self._steady.now().nanoseconds * 1e-9

    def _on_tick(self) -> None:
        if not self.context.ok():
            return
        if self.stepper is None:
            if not self._profile_missing_logged and \
                    self._wall() - self._created_at >= self.config.profile_timeout_s:
                self._profile_missing_logged = True
                self.get_logger().error(
                    f"profile_timeout={self.config.profile_timeout_s:g} s: no GuidanceProfile "
                    f"on {self.resolve_topic_name(interfaces.PROFILE_TOPIC)} yet (mission_source "
                    "'profile' needs the flight_plan node's profile); still waiting")
            return
        waiting = self.held or \
            self._state_pub.get_subscription_count() < self._wait_for_subscribers
        if self.stepper.phase is Phase.STARTING and waiting:
            return  # held by the launcher, or the readers of the first state are not matched
        if self._recorder_behind() or self.paused():
            return  # no timeout, no next state: the flight waits for its recorder, or is paused
        self._hand_on_stashed()
        self._carry_out(self.stepper.tick(self._wall()))

    def _recorder_behind(self) -> bool:
        """Lockstep with a required recorder: whether the next state would run more than
        recorder_lead steps ahead of its progress (logged once per wait)."""
        behind = self.stepper.phase is Phase.WAITING and \
            not self.gate.allows(self.stepper.state.step + 1)
        now = self._wall()
        if not behind:
            if self._behind_since is not None and now - self._behind_since >= RECORDER_WAIT_LOG_S:
                self.get_logger().info(f"the recorder is at step {self.gate.recorded} again: "
                                       "flying on")
            self._behind_since, self._wait_logged = None, False
            return False
        if self._behind_since is None:
            self._behind_since = now
        elif not self._wait_logged and now - self._behind_since >= RECORDER_WAIT_LOG_S:
            self._wait_logged = True
            self.get_logger().warning(
                f"step {self.stepper.state.step}: waiting for the recorder (it has recorded "
                f"up to step {self.gate.recorded}; recorder_lead {self.gate.lead})")
        return True

    def paused(self) -> bool:
        """Lockstep: whether the plant is stopped before flying its current step (or before
        its first state): at ``pause_at_step``; released from there, until the setpoint of the
        step is in (it was held back, or is on its way; at most setpoint_timeout: the state
        is not re-published meanwhile, which an answer planned on the old revision of an
        amended plan would then answer); without the served profile of ``min_plan_revision``
        yet."""
        stepper = self.stepper
        if stepper is None or not self.config.stepping.lockstep:
            return False
        waiting, step = stepper.phase is Phase.WAITING, stepper.state.step
        if waiting and step == self.pause_at_step:
            self._stopped = (step, None)
            return True
        if waiting and self._stopped is not None and self._stopped[0] == step:
            released = self._wall() if self._stopped[1] is None else self._stopped[1]
            self._stopped = (step, released)
            if any(int(m.step) == step for m in self._stashed) or \
                    self._wall() - released >= self.config.stepping.setpoint_timeout_s:
                self._stopped = None  # flown now, with the setpoint held back (or as due)
            else:
                return True
        return stepper.phase in (Phase.STARTING, Phase.WAITING) and \
            stepper.pending_plan().revision < self.min_plan_revision

    def _on_progress(self, msg: UInt64) -> None:
        """The recorder's progress: the setpoints held back for it are handed on at once,
        rather than at the next tick (up to TICK_S later, at every step of a flight)."""
        self.gate.acknowledge(int(msg.data))
        if self._stashed and self.stepper is not None \
                and self.stepper.phase is Phase.WAITING and not self._recorder_behind() \
                and not self.paused():
            self._hand_on_stashed()

    def _hand_on_stashed(self) -> None:
        """The setpoints held back (for the recorder, or a pause) taken now, in order."""
        stashed, self._stashed = self._stashed, []
        for msg in stashed:
            self._on_setpoint(msg)

    def _on_setpoint(self, msg: PowerSplitSetpoint) -> None:
        if self.stepper is None:
            return  # no mission yet: no state was published, no setpoint answers one
        if self._recorder_behind() or self.paused():
            self._stashed.append(msg)
            return
        try:
            setpoint, error = conversions.setpoint_from_msg(msg), None
        except conversions.MessageError as exc:
            setpoint, error = None, str(exc)
        self._carry_out(self.stepper.receive(msg.step, setpoint, self._wall(), error,
                                             conversions.setpoint_origin(msg)))

    def _carry_out(self, actions: list[Action]) -> None:
        for action in actions:
            if isinstance(action, PublishState):
                self._publish(action.state)
            elif isinstance(action, PublishClock):
                self._clock_pub.publish(ClockMsg(clock=_stamp(action.time_s)))
            elif isinstance(action, Log):
                # One call site per severity: rclpy ties a call site to its severity.
                log = self.get_logger()
                if action.error:
                    log.error(action.text)
                elif action.warning:
                    log.warning(action.text)
                else:
                    log.info(action.text)

    def _publish(self, state: PlantState) -> None:
        identity = self.stepper.identity  # the revision the state's step is flown on
        msg = conversions.state_to_msg(state, AircraftState(), self.scenario.architecture,
                                       self.scenario.aircraft.n_systems, self.flight_id,
                                       identity.fingerprint, identity.plan_id,
                                       identity.plan_revision)
        msg.header.stamp = _stamp(state.time_s)
        self._clock_pub.publish(ClockMsg(clock=_stamp(state.time_s)))
        self._state_pub.publish(msg)
        if self._true_pub is not None:
            true = conversions.state_to_msg(self.plant.true_state, AircraftState(),
                                            self.scenario.architecture,
                                            self.scenario.aircraft.n_systems, self.flight_id,
                                            self.fingerprint)
            true.header.stamp = msg.header.stamp
            self._true_pub.publish(true)
        if state.final and not self._accounted:
            # The plant's own account of the flight, one JSON line that a launcher reads back.
            self._accounted = True
            self.get_logger().info(ACCOUNT_PREFIX + json.dumps(self.summary(), sort_keys=True))


def _stamp(sim_time_s: float) -> Any:
    return Time(nanoseconds=round(sim_time_s * 1e9)).to_msg()


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT/SIGTERM (ros2/demos style, with our own signal handling)."""
    from hybrid_em_ros.node_main import run_node

    return run_node(PlantSimNode, args)


if __name__ == "__main__":
    sys.exit(main())
