"""The ``main()`` of every hybrid-em node: ros2/demos' talker (init, spin in ``try``,
KeyboardInterrupt / ExternalShutdownException, then destroy and ``try_shutdown``) with what the
launcher and the tests need besides:

- SIGINT and SIGTERM only set a flag, which the spin loop (``spin_once`` with a short timeout)
  checks; rclpy's own handler shuts the context down inside the signal handler, which now and
  then left a node hanging in ``spin()`` (an energy manager that needed SIGKILL). The node logs
  ``<SIGNAL>: shutting down`` and exits 0.
- The node's own ``done`` attribute turning true ends the spin too (the recorder's
  stop-on-final).
- A start-up input that cannot be used is one line on stderr and exit status 2, not a
  traceback (:func:`run_node`).
- With :data:`TIMING_DIR_ENV` set (the flight launcher sets it), the node's start-up times go to
  ``<dir>/<node>-<pid>.timing.json``: ``imports`` (its modules imported, ``main`` entered) and
  ``node_up`` (the node constructed), wall seconds since the epoch; and ``finished`` once the
  node is destroyed (what it wrote is closed: the recorder's bag), before the context's shutdown
  and the interpreter's exit (a few tenths of a second), which the launcher need not wait for.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from . import parameters

#: Longest wait of one spin_once (s): how soon a signal is noticed when nothing else happens.
SPIN_TIMEOUT_S = 0.1
#: Environment variable naming the directory of the start-up timing files.
TIMING_DIR_ENV = "HYBRID_EM_TIMING_DIR"


def run_node(factory: Callable[..., Any], args: list[str] | None = None,
             spin_timeout_s: float = SPIN_TIMEOUT_S) -> int:
    """Create the node with ``factory()`` and spin it until SIGINT/SIGTERM, shutdown, or its
    ``done`` turning true; the node is destroyed and the context shut down in every case.

    Exit status 2 with one line on stderr for: a ``--params-file`` that is missing, a
    directory, not YAML, empty or without a section for this node; arguments rclpy cannot
    parse; a node that refuses its configuration (ValueError or OSError from ``__init__``, or
    one of rclpy's ParameterExceptions); a parameter given (``-p`` or a params file) that the
    node does not declare (rclpy would keep it silently).
    """
    imported = time.time()
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    name = getattr(factory, "__name__", "node")
    argv = list(sys.argv if args is None else args)
    try:
        sections = {path: parameters.params_file_sections(path)
                    for path in parameters.params_files(argv)}
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except ValueError as exc:
        return _refuse(name, str(exc))
    except Exception as exc:  # noqa: BLE001 - rclpy's parse errors have no common type
        return _refuse(name, f"the ROS arguments could not be used: {_one_line(exc)}")
    stop: list[int] = []
    previous = {s: signal.signal(s, lambda signum, _: stop.append(signum))
                for s in (signal.SIGINT, signal.SIGTERM)}
    node = None
    times: dict[str, float] = {}
    try:
        try:
            node = factory()
        except (ValueError, OSError, ParameterException) as exc:
            return _refuse(name, _one_line(exc))
        times = {"imports": imported, "node_up": time.time()}
        _write_timing(node.get_name(), times)
        why = _unused_configuration(node, argv, sections)
        if why:
            # A node that made something at start-up (the recorder's bag) takes it back.
            getattr(node, "abandon", lambda: None)()
            return _refuse(name, why)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop and not getattr(node, "done", False) and rclpy.ok():
            executor.spin_once(timeout_sec=spin_timeout_s)
        if stop:
            node.get_logger().info(f"{signal.Signals(stop[0]).name}: shutting down")
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node_name = node.get_name()
            node.destroy_node()
            if times:
                _write_timing(node_name, {**times, "finished": time.time()})
        rclpy.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
    return 0


def _refuse(name: str, why: str) -> int:
    print(f"{name}: {why}", file=sys.stderr)
    return 2


def _write_timing(node: str, times: dict[str, float]) -> None:
    """The start-up times, when the launcher asked for them (never fails the node)."""
    folder = os.environ.get(TIMING_DIR_ENV)
    if folder:
        path = Path(folder) / f"{node}-{os.getpid()}.timing.json"
        with contextlib.suppress(OSError):  # replaced whole: a reader never sees half of it
            path.with_suffix(".tmp").write_text(json.dumps(times), encoding="utf-8")
            os.replace(path.with_suffix(".tmp"), path)


def _unused_configuration(node: Any, argv: list[str],
                          sections: dict[str, dict[str, dict[str, Any]]]) -> str:
    """Why the configuration given does not reach the node ('' if it does): a params file
    without a section for it, or a parameter it does not declare."""
    node_name, full = node.get_name(), node.get_fully_qualified_name()
    for path, keys in sections.items():
        if not any(k in (node_name, full, full.lstrip("/")) or "*" in k for k in keys):
            return (f"--params-file {path}: no section for node {node_name!r} (sections: "
                    f"{', '.join(keys)})")
    unknown = sorted(n for n in parameters.given_parameters(argv, node_name, full, sections)
                     if not node.has_parameter(n))
    if unknown:
        return (f"unknown parameter {unknown[0]!r}: {node_name} declares no such parameter"
                + (f" (also unknown: {', '.join(unknown[1:])})" if unknown[1:] else ""))
    return ""


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__
