"""The ``main()`` shared by the node executables: init, spin, clean shutdown (ros2/demos style)."""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any


def run_node(factory: Callable[..., Any], args: list[str] | None = None, *,
             threads: int = 1) -> int:
    """Create the node with ``factory(context=...)`` and spin it until shutdown.

    ``threads`` > 1 spins a MultiThreadedExecutor, so that services (parameters) stay
    responsive while one callback does long work. rclpy's own SIGINT/SIGTERM handling shuts the
    context down; the node is destroyed and the context shut down in every case. A node that
    refuses its configuration (ValueError from ``__init__``) is an exit status 2, not a traceback.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, \
        SingleThreadedExecutor

    rclpy.init(args=args)
    node = None
    try:
        try:
            node = factory()
        except ValueError as exc:
            print(f"{getattr(factory, '__name__', 'node')}: {exc}", file=sys.stderr)
            return 2
        executor = MultiThreadedExecutor(num_threads=threads) if threads > 1 \
            else SingleThreadedExecutor()
        executor.add_node(node)
        try:
            executor.spin()
        finally:
            executor.shutdown(timeout_sec=1.0)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
