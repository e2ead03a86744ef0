"""Readiness from the ROS graph: the wait's error names what is missing (a fake graph, no
DDS), and the lifecycle bring-up of activate_managed (in-process nodes on the probe's own
Context)."""

from __future__ import annotations

import os
import time
from types import SimpleNamespace

import pytest
from ros_helpers import import_or_skip

import_or_skip("rclpy")

from hybrid_em_node.graph_readiness import (  # noqa: E402
    Endpoint,
    GraphProbe,
    ReadinessError,
    activate_managed,
    missing_endpoints,
    wait_for_endpoints,
    wait_until_responsive,
)


class FakeGraph:
    """Endpoints by (kind, topic): the node names that have one."""

    def __init__(self, pubs: dict[str, list[str]], subs: dict[str, list[str]]) -> None:
        self.pubs, self.subs = pubs, subs

    def get_publishers_info_by_topic(self, topic_name: str) -> list[SimpleNamespace]:
        return [SimpleNamespace(node_name=n) for n in self.pubs.get(topic_name, [])]

    def get_subscriptions_info_by_topic(self, topic_name: str) -> list[SimpleNamespace]:
        return [SimpleNamespace(node_name=n) for n in self.subs.get(topic_name, [])]


EXPECTED = [Endpoint("plant_sim", "publisher", "/aircraft/state"),
            Endpoint("energy_manager", "subscription", "/aircraft/state"),
            Endpoint("recorder", "subscription", "/aircraft/state"),
            Endpoint("energy_manager", "publisher", "/energy_manager/setpoint")]


def test_the_error_names_each_missing_endpoint_and_no_other() -> None:
    graph = FakeGraph(pubs={"/aircraft/state": ["plant_sim"]},
                      subs={"/aircraft/state": ["recorder", "someone_else"]})
    assert missing_endpoints(graph, EXPECTED) == [EXPECTED[1], EXPECTED[3]]
    with pytest.raises(ReadinessError) as err:
        wait_for_endpoints(graph, EXPECTED, deadline=time.monotonic(), what="the test nodes")
    assert str(err.value) == (
        "the test nodes not ready in time: missing energy_manager's subscription on "
        "/aircraft/state, energy_manager's publisher on /energy_manager/setpoint")


def test_wait_returns_once_everything_is_there_and_runs_the_check() -> None:
    graph = FakeGraph(pubs={"/aircraft/state": ["plant_sim"],
                            "/energy_manager/setpoint": ["energy_manager"]},
                      subs={"/aircraft/state": ["energy_manager", "recorder"]})
    checks = []
    t = wait_for_endpoints(graph, EXPECTED, deadline=time.monotonic() + 5.0,
                           check=lambda: checks.append(1))
    assert t <= time.monotonic() and checks == [1]

    def died() -> None:
        raise RuntimeError("recorder exited with 1")

    with pytest.raises(RuntimeError, match="recorder exited"):
        wait_for_endpoints(graph, EXPECTED, deadline=time.monotonic() + 5.0, check=died)


@pytest.fixture
def probe():  # noqa: ANN201
    p = GraphProbe(dict(os.environ), name="readiness_probe")
    try:
        yield p
    finally:
        p.close()


def _lifecycle_node(probe: GraphProbe, name: str, configure_ok: bool = True):  # noqa: ANN202
    from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn

    calls: list[str] = []

    class Managed(LifecycleNode):
        def on_configure(self, state):  # noqa: ANN001, ANN201
            calls.append("configure")
            return TransitionCallbackReturn.SUCCESS if configure_ok \
                else TransitionCallbackReturn.FAILURE

        def on_activate(self, state):  # noqa: ANN001, ANN201
            calls.append("activate")
            return TransitionCallbackReturn.SUCCESS

    node = Managed(name, context=probe.context)
    probe.executor.add_node(node)
    return node, calls


def test_a_managed_node_is_configured_then_activated(probe: GraphProbe) -> None:
    node, calls = _lifecycle_node(probe, "managed_subject")
    done = activate_managed(probe, "managed_subject", time.monotonic() + 20.0)
    assert done == "configure, activate" and calls == ["configure", "activate"]
    # Already active: nothing more to do.
    assert activate_managed(probe, "managed_subject", time.monotonic() + 20.0) == \
        "already active"
    assert calls == ["configure", "activate"]
    probe.executor.remove_node(node)
    node.destroy_node()


def test_a_refused_transition_is_an_error(probe: GraphProbe) -> None:
    node, calls = _lifecycle_node(probe, "refusing_subject", configure_ok=False)
    with pytest.raises(ReadinessError, match="refusing_subject: lifecycle transition "
                                             "'configure' refused"):
        activate_managed(probe, "refusing_subject", time.monotonic() + 20.0)
    assert calls == ["configure"]
    probe.executor.remove_node(node)
    node.destroy_node()


def test_a_node_without_lifecycle_services_is_an_error(probe: GraphProbe) -> None:
    """The energy manager is a managed node: a plain node of that name is not what we expect."""
    import rclpy

    node = rclpy.create_node("plain_subject", context=probe.context)
    with pytest.raises(ReadinessError, match="/plain_subject/change_state did not come up"):
        activate_managed(probe, "plain_subject", time.monotonic() + 0.5)
    node.destroy_node()


def test_a_node_is_responsive_once_its_start_up_timer_has_run(probe: GraphProbe) -> None:
    import rclpy

    node = rclpy.create_node("busy_subject", context=probe.context)
    warmed: list[float] = []
    timer = node.create_timer(0.0, lambda: (warmed.append(time.monotonic()), timer.cancel()))
    probe.executor.add_node(node)
    answered = wait_until_responsive(probe, "busy_subject", time.monotonic() + 20.0)
    assert len(warmed) == 1 and warmed[0] <= answered
    probe.executor.remove_node(node)
    node.destroy_node()


def test_an_absent_node_is_not_responsive(probe: GraphProbe) -> None:
    with pytest.raises(ReadinessError, match="absent_subject: service "
                                             "/absent_subject/get_parameters not available"):
        wait_until_responsive(probe, "absent_subject", time.monotonic() + 0.2)
