"""Node ``flight_plan``: the mission's guidance (airspeed, flight-path angle, altitude).

Loads the flight plan's waypoints from YAML (the core's ``config/flight_plan.yaml`` format, read
by :func:`hybrid_em.params.load_flight_plan`), publishes the whole profile sampled every
``sample_interval`` once on :data:`interfaces.PROFILE_TOPIC` (transient-local, every revision
kept: a late subscriber gets them all, in order) with the plan's definition (id, revision,
waypoints, accepted changes: the plant and the energy manager rebuild the identical FlightPlan
from it), and answers :data:`interfaces.GUIDANCE_SERVICE` requests for any window of it.

:data:`interfaces.AMEND_SERVICE` (AmendFlightPlan) amends the plan in flight
(:func:`hybrid_em.amendments.apply`, checked against the scenario of ``params_set`` and the latest
AircraftState heard): an amendment starts at the first step boundary after that state (the plant
may be flying its step already) or at its ``at_time`` if later; accepted, the new revision is
published on the profile topic and the answer gives the step it takes effect at; refused (in the
past, malformed, unflyable), nothing changes and the answer gives the reason.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass
from typing import Any

from hybrid_em_ros.node_main import run_node
from hybrid_em_ros.parameters import ParamSpec
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node

from hybrid_em.amendments import (
    TIME_TOL_S,
    Amendment,
    AmendmentRefused,
    apply,
)
from hybrid_em.params import (
    ConfigError,
    FlightPlan,
    HorizonGrid,
    Scenario,
    config_dir,
    load_flight_plan,
)
from hybrid_em.profile import FlightProfile, SampledProfile
from hybrid_em.units import J_PER_MJ
from hybrid_em_msgs.msg import AircraftState, GuidanceProfile, PlanChange
from hybrid_em_msgs.srv import AmendFlightPlan, GetGuidance
from hybrid_em_ros import conversions, interfaces, parameters

#: Most samples one GetGuidance response may hold (a guard against absurd requests).
MAX_SAMPLES = 100_000


def default_flight_plan_file() -> str:
    """The core's flight plan: $HYBRID_EM_CONFIG_DIR or the repo's config/flight_plan.yaml."""
    return str(config_dir() / "flight_plan.yaml")


PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("params_set", "paper",
              "Scenario whose aircraft an amendment is checked against (a hybrid_em parameter "
              "set or a scenario YAML path); keep it the plant's (1)", read_only=True),
    ParamSpec("architecture", "parallel",
              "Propulsion architecture an amendment is checked against; keep it the plant's "
              "(1)", read_only=True, choices=("parallel", "series")),
    ParamSpec("flight_plan_file", default_flight_plan_file(),
              "YAML file with the guidance waypoints (hybrid_em flight_plan format)",
              read_only=True),
    ParamSpec("sample_interval", 60.0,
              "Time between samples of the published profile, delta (s)",
              read_only=True, low=0.1, high=3600.0),
    ParamSpec("horizon_grid", "paper",
              "Decision grid: 'paper' samples ceil(T/delta) steps, 'code' T/delta + 1 (1)",
              read_only=True, choices=("paper", "code")),
)


@dataclass(frozen=True)
class FlightPlanConfig:
    """Snapshot of the node's parameters."""

    params_set: str
    """Scenario an amendment is checked against."""
    architecture: str
    flight_plan_file: str
    """Path of the waypoint YAML."""
    sample_interval_s: float
    """Sampling interval of the published profile (s)."""
    horizon_grid: HorizonGrid
    """Which decision grid the published profile uses."""

    @classmethod
    def from_values(cls, v: dict[str, Any]) -> FlightPlanConfig:
        return cls(str(v["params_set"]), str(v["architecture"]), str(v["flight_plan_file"]),
                   float(v["sample_interval"]), v["horizon_grid"])  # type: ignore[arg-type]

    def scenario(self, plan: FlightPlan) -> Scenario:
        """The scenario flown on ``plan`` (ConfigError naming the key)."""
        scenario = parameters.load_params_set(self.params_set, self.architecture,
                                              self.sample_interval_s)
        return scenario.replace(flight_plan=plan)


class GuidanceError(ValueError):
    """A guidance request that cannot be served; the message says why."""


def sample_window(profile: FlightProfile, start_s: float, end_s: float,
                  interval_s: float) -> SampledProfile:
    """The profile sampled every ``interval_s`` from ``start_s`` up to ``end_s`` (inclusive).

    Rates are forward differences, exactly as :meth:`FlightProfile.sample` gives them for the
    mission, so a window on the mission's grid returns the mission's own numbers.
    """
    for name, value in (("start_time", start_s), ("end_time", end_s),
                        ("sample_interval", interval_s)):
        if not math.isfinite(value):
            raise GuidanceError(f"{name}={value!r}: must be finite")
    duration = profile.duration_s
    if start_s < 0.0:
        raise GuidanceError(f"start_time={start_s:g} s: must be >= 0")
    if end_s < start_s:
        raise GuidanceError(f"end_time={end_s:g} s: must not be before start_time={start_s:g} s")
    if end_s > duration + 1e-9:
        raise GuidanceError(f"end_time={end_s:g} s: beyond the end of the flight plan "
                            f"({duration:g} s)")
    if interval_s <= 0.0:
        raise GuidanceError(f"sample_interval={interval_s!r} s: must be > 0")
    count = math.floor((end_s - start_s) / interval_s + 1e-9) + 1
    if count > MAX_SAMPLES:
        raise GuidanceError(f"window [{start_s:g}, {end_s:g}] s every {interval_s:g} s: "
                            f"{count} samples, more than {MAX_SAMPLES}")
    return profile.sample(interval_s, start_s=start_s, n_steps=count)


class FlightPlanNode(Node):
    """Publishes the sampled guidance profile (latched) and serves GetGuidance."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("flight_plan", **kwargs)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        parameters.declare(self, PARAMETERS)
        self.config = FlightPlanConfig.from_values(parameters.values(self, PARAMETERS))
        try:
            plan: FlightPlan = load_flight_plan(self.config.flight_plan_file)
        except ConfigError as exc:
            raise ConfigError(f"flight_plan_file: {exc}") from None
        self.scenario = self.config.scenario(plan)
        """The scenario an amendment is checked against (its flight plan the latest)."""
        self._serve(plan)
        self.revisions: list[dict[str, Any]] = []
        """Every amendment answered: what it asked, and the revision or refusal it got."""
        self._state: AircraftState | None = None
        """The latest state heard from the plant."""
        self._profile_pub = self.create_publisher(
            GuidanceProfile, interfaces.PROFILE_TOPIC, interfaces.qos("revisions"))
        self._service = self.create_service(
            GetGuidance, interfaces.GUIDANCE_SERVICE, self._on_get_guidance)
        self._amend_service = self.create_service(
            AmendFlightPlan, interfaces.AMEND_SERVICE, self._on_amend)
        self._state_sub = self.create_subscription(
            AircraftState, interfaces.STATE_TOPIC, self._on_state, interfaces.qos("stream"))
        self.publish_profile()
        self.get_logger().info(
            f"flight plan {self.config.flight_plan_file}: {plan.duration_s:g} s, "
            f"{self.profile.n_steps} samples every {self.config.sample_interval_s:g} s")

    def _serve(self, plan: FlightPlan) -> None:
        """Make ``plan`` the one served (not published yet)."""
        self.plan = plan
        """The flight plan served (its latest revision)."""
        self.scenario = self.scenario.replace(flight_plan=plan)
        self.flight_profile = FlightProfile(plan)
        self.profile = self.flight_profile.sample(self.config.sample_interval_s,
                                                  self.config.horizon_grid)

    def _on_state(self, msg: AircraftState) -> None:
        if self._state is None or msg.flight_id != self._state.flight_id \
                or msg.step >= self._state.step:
            self._state = msg

    def amend(self, amendment: Amendment) -> tuple[FlightPlan, int]:
        """Apply ``amendment`` from the next step boundary after the latest state heard (the
        plant may be flying that state's step already): the new revision, published, and the
        step it takes effect at; AmendmentRefused with the reason changes nothing."""
        delta = self.scenario.sample_interval_s
        state = self._state
        now_s = 0.0 if state is None else float(state.time)
        boundary_s = 0.0 if state is None else (int(state.step) + 1) * delta
        if amendment.at_s < now_s - TIME_TOL_S:
            raise AmendmentRefused("past", f"at_s={amendment.at_s:g}: in the past (the flight "
                                   f"is at {now_s:g} s)")
        anchored = dataclasses.replace(amendment, at_s=max(amendment.at_s, boundary_s))
        mass = None if state is None else float(state.mass)
        energy = None if state is None else float(state.battery_energy) / J_PER_MJ
        new = apply(self.plan, anchored, anchored.at_s, self.scenario, mass, energy)
        self._serve(new)
        self.publish_profile()
        step = math.ceil(anchored.at_s / delta - 1e-9)
        self.get_logger().info(f"flight plan {new.plan_id!r} revision {new.revision}: "
                               f"{anchored.describe()}, from step {step}; {new.duration_s:g} s")
        return new, step

    def _on_amend(self, request: Any, response: Any) -> Any:
        response.plan_id = self.plan.plan_id
        entry: dict[str, Any] = {"kind": int(request.kind), "at_s": float(request.at_time),
                                 "value": float(request.value), "rate": float(request.rate)}
        try:
            new, step = self.amend(conversions.amendment_from_request(request))
        except AmendmentRefused as exc:
            response.accepted = False
            response.refusal = conversions.REFUSAL_CODES[exc.kind]
            response.reason = exc.reason
            response.revision = self.plan.revision
            response.duration = float(self.plan.duration_s)
            self.get_logger().warning(f"amendment refused ({exc.kind}): {exc.reason}")
            entry.update(accepted=False, refusal=exc.kind, reason=exc.reason)
        else:
            response.accepted = True
            response.refusal = AmendFlightPlan.Response.REFUSAL_NONE
            response.reason = ""
            response.revision = new.revision
            response.duration = float(new.duration_s)
            response.effective_step = step
            entry.update(accepted=True, revision=new.revision, step=step)
        self.revisions.append(entry)
        return response

    def publish_profile(self) -> None:
        """Publish the whole sampled profile (kept by the transient-local publisher)."""
        msg = GuidanceProfile()
        msg.header.stamp = self.get_clock().now().to_msg()  # frame_id empty: nothing spatial
        msg.sample_interval = float(self.config.sample_interval_s)
        conversions.fill_guidance(msg, conversions.guidance_fields(self.profile))
        conversions.fill_plan(msg, self.plan, PlanChange)
        self._profile_pub.publish(msg)

    def _on_set_parameters(self, params: list[Any]) -> SetParametersResult:
        why = parameters.check(PARAMETERS, params)
        return SetParametersResult(successful=why is None, reason=why or "")

    def _on_get_guidance(self, request: Any, response: Any) -> Any:
        interval = float(request.sample_interval) or self.config.sample_interval_s
        try:
            window = sample_window(self.flight_profile, float(request.start_time),
                                   float(request.end_time), interval)
        except GuidanceError as exc:
            response.success = False
            response.message = str(exc)
            self.get_logger().warning(f"GetGuidance refused: {exc}",
                                      throttle_duration_sec=5.0)
            return response
        response.success = True
        response.message = ""
        conversions.fill_guidance(response, conversions.guidance_fields(window))
        return response


def main(args: list[str] | None = None) -> int:
    """Entry point ``flight_plan``: spin the node until shutdown."""
    return run_node(FlightPlanNode, args)


if __name__ == "__main__":
    sys.exit(main())
