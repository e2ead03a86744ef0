"""Children that die with their parent: a command line run under a parent-death signal.

A supervisor's children run in sessions of their own (a Ctrl-C reaches the supervisor, which
stops them in order), so a supervisor killed outright (SIGKILL, the OOM killer) would leave
them running, re-parented to PID 1. :func:`with_parent_death_signal` wraps a command so that
the kernel sends the child a signal when its parent dies (Linux ``prctl(PR_SET_PDEATHSIG)``,
kept across ``execve``): a short Python trampoline sets it, checks that the parent has not died
meanwhile (it would then never fire), and execs the command in the same process (same PID).
The setting is made in the child after ``exec`` of the trampoline, not in a ``preexec_fn``
(unsafe in a multi-threaded parent, as a launcher with a DDS participant is).

SIGTERM by default: the nodes close cleanly on it (the recorder closes its bag).
"""

from __future__ import annotations

import os
import signal
import sys

__all__ = ["PR_SET_PDEATHSIG", "TRAMPOLINE", "with_parent_death_signal"]

#: linux/prctl.h.
PR_SET_PDEATHSIG = 1

#: argv: signal number, the parent's PID, then the command.
TRAMPOLINE = (
    "import ctypes, os, sys\n"
    "sig, parent = int(sys.argv[1]), int(sys.argv[2])\n"
    "libc = ctypes.CDLL(None, use_errno=True)\n"
    f"if libc.prctl({PR_SET_PDEATHSIG}, sig, 0, 0, 0) != 0:\n"
    "    sys.exit('parent-death signal: prctl failed: ' + os.strerror(ctypes.get_errno()))\n"
    "if os.getppid() != parent:\n"
    "    sys.exit('parent-death signal: the parent exited before the child started')\n"
    "os.execvp(sys.argv[3], sys.argv[3:])\n"
)


def with_parent_death_signal(cmd: list[str], sig: int = signal.SIGTERM,
                             parent_pid: int | None = None) -> list[str]:
    """``cmd`` run so that it gets ``sig`` when the process that starts it dies (on Linux;
    elsewhere ``cmd`` unchanged)."""
    if not sys.platform.startswith("linux"):
        return list(cmd)
    parent = os.getpid() if parent_pid is None else parent_pid
    return [sys.executable, "-S", "-c", TRAMPOLINE, str(int(sig)), str(parent), *cmd]
