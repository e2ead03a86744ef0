"""When a flight's node processes are up: the endpoints their graph must show, the lifecycle steps
that bring a managed node to active, and how often a request is sent again (ROS-free).

The graph is read through :class:`GraphView`, the two graph queries of an rclpy node, so the waits
run against a probe node in a flight and against a stub in the tests. The lifecycle policy works
on the standard state and transition labels of ``lifecycle_msgs`` (``unconfigured``,
``configure``, ...), which the caller maps to the message ids.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any, Literal, Protocol

#: Period of the graph polls (s): short against the DDS discovery round it waits for.
POLL_S = 0.02

EndpointKind = Literal["publisher", "subscription"]


class ReadinessError(RuntimeError):
    """The processes did not come up as expected in time (or one of them died)."""


@dataclass(frozen=True)
class Endpoint:
    """A publisher or subscription that a node must have on a topic."""

    node: str
    """Node name (in ``namespace``)."""
    kind: EndpointKind
    topic: str
    """Fully qualified topic name."""
    namespace: str = "/"
    """The node's namespace: a node of the same name in another one is not this endpoint's."""

    def __str__(self) -> str:
        who = self.node if self.namespace == "/" else f"{self.namespace}/{self.node}"
        return f"{who}'s {self.kind} on {self.topic}"


class GraphView(Protocol):
    """What the waits read: the graph queries of an rclpy Node."""

    def get_publishers_info_by_topic(self, topic_name: str) -> list[Any]: ...

    def get_subscriptions_info_by_topic(self, topic_name: str) -> list[Any]: ...


def missing_endpoints(graph: GraphView, expected: Iterable[Endpoint]) -> list[Endpoint]:
    """The expected endpoints not (yet) in the graph, in the order given."""
    seen: dict[tuple[EndpointKind, str], set[tuple[str, str]]] = {}
    missing = []
    for e in expected:
        key = (e.kind, e.topic)
        if key not in seen:
            query = graph.get_publishers_info_by_topic if e.kind == "publisher" \
                else graph.get_subscriptions_info_by_topic
            seen[key] = {(info.node_name, getattr(info, "node_namespace", "/"))
                         for info in query(e.topic)}
        if (e.node, e.namespace) not in seen[key]:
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


def spin_until(done: Callable[[], bool], deadline: float, spin: Callable[[float], None],
               check: Callable[[], None] | None = None, poll_s: float = POLL_S) -> bool:
    """``spin(timeout_s)`` (an executor's spin_once, say) until ``done()`` or the (monotonic)
    deadline; whether it is done. ``check`` runs before every spin and may raise."""
    while not done():
        if check is not None:
            check()
        left = deadline - time.monotonic()
        if left <= 0:
            return False
        spin(min(poll_s, left))
    return True


@dataclass(frozen=True)
class Retry:
    """How long each attempt of a request waits for its reply before it is sent again: from
    ``first_s``, times ``factor`` per attempt, at most ``max_s``. A reply can be lost when the
    server answers before it has matched the client's reply reader (the client only knows that
    its requests are heard), so a short first wait costs little and a lost reply little more."""

    first_s: float = 0.05
    factor: float = 2.0
    max_s: float = 1.0

    def __post_init__(self) -> None:
        if not (0 < self.first_s <= self.max_s):
            raise ValueError(f"Retry first_s={self.first_s}: must be > 0 and <= max_s="
                             f"{self.max_s}")
        if not self.factor >= 1.0:
            raise ValueError(f"Retry factor={self.factor}: must be >= 1")

    def waits(self) -> Iterator[float]:
        """The wait of each attempt (s), without end."""
        wait = self.first_s
        while True:
            yield wait
            wait = min(wait * self.factor, self.max_s)


#: Primary lifecycle states, and the transition that leads from each towards ``active``.
TOWARDS_ACTIVE = {"unconfigured": "configure", "inactive": "activate"}
#: Lifecycle states a node passes through on its own (ask again later).
TRANSITION_STATES = ("configuring", "cleaningup", "shuttingdown", "activating", "deactivating",
                     "errorprocessing")


def lifecycle_step(node: str, state: str) -> str | None:
    """The transition to request of a managed ``node`` in lifecycle ``state`` (a label) on the way
    to ``active``: None when it is active, ``"wait"`` while it is in a transition state;
    ReadinessError for a state from which it cannot get there (finalized, unknown)."""
    if state == "active":
        return None
    if state in TRANSITION_STATES:
        return "wait"
    if state in TOWARDS_ACTIVE:
        return TOWARDS_ACTIVE[state]
    raise ReadinessError(f"{node}: lifecycle state {state!r}; expected unconfigured, inactive "
                         "or active")


def lifecycle_done(first_state: str) -> str:
    """What bringing a node up from ``first_state`` took, for the summary."""
    order = list(TOWARDS_ACTIVE)
    done = [TOWARDS_ACTIVE[s] for s in order[order.index(first_state):]] \
        if first_state in TOWARDS_ACTIVE else []
    return ", ".join(done) if done else "already active"
