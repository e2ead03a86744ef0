"""Supervising the processes of a flight: start them with their output in log files, hold one
back until told to go, watch for failures, stop them by PID. ROS-free (they are ROS nodes, but
nothing here talks to ROS), so it serves the flight launcher and any other supervisor.
"""

from __future__ import annotations

import contextlib
import os
import random
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path


class FlightError(RuntimeError):
    """The flight could not be completed (a process failed, or the time ran out)."""


#: A stub that imports a node's module, waits for a line on stdin (the launcher's go; EOF:
#: give up), then runs the installed executable as ``__main__`` with the ros2-run argv.
#: Usage: <python> -c PRELOAD_STUB <module> <executable> [args...]
PRELOAD_STUB = (
    "import importlib, runpy, sys\n"
    "importlib.import_module(sys.argv[1])\n"
    "if not sys.stdin.readline():\n"
    "    sys.exit('preload: no go from the launcher')\n"
    "sys.argv = sys.argv[2:]\n"
    "runpy.run_path(sys.argv[0], run_name='__main__')\n")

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

    def go(self) -> None:
        """Release a preloaded process (see PRELOAD_STUB)."""
        if self.popen.stdin is None:
            raise FlightError(f"{self.name}: not a preloaded process")
        try:
            self.popen.stdin.write(b"go\n")
            self.popen.stdin.close()
        except BrokenPipeError:
            raise FlightError(f"{self.name} exited before its go:\n{self.tail()}") from None


def preload_command(cmd: list[str], module: str) -> list[str]:
    """``cmd`` (an installed Python executable and its arguments) run by PRELOAD_STUB, with the
    interpreter of the executable's own shebang line."""
    with open(cmd[0], "rb") as fh:
        first = fh.readline().decode(errors="replace").strip()
    if not first.startswith("#!"):
        raise FlightError(f"{cmd[0]}: no shebang line, cannot preload it")
    return [*first[2:].split(), "-c", PRELOAD_STUB, module, *cmd]


def start(name: str, cmd: list[str], env: dict[str, str], log_dir: Path,
          held: bool = False) -> Child:
    """Start ``cmd`` with its output in ``log_dir/<name>.log``; ``held``: with a stdin pipe,
    for :meth:`Child.go`."""
    log_path = log_dir / f"{name}.log"
    with log_path.open("wb") as log:
        log.write((" ".join(cmd) + "\n").encode())
        log.flush()
        # A session of its own: a Ctrl-C in the terminal reaches this script, which then stops
        # the children in order, rather than every process at once.
        popen = subprocess.Popen(cmd, env=env,
                                 stdin=subprocess.PIPE if held else subprocess.DEVNULL,
                                 stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    return Child(name, popen, log_path)


def stop(children: list[Child], timeout_s: float) -> dict[str, int | None]:
    """Stop every child still running, by PID: SIGINT, then SIGTERM, then SIGKILL."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        running = [c for c in children if c.popen.poll() is None]
        if not running:
            break
        for c in running:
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
