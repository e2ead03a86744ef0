"""The fault plan of a fault flight (parsing, its rules), the relay's seeded drop decisions, the
relay's remappings and the supervisor's kill bookkeeping (with sleeping processes), without DDS;
and the summary's reading of a record with several flights and bags."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
from hybrid_em_flight.faults import (
    FaultPlan,
    FaultPlanError,
    FaultSupervisor,
    Kill,
    Link,
    LinkFault,
    relay_endpoints,
    relayed,
    remap_args,
)
from hybrid_em_flight.processes import FlightError, start, stop, wait_for_exit
from hybrid_em_flight.readiness import Endpoint

from hybrid_em.studies.flight_summary import (
    FlightRecord,
    Received,
    merge_records,
    split_flights,
    step_sources,
)

TOPICS = ["/aircraft/state", "/energy_manager/setpoint"]


def test_kill_parsing() -> None:
    assert Kill.parse("energy_manager@10+2") == Kill("energy_manager", 10, 2.0)
    assert Kill.parse("recorder@3") == Kill("recorder", 3, None)
    assert Kill.parse("plant_sim@0+0.5").restart_s == 0.5
    assert str(Kill.parse("energy_manager@10+2")) == "energy_manager@10+2"


@pytest.mark.parametrize(("text", "names"), [
    ("energy_manager", "NODE@STEP"),
    ("@3", "NODE@STEP"),
    ("planner@3", "node must be one of"),
    ("recorder@x", "STEP 'x'"),
    ("recorder@-1", "STEP must be an integer >= 0"),
    ("recorder@2+soon", "RESTART_S 'soon'"),
    ("recorder@2+-1", "RESTART_S must be"),
    ("recorder@2+nan", "RESTART_S must be"),
])
def test_bad_kills_name_the_rule(text: str, names: str) -> None:
    with pytest.raises(FaultPlanError, match="--kill") as exc:
        Kill.parse(text)
    assert names in str(exc.value)


def test_plan_from_options_merges_a_topic_and_orders_kills() -> None:
    plan = FaultPlan.from_options(
        kills=["recorder@5+1", "energy_manager@2"],
        drops=["/aircraft/state=0.2"], delays=["aircraft/state=50", "/energy_manager/setpoint=5"],
        seed=7, topics=TOPICS)
    assert [k.node for k in plan.kills] == ["energy_manager", "recorder"]
    assert plan.link("/aircraft/state") == LinkFault("/aircraft/state", 0.2, 50.0)
    assert plan.link("energy_manager/setpoint") == LinkFault("/energy_manager/setpoint", 0.0, 5.0)
    assert plan.link("/clock") is None
    assert plan.seed == 7 and bool(plan)
    assert plan.describe() == ["--kill energy_manager@2", "--kill recorder@5+1",
                               "--drop /aircraft/state=0.2", "--delay /aircraft/state=50",
                               "--delay /energy_manager/setpoint=5"]
    assert not FaultPlan()


@pytest.mark.parametrize(("kwargs", "names"), [
    ({"drops": ["/aircraft/state=1.5"]}, "FRACTION must be in [0, 1]"),
    ({"drops": ["/aircraft/state"]}, "TOPIC=VALUE"),
    ({"drops": ["/aircraft/state=lots"]}, "not a number"),
    ({"drops": ["/clock=0.1"]}, "topic must be one of"),
    ({"drops": ["/aircraft/state=0.1", "aircraft/state=0.2"]}, "given twice"),
    ({"delays": ["/aircraft/state=-5"]}, "MS must be in"),
    ({"delays": ["/aircraft/state=inf"]}, "MS must be in"),
    ({"kills": ["plant_sim@3"]}, "needs +RESTART_S"),
    ({"kills": ["energy_manager@3", "energy_manager@6+1"]}, "cannot be killed again"),
    ({"kills": ["energy_manager@3+1", "energy_manager@3+1"]}, "STEP must be above"),
    ({"seed": -1}, "--seed"),
])
def test_bad_plans_name_the_option_and_rule(kwargs: dict, names: str) -> None:
    with pytest.raises(FaultPlanError) as exc:
        FaultPlan.from_options(topics=TOPICS, **kwargs)
    assert names in str(exc.value)


def test_repeated_kills_of_a_restarted_node_are_allowed() -> None:
    plan = FaultPlan.from_options(kills=["energy_manager@8", "energy_manager@3+1"])
    assert [(k.step, k.restart_s) for k in plan.kills] == [(3, 1.0), (8, None)]


def _decisions(fault: LinkFault, seed: int, n: int) -> list[float | None]:
    link = Link(fault, seed)
    return [link.decide() for _ in range(n)]


def test_drop_decisions_are_seeded_and_near_the_fraction() -> None:
    fault = LinkFault("/aircraft/state", drop_fraction=0.2, delay_ms=50.0)
    first, again = _decisions(fault, 3, 2000), _decisions(fault, 3, 2000)
    assert first == again  # the same seed: the same messages dropped
    assert first != _decisions(fault, 4, 2000)
    other = LinkFault("/energy_manager/setpoint", drop_fraction=0.2)
    assert [d is None for d in first] != [d is None for d in _decisions(other, 3, 2000)]
    dropped = sum(d is None for d in first)
    # Binomial(2000, 0.2): mean 400, standard deviation ~18; 5 sigma either side.
    assert 310 < dropped < 490
    assert {d for d in first if d is not None} == {0.05}  # the rest pass, 50 ms late

    link = Link(fault, 3)
    for _ in range(100):
        if link.decide() is not None:
            link.forwarded += 1
    r = link.report()
    assert r["received"] == 100 and r["dropped"] + r["forwarded"] == 100
    assert r["delayed"] == r["forwarded"] and r["delay_ms"] == 50.0


def test_no_drop_and_all_drop() -> None:
    assert None not in _decisions(LinkFault("/aircraft/state", 0.0), 0, 500)
    assert set(_decisions(LinkFault("/aircraft/state", 1.0), 0, 500)) == {None}


# ------------------------------------------------------------------ the summary's reading

def _state(step: int, battery_power_w: float = 0.0, final: bool = False) -> SimpleNamespace:
    return SimpleNamespace(step=step, final=final, battery_power=battery_power_w)


def test_split_flights_at_a_restarted_plant() -> None:
    states = [Received(t, _state(k)) for t, k in
              [(0, 0), (1, 0), (2, 1), (3, 2), (4, 0), (5, 1), (6, 1), (7, 2)]]
    flights = split_flights(reversed(states))  # by receive time, whatever the order given
    assert [[int(r.msg.step) for r in f] for f in flights] == [[0, 0, 1, 2], [0, 1, 1, 2]]
    assert split_flights([]) == []


def test_step_sources_from_the_plants_behaviour() -> None:
    # Step 0 flown on its setpoint, 1 with no setpoint and the battery idle, 2 with the last
    # valid power held (its own setpoint, recorded, was not flown); 3 is the final state.
    states = {0: Received(0, _state(0)), 1: Received(10, _state(1, -2e5)),
              2: Received(20, _state(2, 0.0)), 3: Received(30, _state(3, -2e5, final=True))}
    setpoints = [Received(5, SimpleNamespace(step=0, battery_power=-2e5)),
                 Received(35, SimpleNamespace(step=2, battery_power=-1e5))]
    assert step_sources(states, setpoints) == {"setpoint": 1, "held": 1, "idle": 1}


def test_merge_records_of_two_bags() -> None:
    a = FlightRecord(states=[Received(5, _state(1))], message_counts={"/a": 1, "/b": 2},
                     size_bytes=10)
    b = FlightRecord(states=[Received(1, _state(0))], message_counts={"/a": 3}, size_bytes=5)
    m = merge_records([a, b])
    assert [r.receive_ns for r in m.states] == [1, 5]
    assert m.message_counts == {"/a": 4, "/b": 2} and m.size_bytes == 15


# ------------------------------------------------------------------ relays and kills, carried out

def test_relay_remaps_only_the_consumer_and_adds_the_relays_endpoints() -> None:
    plan = FaultPlan.from_options(drops=["/aircraft/state=0.5"], topics=TOPICS)
    assert relayed("aircraft/state") == "/faults/aircraft/state"
    assert remap_args(plan) == {"energy_manager": ["-r",
                                                   "/aircraft/state:=/faults/aircraft/state"]}
    base = {"energy_manager": (Endpoint("energy_manager", "subscription", "/aircraft/state"),
                               Endpoint("energy_manager", "publisher", "/x")),
            "recorder": (Endpoint("recorder", "subscription", "/aircraft/state"),)}
    out = relay_endpoints(plan, base, "probe")
    assert out["energy_manager"] == (
        Endpoint("energy_manager", "subscription", "/faults/aircraft/state"),
        Endpoint("energy_manager", "publisher", "/x"))
    assert out["recorder"] == base["recorder"]  # the recorder hears the link as sent
    assert out["probe"] == (Endpoint("probe", "subscription", "/aircraft/state"),
                            Endpoint("probe", "publisher", "/faults/aircraft/state"))


SLEEPER = [sys.executable, "-c", "import time; time.sleep(120)"]


def test_supervisor_kills_at_the_step_and_restarts_after_the_delay(tmp_path: Path) -> None:
    """The kill bookkeeping with real processes (sleepers), no DDS: the step is a variable."""
    plan = FaultPlan.from_options(kills=["energy_manager@2+0", "recorder@3+0.5"])
    cmds = {"energy_manager": SLEEPER, "recorder": [*SLEEPER, "bag_path:=/old"]}
    step = [-1]
    brought_up: list[str] = []
    children = [start(name, cmd, os.environ.copy(), tmp_path) for name, cmd in cmds.items()]
    sup = FaultSupervisor(plan, {c.name: c for c in children}, cmds, os.environ.copy(),
                          tmp_path, tmp_path, time.monotonic(), step=lambda: step[0],
                          bring_up=lambda node: brought_up.append(node) or "configure",
                          children=list(children), bags=[tmp_path / "bag"])
    try:
        sup.poll(now=0.0)
        assert sup.down() == set() and all(e.killed_at_s is None for e in sup.events)
        step[0] = 2
        first_em = sup.current["energy_manager"]
        sup.poll(restarts=False, now=10.0)  # from a callback: kills only
        assert sup.down() == {"energy_manager"} and sup.restart_pending("energy_manager")
        assert sup.events[0].killed_at_step == 2 and sup.events[0].exit_code == -9
        sup.check()  # a killed node is not a failure
        sup.poll(now=10.0)
        assert sup.current["energy_manager"] is not first_em and sup.down() == set()
        assert brought_up == ["energy_manager"] and sup.events[0].lifecycle == "configure"
        assert (tmp_path / "energy_manager-2.log").is_file()
        step[0] = 5
        sup.poll(now=20.0)
        assert sup.down() == {"recorder"} and sup.killed_bags == [tmp_path / "bag"]
        sup.poll(now=20.4)  # the restart is not due yet
        assert sup.restart_pending("recorder")
        sup.poll(now=20.6)
        assert sup.current["recorder"].popen.args[-1] == f"bag_path:={tmp_path / 'bag-2'}"
        assert sup.bags == [tmp_path / "bag", tmp_path / "bag-2"]
        assert len(sup.children) == 4
        assert not sup.finished(None, 5.0, 30.0)  # no final state yet
        assert not sup.finished(30.0, 5.0, 31.0) and sup.finished(30.0, 5.0, 35.0)
        report = sup.report(flights_seen=1)
        assert [k["fired"] for k in report["kills"]] == [True, True]
        assert report["kills"][1]["bag"] == str(tmp_path / "bag-2")
        assert report["plan"] == ["--kill energy_manager@2+0", "--kill recorder@3+0.5"]
    finally:
        stop(sup.children, 5.0)
    sup.current["energy_manager"] = start("energy_manager", [sys.executable, "-c",
                                                             "raise SystemExit(3)"],
                                          os.environ.copy(), tmp_path, log_name="failing")
    sup.current["energy_manager"].popen.wait(timeout=60)
    with pytest.raises(FlightError, match="energy_manager exited with 3"):
        sup.check()


def test_wait_for_exit_notices_a_failing_other_and_the_deadline(tmp_path: Path) -> None:
    env = os.environ.copy()
    quick = start("recorder", [sys.executable, "-c", "pass"], env, tmp_path)
    wait_for_exit(quick, [], time.monotonic() + 60.0, lambda: "timeout")
    sleeper = start("recorder", SLEEPER, env, tmp_path, log_name="sleeper")
    failing = start("plant_sim", [sys.executable, "-c", "raise SystemExit(4)"], env, tmp_path)
    try:
        with pytest.raises(FlightError, match="plant_sim exited with 4"):
            wait_for_exit(sleeper, [failing], time.monotonic() + 60.0, lambda: "timeout")
        with pytest.raises(FlightError, match="^no final state, said lazily$"):
            wait_for_exit(sleeper, [], time.monotonic() + 0.2,
                          lambda: "no final state, said lazily")
    finally:
        stop([sleeper, failing], 5.0)


def test_a_child_done_with_its_work_is_left_to_exit_by_itself(tmp_path: Path) -> None:
    """wait_for_exit returns once ``finished`` says the work is done (the process still
    running); stop then signals the others but waits for it, which exits 0 by itself (a
    SIGINT would end it with KeyboardInterrupt's status)."""
    env = os.environ.copy()
    marker = tmp_path / "finished"
    code = (f"import pathlib, time\npathlib.Path({str(marker)!r}).write_text('x')\n"
            f"deadline = time.monotonic() + 60\n"
            f"while not pathlib.Path({str(marker)!r} + '.go').exists():\n"
            f"    assert time.monotonic() < deadline\n    time.sleep(0.01)\n")
    finishing = start("recorder", [sys.executable, "-c", code], env, tmp_path)
    sleeper = start("plant_sim", SLEEPER, env, tmp_path)
    try:
        assert wait_for_exit(finishing, [sleeper], time.monotonic() + 60.0, lambda: "timeout",
                             finished=marker.exists)
        assert finishing.popen.poll() is None
        (tmp_path / "finished.go").write_text("x")  # it may exit now, on its own
        codes = stop([sleeper, finishing], 30.0, exiting=[finishing])
        assert codes["recorder"] == 0
        assert codes["plant_sim"] not in (None, 0)  # the sleeper was signalled
    finally:
        stop([sleeper, finishing], 5.0)
