"""Supervising the processes of a flight: start them with their output in log files, watch for
failures, wait for one to finish, stop them by PID. ROS-free (they are ROS nodes, but
nothing here talks to ROS), so it serves the flight launcher and any other supervisor.
"""

from __future__ import annotations

import contextlib
import os
import random
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .parent_death import with_parent_death_signal


class FlightError(RuntimeError):
    """The flight could not be completed (a process failed, or the time ran out)."""


def run_for_status(call: Callable[[], Any], input_error: type[Exception],
                   failures: tuple[type[BaseException], ...], stopped: str
                   ) -> tuple[Any, int | None]:
    """``call()`` for a command line: ``(its result, None)``, or ``(None, exit status)`` with the
    reason on stderr: 2 for an ``input_error`` (a bad option), 1 for one of ``failures``, 130 on
    Ctrl-C (``stopped``: what was stopped then)."""
    try:
        return call(), None
    except input_error as exc:
        print(f"flight: {exc}", file=sys.stderr)
        return None, 2
    except failures as exc:
        print(f"flight: {exc}", file=sys.stderr)
        return None, 1
    except KeyboardInterrupt:
        print(f"flight: interrupted; {stopped} stopped", file=sys.stderr)
        return None, 130


def ros_environment(dds_profile: Path, base: dict[str, str] | None = None
                    ) -> dict[str, str]:
    """The environment of every child: loopback-only DDS (``dds_profile``, the Fast DDS
    profile, unless one is set already) and one ROS_DOMAIN_ID (kept if set)."""
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    profile = dds_profile
    if not env.get("FASTRTPS_DEFAULT_PROFILES_FILE") and profile.is_file():
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    if not env.get("FASTRTPS_DEFAULT_PROFILES_FILE"):
        raise FlightError("FASTRTPS_DEFAULT_PROFILES_FILE is unset and the loopback profile "
                          f"{profile} is missing: refusing to start DDS without it")
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(1, 100)))
    env["PYTHONUNBUFFERED"] = "1"
    return env


# ---------------------------------------------------------------------------- processes


@dataclass
class Child:
    """A started process and its log file."""

    name: str
    popen: subprocess.Popen[bytes]
    log_path: Path

    def tail(self, lines: int = 15) -> str:
        try:
            text = self.log_path.read_text(encoding="utf-8", errors="replace")
        except OSError:
            return ""
        return "\n".join(text.splitlines()[-lines:])


def start(name: str, cmd: list[str], env: dict[str, str], log_dir: Path,
          log_name: str = "") -> Child:
    """Start ``cmd`` with its output in ``log_dir/<log_name or name>.log``; it gets SIGTERM
    when this process dies (:mod:`.parent_death`), so no child outlives a killed
    supervisor."""
    log_path = log_dir / f"{log_name or name}.log"
    with log_path.open("wb") as log:
        log.write((" ".join(cmd) + "\n").encode())
        log.flush()
        # A session of its own: a Ctrl-C in the terminal reaches this script, which then stops
        # the children in order, rather than every process at once.
        popen = subprocess.Popen(with_parent_death_signal(cmd), env=env,
                                 stdin=subprocess.DEVNULL,
                                 stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    return Child(name, popen, log_path)


def kill(child: Child, timeout_s: float = 5.0) -> int | None:
    """SIGKILL ``child`` by its PID (a fault injected, not a stop: it gets no chance to clean
    up) and reap it; returns its exit status (None if it did not die within ``timeout_s``)."""
    with contextlib.suppress(ProcessLookupError):  # exited meanwhile
        child.popen.send_signal(signal.SIGKILL)
    with contextlib.suppress(subprocess.TimeoutExpired):
        child.popen.wait(timeout=timeout_s)
    return child.popen.poll()


def restart(child: Child, cmd: list[str], env: dict[str, str], log_dir: Path,
            generation: int) -> Child:
    """Start ``child``'s process again (it must have exited) with ``cmd``, its output in
    ``log_dir/<name>-<generation>.log``; the returned Child keeps the name."""
    if child.popen.poll() is None:
        raise FlightError(f"{child.name}: still running (PID {child.popen.pid}), not restarted")
    return start(child.name, cmd, env, log_dir, log_name=f"{child.name}-{generation}")


def stop(children: list[Child], timeout_s: float,
         exiting: Sequence[Child] = ()) -> dict[str, int | None]:
    """Stop every child still running, by PID: SIGINT, then SIGTERM, then SIGKILL. Those in
    ``exiting`` (exiting by themselves) are waited for in the first round, not signalled."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        running = [c for c in children if c.popen.poll() is None]
        if not running:
            break
        for c in running:
            if sig == signal.SIGINT and c in exiting:
                continue
            with contextlib.suppress(ProcessLookupError):  # exited meanwhile
                c.popen.send_signal(sig)
        deadline = time.monotonic() + timeout_s
        for c in running:
            with contextlib.suppress(subprocess.TimeoutExpired):  # the next signal follows
                c.popen.wait(timeout=max(deadline - time.monotonic(), 0.01))
    return {c.name: c.popen.poll() for c in children}


def check_running(children: list[Child], allowed: tuple[int | None, ...] = (None,)) -> None:
    """Raise FlightError for the first child whose exit status is not in ``allowed``."""
    for c in children:
        rc = c.popen.poll()
        if rc not in allowed:
            raise FlightError(f"{c.name} exited with {rc}:\n{c.tail()}")


#: Slice of :func:`wait_for_exit` (s): how soon another child's failure is seen.
EXIT_POLL_S = 0.1


def wait_for_exit(child: Child, others: list[Child], deadline: float,
                  timeout_message: Callable[[], str],
                  finished: Callable[[], bool] | None = None) -> bool:
    """Block until ``child`` exits with status 0 (returns False) or, with ``finished``, until
    that says its work is done while it exits (True: its exit status is yet to be checked), in
    slices that notice any of ``others`` failing (exit status not 0) meanwhile, without taking
    CPU from them; FlightError on a failure, or at the (monotonic) deadline with
    ``timeout_message()``."""
    while True:
        check_running(others, allowed=(None, 0))
        if finished is not None and child.popen.poll() is None and finished():
            return True
        left = deadline - time.monotonic()
        if left <= 0:
            raise FlightError(timeout_message())
        try:
            child.popen.wait(timeout=min(EXIT_POLL_S, left))
            break
        except subprocess.TimeoutExpired:
            pass
    if child.popen.returncode != 0:
        raise FlightError(f"{child.name} exited with {child.popen.returncode}:\n{child.tail()}")
    return False
