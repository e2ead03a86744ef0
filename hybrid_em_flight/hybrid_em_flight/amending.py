"""Amendments of the flight plan sent in flight (``flight --amend FILE``), each at the step
boundary ``hybrid-em simulate --amend FILE`` takes it at.

Offline an amendment arriving at ``at_s`` is taken at the first step boundary k at or after it
(:func:`hybrid_em.studies.amended_flight.arrival_step`): the steps before k are flown on the old
plan, step k on the amended one, replanned from the state at k. Over ROS the lockstep plant is
paused for it (its ``pause_at_step`` parameter, given at start-up and moved on by the launcher):

1. the plant publishes state k-1 and stops there: it holds back the setpoint of step k-1, times
   nothing out and re-publishes nothing;
2. once the energy manager has answered state k-1 (its setpoint seen by the launcher's probe:
   that step is planned on the old revision, as offline), the launcher sends each amendment due
   at k to the flight-plan node's service (:data:`hybrid_em.names.AMEND_SERVICE`), started at the
   boundary (k delta); an accepted one is published as the next revision of the profile;
3. the launcher sets the plant's ``min_plan_revision`` to the revision now served and
   ``pause_at_step`` to the next pause (one request): the plant flies step k-1 once it has heard
   that revision, and switches to it at boundary k; the energy manager plans step k on it.

Amendments due at step 0 are sent before the plant is released. One due at or after the end of
the flight (the final state) is not flown, as offline, and is listed as not reached.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import asdict
from typing import Any

from hybrid_em_ros.conversions import REFUSAL_KINDS, amend_request_fields

from hybrid_em.amendments import Amendment, AmendmentRefused
from hybrid_em.mission import Mission
from hybrid_em.params import Scenario
from hybrid_em.studies.amended_flight import (
    RevisionRecord,
    anchored,
    arrival_steps,
    revision_record,
)

from .processes import FlightError
from .readiness import spin_until

#: Slice of the probe's spins while waiting for an answer (s).
POLL_S = 0.01
#: Longest wait for the flight-plan node's answer to an amendment, and for the profile of an
#: accepted one (s).
ANSWER_TIMEOUT_S = 30.0
#: The plant's parameters of the pause.
PAUSE_PARAMETER, REVISION_PARAMETER = "pause_at_step", "min_plan_revision"
#: AmendFlightPlan.Response.refusal codes.
def first_pause(scenario: Scenario, amendments: Sequence[Amendment]) -> int:
    """The step the plant is started paused at: the one before the first amendment due after
    step 0 (-1: none)."""
    n = Mission(scenario).n_steps
    later = [k for k, _ in arrival_steps(amendments, scenario.sample_interval_s) if k >= 1]
    return later[0] - 1 if later and later[0] < n else -1


def plant_arguments(scenario: Scenario, amendments: Sequence[Amendment],
                    subscribers: int) -> list[str]:
    """The plant's extra ``--ros-args`` of a flight with amendments: its first pause, and
    ``subscribers`` readers of its states to wait for (the launcher's probe among them)."""
    return ["-p", f"{PAUSE_PARAMETER}:={first_pause(scenario, amendments)}",
            "-p", f"wait_for_subscribers:={subscribers}"]


class AmendmentClient:
    """Sends a flight's amendments at their step boundaries through ``node`` (the launcher's
    probe, or a test's node), spun by ``spin(timeout_s)``; ``plant``: the plant node's name."""

    def __init__(self, node: Any, spin: Callable[[float], None], scenario: Scenario,
                 amendments: Sequence[Amendment], plant: str = "plant_sim") -> None:
        from rcl_interfaces.srv import SetParametersAtomically

        from hybrid_em_msgs.msg import AircraftState, GuidanceProfile, PowerSplitSetpoint
        from hybrid_em_msgs.srv import AmendFlightPlan
        from hybrid_em_ros import interfaces

        self.node, self._spin = node, spin
        self.mission = Mission(scenario)
        """The mission of the plan's latest revision."""
        self.pending = list(arrival_steps(amendments, scenario.sample_interval_s))
        """(step, amendments due there) not taken yet."""
        self.records: list[RevisionRecord] = []
        """What became of each amendment taken, in order."""
        self.not_reached: list[str] = []
        """The amendments due at or after the end of the flight (not flown, as offline)."""
        self.pause = first_pause(scenario, amendments)
        """The step the plant is paused at next (-1: none)."""
        self.state_step = -1
        """The latest step whose state was seen (its final state: ``final``)."""
        self.final = False
        self.answered: set[int] = set()
        """Steps whose setpoint was seen."""
        self.profiles: dict[int, Any] = {}
        """The served profile of each revision seen."""
        self._subs = [
            node.create_subscription(AircraftState, interfaces.STATE_TOPIC, self._on_state,
                                     interfaces.qos("stream")),
            node.create_subscription(PowerSplitSetpoint, interfaces.SETPOINT_TOPIC,
                                     lambda m: self.answered.add(int(m.step)),
                                     interfaces.qos("stream")),
            node.create_subscription(GuidanceProfile, interfaces.PROFILE_TOPIC,
                                     lambda m: self.profiles.setdefault(int(m.revision), m),
                                     interfaces.qos("latched"))]
        self._amend = node.create_client(AmendFlightPlan, interfaces.AMEND_SERVICE)
        self._params = node.create_client(SetParametersAtomically,
                                          f"/{plant}/set_parameters_atomically")
        self._request = AmendFlightPlan.Request

    def _on_state(self, msg: Any) -> None:
        if int(msg.step) >= self.state_step:
            self.state_step, self.final = int(msg.step), bool(msg.final)

    def close(self) -> None:
        for sub in self._subs:
            self.node.destroy_subscription(sub)
        self.node.destroy_client(self._amend)
        self.node.destroy_client(self._params)

    # ------------------------------------------------------------------ waiting

    def spin(self, timeout_s: float) -> None:
        """Spin the node's executor once (its callbacks: the states, setpoints, profiles)."""
        self._spin(timeout_s)

    def _until(self, done: Callable[[], bool], deadline: float, what: str,
               check: Callable[[], None] | None = None) -> None:
        if not spin_until(done, deadline, self._spin, check, POLL_S):
            raise FlightError(f"amendments: {what} not in time")

    def wait_ready(self, deadline: float, check: Callable[[], None] | None = None) -> None:
        """Until the service answers requests and the probe hears the plant's states and the
        energy manager's setpoints (before the plant is released)."""
        state_sub, setpoint_sub, _ = self._subs
        self._until(lambda: self._amend.service_is_ready() and self._params.service_is_ready()
                    and state_sub.get_publisher_count() > 0
                    and setpoint_sub.get_publisher_count() > 0, deadline,
                    f"the amend service {self._amend.srv_name}, the plant's parameters and "
                    "the state and setpoint topics", check)

    # ------------------------------------------------------------------ the flight

    def before_release(self, deadline: float, check: Callable[[], None] | None = None) -> None:
        """Send the amendments due at step 0 and tell the (held) plant the revision to start
        on."""
        if self.pending and self.pending[0][0] == 0:
            self._take(self.pending.pop(0), deadline, check)
            self._set_plant(deadline, check)

    def poll(self, deadline: float, check: Callable[[], None] | None = None) -> None:
        """If the plant is at its pause with the step planned, take the amendments due at the
        next boundary and release it; the rest are not reached once the flight is over."""
        if self.final:
            self.not_reached += [a.describe() for _, group in self.pending for a in group]
            self.pending = []
            return
        if self.pause < 0 or self.state_step != self.pause or self.pause not in self.answered:
            return
        self._take(self.pending.pop(0), deadline, check)
        n = self.mission.n_steps
        if self.pending and self.pending[0][0] >= n:  # due at or after the end
            self.not_reached += [a.describe() for _, group in self.pending for a in group]
            self.pending = []
        self.pause = self.pending[0][0] - 1 if self.pending else -1
        self._set_plant(deadline, check)

    def _take(self, due: tuple[int, tuple[Amendment, ...]], deadline: float,
              check: Callable[[], None] | None) -> None:
        step, group = due
        time_s = step * self.mission.delta
        for amendment in group:
            if step >= self.mission.n_steps:  # a cut shortened the flight to this boundary
                self.not_reached.append(amendment.describe())
                continue
            self.records.append(self._send(amendment, step, time_s, deadline, check))

    def _send(self, amendment: Amendment, step: int, time_s: float, deadline: float,
              check: Callable[[], None] | None) -> RevisionRecord:
        fields = amend_request_fields(amendment, anchored(amendment, time_s).at_s)
        future = self._amend.call_async(self._request(**fields))
        # Once only (an amendment sent twice would be applied twice): the client was matched
        # long before the first one.
        self._until(future.done, min(deadline, time.monotonic() + ANSWER_TIMEOUT_S),
                    f"an answer to {amendment.describe()}", check)
        answer = future.result()
        if not answer.accepted:
            kind: Any = REFUSAL_KINDS.get(int(answer.refusal), "malformed")
            refused = AmendmentRefused(kind, str(answer.reason))
            return revision_record(self.mission, amendment, step, refused=refused)
        if int(answer.effective_step) != step:
            raise FlightError(f"amendments: {amendment.describe()} took effect at step "
                              f"{answer.effective_step}, not at {step} (the plant was not "
                              "paused before it)")
        revision = int(answer.revision)
        self._until(lambda: revision in self.profiles,
                    min(deadline, time.monotonic() + ANSWER_TIMEOUT_S),
                    f"the profile of revision {revision}", check)
        from hybrid_em_ros.conversions import plan_from_msg

        new = Mission(self.mission.scenario.replace(
            flight_plan=plan_from_msg(self.profiles[revision])))
        record = revision_record(self.mission, amendment, step, new)
        self.mission = new
        return record

    def _set_plant(self, deadline: float, check: Callable[[], None] | None) -> None:
        """The plant's pause moved on and its revision to fly raised, in one request."""
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParametersAtomically

        def integer(name: str, value: int) -> Any:
            return Parameter(name=name, value=ParameterValue(
                type=ParameterType.PARAMETER_INTEGER, integer_value=int(value)))

        request = SetParametersAtomically.Request(parameters=[
            integer(REVISION_PARAMETER, self.mission.scenario.flight_plan.revision),
            integer(PAUSE_PARAMETER, self.pause)])
        future = self._params.call_async(request)
        self._until(future.done, min(deadline, time.monotonic() + ANSWER_TIMEOUT_S),
                    "the plant's answer to its release", check)
        result = future.result().result
        if not result.successful:
            raise FlightError(f"amendments: the plant refused its release: {result.reason}")

    def report(self) -> dict[str, Any]:
        """For the flight's facts: each revision (RevisionRecord's fields) and the amendments
        not reached."""
        return {"revisions": [asdict(r) for r in self.records],
                "not_reached": list(self.not_reached)}


__all__ = ["AmendmentClient", "first_pause", "plant_arguments"]
