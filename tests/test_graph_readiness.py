"""The launcher's probe over DDS: the lifecycle bring-up of activate_managed, a parameter set
through a node's service, and the responsiveness round trip (in-process nodes on the probe's own
Context). The waits' and the lifecycle's policies without DDS: tests/test_readiness.py."""

from __future__ import annotations

import os
import time

import pytest
from ros_helpers import import_or_skip

import_or_skip("rclpy")

from hybrid_em_flight.graph_readiness import (  # noqa: E402
    GraphProbe,
    ReadinessError,
    activate_managed,
    set_parameter,
    wait_until_responsive,
)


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
    phases: dict[str, float] = {}
    done = activate_managed(probe, "managed_subject", time.monotonic() + 20.0, phases=phases)
    assert done == "configure, activate" and calls == ["configure", "activate"]
    assert phases["found"] <= phases["configured"] <= phases["active"] <= time.monotonic()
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


def test_a_parameter_is_set_through_the_service(probe: GraphProbe) -> None:
    import rclpy
    from rcl_interfaces.msg import SetParametersResult

    node = rclpy.create_node("param_subject", context=probe.context)
    node.declare_parameter("hold", True)
    node.declare_parameter("fixed", True)
    node.add_on_set_parameters_callback(lambda params: SetParametersResult(
        successful=all(p.name != "fixed" for p in params), reason="fixed is fixed"))
    probe.executor.add_node(node)
    set_parameter(probe, "param_subject", "hold", False, time.monotonic() + 20.0)
    assert node.get_parameter("hold").value is False
    with pytest.raises(ReadinessError, match="param_subject: parameter fixed:=False refused: "
                                             "fixed is fixed"):
        set_parameter(probe, "param_subject", "fixed", False, time.monotonic() + 20.0)
    probe.executor.remove_node(node)
    node.destroy_node()
