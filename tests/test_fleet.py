"""Many aircraft in one ROS domain: ``flight --aircraft 2`` flies two complete namespaced flights
(each ``flight --namespace acK``: its outputs under runs/<name>/acK/, its bag of /acK's topics
only, its own flight_id), each burning what the mission flown offline (a solo lockstep flight)
burns, which is what a solo flight in the root namespace flown at the same time in the same domain
burns; and a launcher's lifecycle requests reach only the managed node of its own namespace."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from ros_helpers import import_or_skip

import_or_skip("rclpy")
import_or_skip("plant_sim.node")

from hybrid_em_flight.graph_readiness import (  # noqa: E402
    GraphProbe,
    ReadinessError,
    activate_managed,
)
from rosbags.highlevel import AnyReader  # noqa: E402

DELTA = 300.0
#: The topics each aircraft's bag holds: its namespace's, its own /clock and /diagnostics.
TOPICS = {"aircraft/state", "energy_manager/setpoint", "energy_manager/diagnostics",
          "diagnostics", "flight_plan/profile", "clock"}


#: A child process spinning a lifecycle node named energy_manager in each namespace of argv[1:];
#: it prints "<namespace> <transition>" for each transition and ends when its stdin closes. The
#: nodes live in their own process, as in a flight: only the launchers are in the test's.
_MANAGED = """
import sys, threading
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn

class Managed(LifecycleNode):
    def on_configure(self, state):
        print(self.get_namespace(), "configure", flush=True)
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state):
        print(self.get_namespace(), "activate", flush=True)
        return TransitionCallbackReturn.SUCCESS

rclpy.init()
executor = SingleThreadedExecutor()
for namespace in sys.argv[1:]:
    executor.add_node(Managed("energy_manager", namespace=namespace))
closed = threading.Event()
threading.Thread(target=lambda: (sys.stdin.read(), closed.set()), daemon=True).start()
while not closed.is_set():
    executor.spin_once(timeout_sec=0.05)
rclpy.shutdown()
"""


def _activate(namespace: str, deadline_s: float) -> str:
    """What a launcher of ``namespace`` does to the energy manager it addresses (its probe the
    only participant in this process while it runs)."""
    probe = GraphProbe(dict(os.environ), "launcher", namespace)
    try:
        return activate_managed(probe, "energy_manager", time.monotonic() + deadline_s)
    finally:
        probe.close()


def test_a_launchers_lifecycle_requests_reach_only_its_namespace() -> None:
    """Two energy managers of the same name in /ac1 and /ac2 (one process): the /ac2 launcher
    configures and activates its own only; a launcher of /ac3 finds no energy manager at all; the
    /ac1 launcher then brings up its own."""
    managed = subprocess.Popen([sys.executable, "-c", _MANAGED, "/ac1", "/ac2"],
                               stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert _activate("/ac2", 30.0) == "configure, activate"
        with pytest.raises(ReadinessError, match="/ac3/energy_manager/change_state did not "):
            _activate("/ac3", 1.0)
        assert _activate("/ac1", 30.0) == "configure, activate"
    finally:
        try:
            output = managed.communicate(timeout=30)[0]
        finally:
            if managed.poll() is None:
                managed.kill()
                managed.wait()
    assert managed.returncode == 0, output
    assert output.split("\n") == ["/ac2 configure", "/ac2 activate", "/ac1 configure",
                                   "/ac1 activate", ""]


def _flight(*args: str) -> subprocess.Popen[str]:
    cmd = [sys.executable, "-m", "hybrid_em_flight.flight", "--delta", str(DELTA),
           "--timeout", "240", *args]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.fixture(scope="module")
def flights(tmp_path_factory):  # noqa: ANN201
    """The fleet, and at the same time in the same domain a solo flight in the root namespace
    (laid out as ever: runs/<name>/summary.json), whose launcher's requests go to its own nodes
    only."""
    runs = tmp_path_factory.mktemp("runs")
    fleet = _flight("--aircraft", "2", "--name", "pair", "--runs-dir", str(runs))
    solo = _flight("--name", "solo", "--runs-dir", str(runs / "solo-runs"), "--no-offline")
    try:
        outputs = [p.communicate(timeout=420)[0] for p in (fleet, solo)]
    finally:
        for p in (fleet, solo):
            if p.poll() is None:
                p.kill()
                p.wait()
    assert solo.returncode == 0, outputs[1]
    summary = json.loads((runs / "solo-runs" / "solo" / "summary.json").read_text())
    assert summary["namespace"] == "" and summary["bag"] == str(runs / "solo-runs" / "solo"
                                                                 / "bag")
    assert "/aircraft/state" in summary["message_counts"]
    return runs, (fleet.returncode, outputs[0]), summary


def test_two_aircraft_fly_complete_flights_side_by_side(flights) -> None:  # noqa: ANN001
    runs, (code, output), solo = flights
    assert code == 0, output
    assert "/ac1" in output and "/ac2" in output
    fleet_summary = json.loads((runs / "pair" / "summary.json").read_text())
    assert (runs / "latest").resolve() == (runs / "pair").resolve()
    assert fleet_summary["aircraft"] == 2
    flights = fleet_summary["flights"]
    assert [f["namespace"] for f in flights] == ["ac1", "ac2"]
    offline = fleet_summary["offline_fuel_burnt_kg"]
    ids = set()
    for f in flights:
        ns = f["namespace"]
        out = runs / "pair" / ns
        own = json.loads((out / "summary.json").read_text())
        assert f["summary"] == str(out / "summary.json") and f["exit_code"] == 0
        assert own["namespace"] == ns and own["bag"] == str(out / "bag")
        assert own["ros_domain_id"] == fleet_summary["ros_domain_id"]  # one domain
        assert own["lifecycle"] == "configure, activate"
        assert own["record_complete"] and own["steps_flown"] == own["mission_steps"] == 12
        assert own["solves"] == 12 and own["fallbacks"] == 0
        assert (out / "logs" / "plant_sim.log").is_file()
        # Every command line puts its node in the namespace.
        assert all(f"__ns:=/{ns}" in c for c in own["commands"].values())
        # The bag holds this aircraft's topics only, and its states one flight's.
        assert set(own["message_counts"]) == {f"/{ns}/{t}" for t in TOPICS}
        with AnyReader([out / "bag"]) as reader:
            assert {c.topic for c in reader.connections} == {f"/{ns}/{t}" for t in TOPICS}
        assert isinstance(f["flight_id"], int) and f["flight_id"] == own["plant"]["flight_id"]
        ids.add(f["flight_id"])
        # Each burns what a solo flight burns, and what the offline loop does.
        assert f["fuel_burnt_kg"] == own["fuel_burnt_kg"] == solo["fuel_burnt_kg"]
        assert own["final_battery_energy_j"] == solo["final_battery_energy_j"]
        assert f["fuel_burnt_kg"] == pytest.approx(offline, rel=1e-9)
    assert len(ids) == 2  # two flights, told apart by their flight_id
    assert fleet_summary["fuel_spread_kg"] == pytest.approx(0.0, abs=1e-9)


def test_a_namespace_the_fleet_refuses_is_named() -> None:
    cmd = [sys.executable, "-m", "hybrid_em_flight.flight", "--aircraft", "2", "--namespace",
           "ac9", "--runs-dir", "/nonexistent/never"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 2
    assert "--aircraft with --namespace ac9" in done.stderr
    assert not Path("/nonexistent/never").exists()


def _descendants(root: int) -> dict[int, str]:
    """The running processes below ``root`` (PID -> command line), from /proc."""
    parents: dict[int, int] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[0] not in ("Z", "X"):
            parents[int(stat.parent.name)] = int(fields[1])
    found: dict[int, str] = {}
    frontier = [root]
    while frontier:
        pid = frontier.pop()
        for child, parent in parents.items():
            if parent == pid and child not in found:
                try:
                    found[child] = (Path(f"/proc/{child}/cmdline").read_bytes()
                                    .replace(b"\0", b" ").decode(errors="replace"))
                except OSError:
                    continue
                frontier.append(child)
    return found


def _still_running(processes: dict[int, str]) -> dict[int, str]:
    """Those of ``processes`` (PID -> command line) still running as that command (a PID
    reused by another process is not one of them)."""
    out = {}
    for pid, cmd in processes.items():
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
            now = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(
                errors="replace")
        except OSError:
            continue
        if state not in ("Z", "X") and now == cmd:
            out[pid] = cmd
    return out


def _wait_for(predicate, timeout_s: float) -> bool:  # noqa: ANN001
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.05)
    return True


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="prctl(PR_SET_PDEATHSIG)")
def test_a_sigkilled_fleet_takes_its_aircraft_with_it(tmp_path: Path) -> None:
    fleet = subprocess.Popen([sys.executable, "-m", "hybrid_em_flight.flight", "--aircraft", "1",
                              "--delta", str(DELTA), "--name", "killed", "--runs-dir",
                              str(tmp_path), "--no-offline"], stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    below: dict[int, str] = {}
    try:
        nodes = ("lib/plant_sim/plant_sim", "lib/hybrid_em_node/energy_manager",
                 "lib/hybrid_em_node/recorder", "lib/hybrid_em_node/flight_plan")

        def all_up() -> bool:  # each node exec'd (past its parent-death trampoline)
            below.update(_descendants(fleet.pid))
            return all(any(n in cmd and "prctl" not in cmd for cmd in below.values())
                       for n in nodes)

        assert _wait_for(all_up, 120.0), f"the aircraft's nodes did not start: {below}"
        fleet.send_signal(signal.SIGKILL)
        fleet.wait(timeout=10)
        assert _wait_for(lambda: not _still_running(below), 60.0), \
            f"outlived the fleet: {list(_still_running(below).values())}"
        # Killed before the flight ended: the aircraft wrote no summary.
        assert not (tmp_path / "killed" / "ac1" / "summary.json").exists()
    finally:
        if fleet.poll() is None:
            fleet.kill()
            fleet.wait(timeout=10)
        for pid in _still_running(below):  # never leave one behind, even when the test fails
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
