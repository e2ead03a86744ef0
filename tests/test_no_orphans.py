"""No orphans: the children a supervisor starts (hybrid_em_flight.processes.start, what the flight
launcher uses) die with it when it is SIGKILLed: none is re-parented to PID 1 and left running,
so no energy_manager, flight_plan or plant_sim outlives the launcher's SIGKILL."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hybrid_em_flight.parent_death import with_parent_death_signal

#: A launcher-like parent: starts two long-lived children as the flight launcher does, prints
#: their PIDs, then waits to be killed.
PARENT = """
import json, sys, time
from pathlib import Path
from hybrid_em_flight.processes import ros_environment, start

log_dir = Path(sys.argv[1])
env = dict(ros_environment(Path(sys.argv[2])))
kids = [start(f"child{k}", [sys.executable, "-c", "import time; time.sleep(300)"], env, log_dir)
        for k in range(2)]
print(json.dumps([c.popen.pid for c in kids]), flush=True)
time.sleep(300)
"""


def _alive(pid: int) -> bool:
    """Running (a zombie waiting for its new parent to reap it counts as dead)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (FileNotFoundError, ProcessLookupError):
        return False
    return fields[0] not in ("Z", "X")


def _wait_gone(pids: list[int], timeout_s: float) -> list[int]:
    deadline = time.monotonic() + timeout_s
    while (alive := [p for p in pids if _alive(p)]) and time.monotonic() < deadline:
        time.sleep(0.05)
    return alive


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="prctl(PR_SET_PDEATHSIG)")
def test_children_die_with_a_sigkilled_parent(tmp_path) -> None:
    profile = Path(__file__).resolve().parent.parent / "tools" / "dds" / "fastdds_loopback.xml"
    parent = subprocess.Popen([sys.executable, "-c", PARENT, str(tmp_path), str(profile)],
                              stdout=subprocess.PIPE, text=True)
    pids: list[int] = []
    try:
        line = parent.stdout.readline()  # type: ignore[union-attr]
        pids = json.loads(line)
        assert len(pids) == 2 and all(_alive(p) for p in pids)
        parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=10)
        assert _wait_gone(pids, 10.0) == [], "children outlived their SIGKILLed parent"
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait(timeout=10)
        for pid in pids:  # never leave them behind, even when the test fails
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)


def test_the_wrapped_command_runs_in_the_same_process(tmp_path) -> None:
    out = tmp_path / "pid"
    cmd = with_parent_death_signal([sys.executable, "-c",
                                    f"import os; open({str(out)!r}, 'w').write(str(os.getpid()))"])
    child = subprocess.Popen(cmd)
    assert child.wait(timeout=30) == 0
    assert int(out.read_text()) == child.pid  # exec'd in place: the PID the supervisor knows


def test_a_child_whose_parent_is_gone_does_not_start() -> None:
    """The parent died between fork and prctl: the child exits instead of running orphaned."""
    cmd = with_parent_death_signal(["true"], parent_pid=os.getpid() + 10_000_000)
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=30)
    assert done.returncode != 0 and "parent exited before the child started" in done.stderr
