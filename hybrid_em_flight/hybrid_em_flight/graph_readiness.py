"""Readiness of a flight's node processes, asked of the ROS graph by the launcher's probe node.

A :class:`GraphProbe` is a small rclpy node, in a Context of its own, that the launcher runs in
its own process with the children's loopback DDS environment and domain. Its graph view lists
every endpoint the DDS discovery has announced to it, which :func:`hybrid_em_flight.readiness.
wait_for_endpoints` polls; once both ends of a topic are in the probe's view, their own match
follows within one discovery round (tools/dds/fastdds_loopback.xml).

:func:`wait_until_responsive` is one round trip to a node's parameter service (its executor is
spinning, through its start-up callbacks); :func:`set_parameter` sets one parameter of a node
(the launcher releases the held plant so); :func:`activate_managed` drives a managed node
through the standard lifecycle services. Their requests are sent again on the
:class:`~.readiness.Retry` schedule, and the lifecycle steps are :mod:`.readiness`'s.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping
from typing import Any

from .flight_setup import PROBE_NODE
from .readiness import (
    Endpoint,
    ReadinessError,
    Retry,
    lifecycle_done,
    lifecycle_step,
    missing_endpoints,
    spin_until,
    wait_for_endpoints,
)

__all__ = ["DDS_ENVIRONMENT", "Endpoint", "GraphProbe", "ReadinessError", "activate_managed",
           "missing_endpoints", "set_parameter", "wait_for_endpoints", "wait_until_responsive"]

#: Longest slice of the probe's spins (s): a reply ends a spin at once, so this only sets how
#: often the caller's check runs (and the launcher's CPU use while the nodes start).
POLL_S = 0.02
#: How long a lifecycle transition's request waits for its answer before the node's state is
#: asked instead (s): the transition runs once, and a lost answer shows in that state.
TRANSITION_WAIT_S = 2.0
#: The state a successful transition leads to.
AFTER = {"configure": "inactive", "activate": "active"}
#: Environment variables the probe's own participant must share with the children.
DDS_ENVIRONMENT = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE",
                   "FASTRTPS_DEFAULT_PROFILES_FILE", "RMW_IMPLEMENTATION")


class GraphProbe:
    """An rclpy node of the launcher's, on a private Context, in the children's DDS domain and
    in their namespace: the nodes it addresses by name are that namespace's."""

    def __init__(self, env: Mapping[str, str], name: str = PROBE_NODE,
                 namespace: str = "/") -> None:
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
            self.node = rclpy.create_node(name, namespace=namespace, context=self.context,
                                          start_parameter_services=False)
            self.executor = SingleThreadedExecutor(context=self.context)
            self.executor.add_node(self.node)
        except BaseException:
            rclpy.try_shutdown(context=self.context)
            raise

    @property
    def namespace(self) -> str:
        """The probe's namespace, that of the nodes it addresses ('/' or '/ac1', say)."""
        return str(self.node.get_namespace())

    def service(self, node: str, service: str) -> str:
        """The full name of ``node``'s ``service`` in the probe's namespace
        (``/ac1/energy_manager/change_state``)."""
        return self.namespace.rstrip("/") + f"/{node}/{service}"

    def node_names(self) -> set[str]:
        """The names of the nodes in the probe's namespace that its graph view shows."""
        return {n for n, ns in self.node.get_node_names_and_namespaces()
                if ns == self.namespace}

    def spin_until(self, done: Callable[[], bool], deadline: float,
                   check: Callable[[], None] | None = None) -> bool:
        """Spin the probe's executor until ``done()`` or the (monotonic) deadline."""
        return spin_until(done, deadline, lambda t: self.executor.spin_once(timeout_sec=t),
                          check, POLL_S)

    def call(self, client: Any, request: Any, deadline: float, what: str,
             check: Callable[[], None] | None = None, retry: Retry | None = None) -> Any:
        """``request`` to ``client``'s service, sent again on the ``retry`` schedule until an
        answer comes; ReadinessError at the deadline."""
        node = client.srv_name.rsplit("/", 1)[0].lstrip("/")
        if not self.spin_until(client.service_is_ready, deadline, check):
            raise ReadinessError(f"{node}: service {client.srv_name} not available in time")
        for wait in (retry or Retry()).waits():
            future = client.call_async(request)
            if self.spin_until(future.done, min(deadline, time.monotonic() + wait), check):
                return future.result()
            client.remove_pending_request(future)
            if time.monotonic() >= deadline:
                raise ReadinessError(f"{node}: no answer to {what} in time (its executor is "
                                     "not spinning, or is stuck in a callback)")
        raise AssertionError("unreachable: Retry.waits() has no end")

    def close(self) -> None:
        import rclpy

        self.executor.remove_node(self.node)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def wait_until_responsive(probe: GraphProbe, node: str, deadline: float,
                          check: Callable[[], None] | None = None) -> float:
    """One round trip to ``/<node>/get_parameters`` (every rclpy node serves it); returns the
    (monotonic) time of the answer. Answered only once the node's executor spins and is through
    the callbacks that were ready before the request (rclpy takes ready timers before
    services). Raises ReadinessError at the deadline."""
    from rcl_interfaces.srv import GetParameters

    client = probe.node.create_client(GetParameters, probe.service(node, "get_parameters"))
    try:
        probe.call(client, GetParameters.Request(names=[]), deadline, "get_parameters", check)
        return time.monotonic()
    finally:
        probe.node.destroy_client(client)


def set_parameter(probe: GraphProbe, node: str, name: str, value: bool, deadline: float,
                  check: Callable[[], None] | None = None) -> float:
    """Set the boolean parameter ``name`` of ``node`` through ``/<node>/set_parameters``;
    returns the (monotonic) time it was accepted, ReadinessError if refused or unanswered."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    client = probe.node.create_client(SetParameters, probe.service(node, "set_parameters"))
    try:
        value_msg = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
        req = SetParameters.Request(parameters=[Parameter(name=name, value=value_msg)])
        answer = probe.call(client, req, deadline, f"set_parameters {name}", check)
        result = answer.results[0]
        if not result.successful:
            raise ReadinessError(f"{node}: parameter {name}:={value} refused: {result.reason}")
        return time.monotonic()
    finally:
        probe.node.destroy_client(client)


def activate_managed(probe: GraphProbe, node: str, deadline: float,
                     check: Callable[[], None] | None = None,
                     phases: dict[str, float] | None = None) -> str:
    """Bring the managed (lifecycle) ``node`` to ACTIVE through the standard lifecycle_msgs
    services (get_state, then :func:`~.readiness.lifecycle_step` until
    active). Returns what was done, for the summary; ``phases`` gets the (monotonic) times the
    node was found, configured and active. ReadinessError on a refused transition, or when the
    services do not come up by the deadline."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState

    ids = {"configure": Transition.TRANSITION_CONFIGURE,
           "activate": Transition.TRANSITION_ACTIVATE}
    phases = {} if phases is None else phases
    change = probe.node.create_client(ChangeState, probe.service(node, "change_state"))
    get = probe.node.create_client(GetState, probe.service(node, "get_state"))
    try:
        if not probe.spin_until(change.service_is_ready, deadline, check):
            raise ReadinessError(f"{node}: its lifecycle service {change.srv_name} did not "
                                 "come up in time")
        phases["found"] = time.monotonic()

        def current() -> str:
            return str(probe.call(get, GetState.Request(), deadline, "get_state",
                                  check).current_state.label)

        first = state = current()
        while (step := lifecycle_step(node, state)) is not None:
            answer = None
            if step == "wait":  # moving on its own: ask again shortly
                probe.spin_until(lambda: False, min(deadline, time.monotonic() + POLL_S), check)
            else:
                req = ChangeState.Request()
                req.transition.id = ids[step]
                answer = _one_attempt(probe, change, req,
                                      min(deadline, time.monotonic() + TRANSITION_WAIT_S), check)
                if answer is not None and not answer.success:
                    raise ReadinessError(f"{node}: lifecycle transition {step!r} refused")
            state = AFTER[step] if answer is not None else current()
            if state == "inactive":
                phases.setdefault("configured", time.monotonic())
        phases["active"] = time.monotonic()
        return lifecycle_done(first)
    finally:
        probe.node.destroy_client(change)
        probe.node.destroy_client(get)


def _one_attempt(probe: GraphProbe, client: Any, request: Any, deadline: float,
                 check: Callable[[], None] | None) -> Any:
    """The answer to one request, or None when none came by ``deadline``."""
    future = client.call_async(request)
    if probe.spin_until(future.done, deadline, check):
        return future.result()
    client.remove_pending_request(future)
    return None
