"""The ``main()`` shared by the node executables: init, spin, clean shutdown (ros2/demos style).

SIGINT and SIGTERM are handled here, not by rclpy: the handler only sets a flag, and the spin
loop (``spin_once`` with a short timeout) ends at the next check. rclpy's own handler shuts the
context down from inside the signal handler, which now and then left a node hanging in
``spin()`` at shutdown (seen as an energy manager that needed SIGKILL after SIGINT and SIGTERM).

With :data:`TIMING_DIR_ENV` set (the flight launcher sets it), the node's start-up times go to
``<dir>/<node>-<pid>.timing.json``: ``imports`` (its modules imported, ``main`` entered) and
``node_up`` (the node constructed), wall seconds since the epoch.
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

#: Longest wait of one spin_once (s): how soon a signal is noticed when nothing else happens.
SPIN_TIMEOUT_S = 0.1
#: Environment variable naming the directory of the start-up timing files.
TIMING_DIR_ENV = "HYBRID_EM_TIMING_DIR"


def run_node(factory: Callable[..., Any], args: list[str] | None = None,
             spin_timeout_s: float = SPIN_TIMEOUT_S) -> int:
    """Create the node with ``factory()`` and spin it until SIGINT/SIGTERM, shutdown, or the
    node's own ``done`` attribute turning true (the recorder's stop-on-final).

    The node is destroyed and the context shut down in every case. Exit status 2 with one line
    on stderr, not a traceback, for: a ``--params-file`` that is missing, a directory, not
    YAML, empty or without a section for this node; arguments rclpy cannot parse; a node that
    refuses its configuration (ValueError or OSError from ``__init__``, or one of rclpy's
    ParameterExceptions); a parameter given (``-p`` or a params file) that the node does not
    declare (rclpy would keep it silently).
    """
    imported = time.time()
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    stop: list[int] = []

    def on_signal(signum: int, _frame: Any) -> None:
        stop.append(signum)

    name = getattr(factory, "__name__", "node")
    argv = list(sys.argv if args is None else args)
    files = params_files(argv)
    try:
        sections = [params_file_sections(path) for path in files]
    except ValueError as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        return 2
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: BLE001 - rclpy's parse errors have no common type
        print(f"{name}: the ROS arguments could not be used: {_one_line(exc)}", file=sys.stderr)
        return 2
    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    node = None
    try:
        try:
            node = factory()
        except (ValueError, OSError, ParameterException) as exc:
            print(f"{name}: {_one_line(exc)}", file=sys.stderr)
            return 2
        _write_timing(node.get_name(), {"imports": imported, "node_up": time.time()})
        why = _unused_configuration(node, files, sections)
        if why:
            print(f"{name}: {why}", file=sys.stderr)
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


def _write_timing(node: str, times: dict[str, float]) -> None:
    """The start-up times, when the launcher asked for them (never fails the node)."""
    folder = os.environ.get(TIMING_DIR_ENV)
    if folder:
        with contextlib.suppress(OSError):
            (Path(folder) / f"{node}-{os.getpid()}.timing.json").write_text(
                json.dumps(times), encoding="utf-8")


def params_files(argv: list[str]) -> list[str]:
    """The ``--params-file`` paths among ROS arguments."""
    return [argv[i + 1] for i, a in enumerate(argv[:-1]) if a == "--params-file"]


def params_file_sections(path: str) -> list[str]:
    """The node sections of a ROS params file; ValueError naming the file and the rule if it is
    missing, a directory, not YAML, empty or not a mapping of sections."""
    import yaml

    p = Path(path)
    if p.is_dir():
        raise ValueError(f"--params-file {path}: a directory, must be a YAML file")
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"--params-file {path}: no such file") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ValueError(f"--params-file {path}: not a readable YAML file "
                         f"({_one_line(exc)})") from None
    if data is None:
        raise ValueError(f"--params-file {path}: empty, must hold a section per node "
                         "(node_name: {ros__parameters: ...})")
    if not isinstance(data, dict) or not all(isinstance(v, dict) and "ros__parameters" in v
                                             for v in data.values()):
        raise ValueError(f"--params-file {path}: must map node names to "
                         "{ros__parameters: ...}")
    return [str(k) for k in data]


def _unused_configuration(node: Any, files: list[str], sections: list[list[str]]) -> str:
    """Why the configuration given does not reach the node ('' if it does): a params file
    without a section for it, or an override it does not declare."""
    from .parameters import unknown_overrides

    node_name = node.get_name()
    full = node.get_fully_qualified_name()
    for path, keys in zip(files, sections, strict=True):
        if not any(k in (node_name, full, full.lstrip("/")) or "*" in k for k in keys):
            return (f"--params-file {path}: no section for node {node_name!r} (sections: "
                    f"{', '.join(keys)})")
    unknown = unknown_overrides(node)
    if unknown:
        return (f"unknown parameter {unknown[0]!r}: {node_name} declares no such parameter"
                + (f" (also unknown: {', '.join(unknown[1:])})" if unknown[1:] else ""))
    return ""


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__
