"""The fault plan of a fault flight (parsing, its rules) and the relay's seeded drop decisions,
without DDS; and the summary's reading of a record with several flights and bags."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from hybrid_em.faults import FaultPlan, FaultPlanError, Kill, Link, LinkFault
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
