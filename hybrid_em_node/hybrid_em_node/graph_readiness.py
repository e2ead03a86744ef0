"""Readiness of a set of node processes, read from the ROS graph (not from their log lines).

A :class:`GraphProbe` is a small rclpy node, in a Context of its own, that the launcher runs
in its own process with the children's loopback DDS environment and domain. Its graph view
(``get_publishers_info_by_topic`` / ``get_subscriptions_info_by_topic``) lists every endpoint
the DDS discovery has announced to it, with the node that owns it; :func:`wait_for_endpoints`
polls it until each expected (node, publisher|subscription, topic) is there, or fails at a
deadline naming what is still missing.

The probe is one more participant: an endpoint it sees has been announced by its owner, and the
other participants receive the same announcements over the same loopback transports, so once
both ends of a topic are in the probe's view their own match follows within one discovery round
(see tools/dds/fastdds_loopback.xml for the announcement period).

:func:`wait_until_responsive` is one round trip to a node's parameter service: the node's
executor is spinning and through its start-up callbacks. :func:`activate_managed` drives a
managed (lifecycle) node through its standard services (configure, then activate).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Literal, Protocol

#: Period of the graph polls (s): short against the DDS discovery round it waits for.
POLL_S = 0.01
#: How long one request to a service waits for its reply before it is sent again (s).
ATTEMPT_S = 2.0

EndpointKind = Literal["publisher", "subscription"]

#: Environment variables the probe's own participant must share with the children.
DDS_ENVIRONMENT = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE",
                   "FASTRTPS_DEFAULT_PROFILES_FILE", "RMW_IMPLEMENTATION")


class ReadinessError(RuntimeError):
    """The processes did not come up as expected in time (or one of them died)."""


@dataclass(frozen=True)
class Endpoint:
    """A publisher or subscription that a node must have on a topic."""

    node: str
    """Node name (root namespace)."""
    kind: EndpointKind
    topic: str
    """Fully qualified topic name."""

    def __str__(self) -> str:
        return f"{self.node}'s {self.kind} on {self.topic}"


class GraphView(Protocol):
    """What the waits read: the graph queries of an rclpy Node."""

    def get_publishers_info_by_topic(self, topic_name: str) -> list[Any]: ...

    def get_subscriptions_info_by_topic(self, topic_name: str) -> list[Any]: ...


def missing_endpoints(graph: GraphView, expected: Iterable[Endpoint]) -> list[Endpoint]:
    """The expected endpoints not (yet) in the graph, in the order given."""
    seen: dict[tuple[EndpointKind, str], set[str]] = {}
    missing = []
    for e in expected:
        key = (e.kind, e.topic)
        if key not in seen:
            query = graph.get_publishers_info_by_topic if e.kind == "publisher" \
                else graph.get_subscriptions_info_by_topic
            seen[key] = {info.node_name for info in query(e.topic)}
        if e.node not in seen[key]:
            missing.append(e)
    return missing


def wait_for_endpoints(graph: GraphView, expected: Iterable[Endpoint], deadline: float, *,
                       check: Callable[[], None] | None = None, what: str = "the graph",
                       poll_s: float = POLL_S) -> float:
    """Poll until every expected endpoint is in the graph; returns the (monotonic) time.

    ``check`` runs on every poll and may raise (a child that exited). At ``deadline``
    (monotonic) raises ReadinessError naming each endpoint still missing.
    """
    expected = list(expected)
    while True:
        if check is not None:
            check()
        missing = missing_endpoints(graph, expected)
        now = time.monotonic()
        if not missing:
            return now
        if now >= deadline:
            raise ReadinessError(f"{what} not ready in time: missing "
                                 + ", ".join(str(e) for e in missing))
        time.sleep(min(poll_s, max(deadline - now, 0.0)))


class GraphProbe:
    """An rclpy node of the launcher's, on a private Context, in the children's DDS domain."""

    def __init__(self, env: Mapping[str, str], name: str = "flight_launcher") -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        # This process's participant reads the loopback profile and discovery range from the
        # environment, like the children's: give it exactly theirs.
        for key in DDS_ENVIRONMENT:
            if key in env:
                os.environ[key] = env[key]
        self.context = Context()
        rclpy.init(context=self.context, domain_id=int(env["ROS_DOMAIN_ID"]),
                   signal_handler_options=SignalHandlerOptions.NO)
        try:
            self.node = rclpy.create_node(name, context=self.context,
                                          start_parameter_services=False)
            self.executor = SingleThreadedExecutor(context=self.context)
            self.executor.add_node(self.node)
        except BaseException:
            rclpy.try_shutdown(context=self.context)
            raise

    def spin_until(self, done: Callable[[], bool], deadline: float,
                   check: Callable[[], None] | None = None) -> bool:
        """Spin the probe's executor until ``done()`` or the (monotonic) deadline."""
        while not done():
            if check is not None:
                check()
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            self.executor.spin_once(timeout_sec=min(POLL_S, left))
        return True

    def close(self) -> None:
        import rclpy

        self.executor.remove_node(self.node)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def wait_until_responsive(probe: GraphProbe, node: str, deadline: float,
                          check: Callable[[], None] | None = None) -> float:
    """One round trip to ``/<node>/get_parameters`` (every rclpy node serves it); returns the
    (monotonic) time of the answer.

    Answered only once the node's executor spins and is through the callbacks that were ready
    before the request: rclpy's executors take ready timers before services, so a start-up
    timer (the energy manager compiles its solver kernel in one that fires at the first spin)
    has run by then. Raises ReadinessError at the deadline.
    """
    from rcl_interfaces.srv import GetParameters

    client = probe.node.create_client(GetParameters, f"/{node}/get_parameters")
    try:
        if not probe.spin_until(client.service_is_ready, deadline, check):
            raise ReadinessError(f"{node}: service {client.srv_name} not available in time")
        future = client.call_async(GetParameters.Request(names=[]))
        if not probe.spin_until(future.done, deadline, check):
            raise ReadinessError(f"{node}: no answer from {client.srv_name} in time (its "
                                 "executor is not spinning, or is stuck in a callback)")
        return time.monotonic()
    finally:
        probe.node.destroy_client(client)


# ---------------------------------------------------------------------------- lifecycle


def activate_managed(probe: GraphProbe, node: str, deadline: float,
                     check: Callable[[], None] | None = None) -> str:
    """Bring the managed (lifecycle) ``node`` to ACTIVE through the standard lifecycle_msgs
    services: get_state, then configure if unconfigured and activate if inactive. Returns what
    was done, for the summary; raises ReadinessError on a refused transition, or when the
    services do not come up by the deadline."""
    from lifecycle_msgs.msg import State, Transition
    from lifecycle_msgs.srv import ChangeState, GetState

    change = probe.node.create_client(ChangeState, f"/{node}/change_state")
    get = probe.node.create_client(GetState, f"/{node}/get_state")
    try:
        if not probe.spin_until(change.service_is_ready, deadline, check):
            raise ReadinessError(f"{node}: its lifecycle service /{node}/change_state did not "
                                 "come up in time")

        def ask(client: Any, request: Any, what: str) -> Any:
            """One request; None when no answer comes within ATTEMPT_S. A reply can be lost
            when it is sent before the server has matched the client's reply reader (the
            client only knows that its requests are heard), so callers ask again."""
            if not probe.spin_until(client.service_is_ready, deadline, check):
                raise ReadinessError(f"{node}: service {client.srv_name} not available in time")
            future = client.call_async(request)
            if probe.spin_until(future.done, min(deadline, time.monotonic() + ATTEMPT_S),
                                check):
                return future.result()
            client.remove_pending_request(future)
            if time.monotonic() >= deadline:
                raise ReadinessError(f"{node}: no answer to {what} in time")
            return None

        def current() -> Any:
            while (answer := ask(get, GetState.Request(), "get_state")) is None:
                pass
            return answer.current_state

        state = current()
        first = state.id
        steps = {State.PRIMARY_STATE_UNCONFIGURED: (Transition.TRANSITION_CONFIGURE, "configure"),
                 State.PRIMARY_STATE_INACTIVE: (Transition.TRANSITION_ACTIVATE, "activate")}
        while state.id != State.PRIMARY_STATE_ACTIVE:
            if state.id >= State.TRANSITION_STATE_CONFIGURING:  # moving on its own: ask again
                probe.spin_until(lambda: False, min(deadline, time.monotonic() + POLL_S), check)
                state = current()
                continue
            if state.id not in steps:
                raise ReadinessError(f"{node}: lifecycle state {state.label!r} ({state.id}); "
                                     "expected unconfigured, inactive or active")
            transition, label = steps[state.id]
            req = ChangeState.Request()
            req.transition.id = transition
            answer = ask(change, req, label)
            if answer is not None and not answer.success:
                raise ReadinessError(f"{node}: lifecycle transition {label!r} refused")
            state = current()  # without an answer, the state says whether it happened
        done = [label for s, (_, label) in steps.items() if s >= first]
        return ", ".join(done) if done else "already active"
    finally:
        probe.node.destroy_client(change)
        probe.node.destroy_client(get)
