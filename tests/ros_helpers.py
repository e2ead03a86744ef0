"""Helpers for in-process ROS node tests: a private rclpy Context per test and bounded spinning.

Use from a test module::

    from ros_helpers import import_or_skip, spin_until

    rclpy = import_or_skip("rclpy")

    def test_talk(ros_context, ros_executor):
        node = rclpy.create_node("talker", context=ros_context)
        ros_executor.add_node(node)
        assert spin_until(ros_executor, lambda: received, timeout_s=5.0)

The fixtures ``ros_context`` and ``ros_executor`` are registered by tests/conftest.py. rclpy is
imported lazily, so importing this module never initialises ROS (conftest.py must set the DDS
environment first) and works without ROS installed: ROS tests are then skipped, except under
``make test`` (``HYBRID_EM_REQUIRE_ROS=1``), where a missing ROS is an error, not a skip.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import time
from collections.abc import Callable, Iterator
from types import ModuleType
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from rclpy.context import Context
    from rclpy.executors import Executor

#: Environment variable that turns a missing ROS from a skip into an error.
REQUIRE_ROS_ENV = "HYBRID_EM_REQUIRE_ROS"


def import_or_skip(module: str) -> ModuleType:
    """Import ``module``; skip the calling test (module) if it is missing, unless ROS is required.

    Under ``make test`` ROS is always installed, so there a missing module must fail loudly rather
    than turn every ROS test into a silent skip.
    """
    if os.environ.get(REQUIRE_ROS_ENV) == "1":
        return importlib.import_module(module)
    return pytest.importorskip(module)


@pytest.fixture
def ros_context() -> Iterator[Context]:
    """A private, initialised rclpy Context for one test; shut down afterwards.

    Create nodes with ``context=ros_context``. rclpy installs no signal handlers for it, so Ctrl-C
    still reaches pytest.
    """
    rclpy = import_or_skip("rclpy")
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


@pytest.fixture
def ros_executor(ros_context: Context) -> Iterator[Executor]:
    """A SingleThreadedExecutor on ``ros_context``; add nodes to it and drive it with spin_until.

    (A MultiThreadedExecutor driven by spin_once is far slower, measured at 0.2-2.8 s a test.)
    """
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=ros_context)
    try:
        yield executor
    finally:
        for node in executor.get_nodes():
            executor.remove_node(node)
            with contextlib.suppress(Exception):  # the test may have destroyed it
                node.destroy_node()
        executor.shutdown(timeout_sec=1.0)


def spin_until(
    executor: Executor,
    predicate: Callable[[], bool],
    timeout_s: float,
    *,
    step_s: float = 0.01,
) -> bool:
    """Spin ``executor`` until ``predicate()`` is true or ``timeout_s`` (wall clock) has passed.

    Returns whether the predicate became true; never blocks longer than about ``timeout_s`` plus
    one ``step_s``. The predicate is checked before the first spin, so an already-true condition
    returns at once.
    """
    if timeout_s < 0.0:
        raise ValueError(f"timeout_s must be >= 0, got {timeout_s}")
    if step_s <= 0.0:
        raise ValueError(f"step_s must be > 0, got {step_s}")
    deadline = time.monotonic() + timeout_s
    while True:
        if predicate():
            return True
        remaining = deadline - time.monotonic()
        if remaining <= 0.0:
            return False
        executor.spin_once(timeout_sec=min(step_s, remaining))


def lifecycle_call(executor: Executor, client_node: object, node_name: str, service: str,
                   request: object, timeout_s: float = 10.0) -> object:
    """Call one of a managed node's standard lifecycle services (``/<node>/change_state``,
    ``/<node>/get_state``) from ``client_node`` and return the response; spins ``executor``
    (which must hold both nodes) until it comes, failing the test after ``timeout_s``."""
    from lifecycle_msgs.srv import ChangeState, GetState

    kind = {"change_state": ChangeState, "get_state": GetState}[service]
    client = client_node.create_client(kind, f"/{node_name}/{service}")  # type: ignore[attr-defined]
    try:
        assert spin_until(executor, client.service_is_ready, timeout_s), f"no {service} service"
        future = client.call_async(request)
        assert spin_until(executor, future.done, timeout_s), f"{service}: no response"
        return future.result()
    finally:
        client_node.destroy_client(client)  # type: ignore[attr-defined]


def lifecycle_transition(executor: Executor, client_node: object, node_name: str,
                         label: str) -> bool:
    """Ask a managed node for a transition by label ('configure', 'activate', 'deactivate',
    'cleanup', 'shutdown') over its change_state service; whether it succeeded."""
    from lifecycle_msgs.srv import ChangeState

    request = ChangeState.Request()
    request.transition.label = label
    response = lifecycle_call(executor, client_node, node_name, "change_state", request)
    return bool(response.success)  # type: ignore[attr-defined]


def lifecycle_state(executor: Executor, client_node: object, node_name: str) -> str:
    """A managed node's current state label ('unconfigured', 'inactive', 'active', ...)."""
    from lifecycle_msgs.srv import GetState

    response = lifecycle_call(executor, client_node, node_name, "get_state", GetState.Request())
    return str(response.current_state.label)  # type: ignore[attr-defined]
