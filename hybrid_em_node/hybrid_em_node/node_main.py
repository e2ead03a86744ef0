"""The ``main()`` shared by the node executables: init, spin, clean shutdown (ros2/demos style).

SIGINT and SIGTERM are handled here, not by rclpy: the handler only sets a flag, and the spin
loop (``spin_once`` with a short timeout) ends at the next check. rclpy's own handler shuts the
context down from inside the signal handler, which now and then left a node hanging in
``spin()`` at shutdown (seen as an energy manager that needed SIGKILL after SIGINT and SIGTERM).
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable
from typing import Any

#: Longest wait of one spin_once (s): how soon a signal is noticed when nothing else happens.
SPIN_TIMEOUT_S = 0.1


def run_node(factory: Callable[..., Any], args: list[str] | None = None,
             spin_timeout_s: float = SPIN_TIMEOUT_S) -> int:
    """Create the node with ``factory()`` and spin it until SIGINT/SIGTERM, shutdown, or the
    node's own ``done`` attribute turning true (the recorder's stop-on-final).

    The node is destroyed and the context shut down in every case. A node that refuses its
    configuration (ValueError from ``__init__``, or one of rclpy's ParameterExceptions) is an
    exit status 2 with one line on stderr, not a traceback.
    """
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    stop: list[int] = []

    def on_signal(signum: int, _frame: Any) -> None:
        stop.append(signum)

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    node = None
    try:
        try:
            node = factory()
        except (ValueError, ParameterException) as exc:
            print(f"{getattr(factory, '__name__', 'node')}: {exc}", file=sys.stderr)
            return 2
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        try:
            while not stop and not getattr(node, "done", False) and rclpy.ok():
                executor.spin_once(timeout_sec=spin_timeout_s)
        finally:
            executor.remove_node(node)
            executor.shutdown(timeout_sec=1.0)
        if stop:
            node.get_logger().info(f"{signal.Signals(stop[0]).name}: shutting down")
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
    return 0
