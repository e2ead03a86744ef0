"""Amendments sent in flight over ROS (``flight --amend FILE``), each taken at the step boundary
``hybrid-em simulate --amend FILE`` takes it at: the ROS flight equals the offline one.

In-process: the flight-plan node, the plant and the energy manager in one executor, the
launcher's AmendmentClient on a node of the test pausing the plant (``pause_at_step``) and
sending the amendments of a file with all four kinds, a refused one and one after the end.
Separate processes: ``run_flight`` with a hold and a refused cut (delta 300 s): the summary lists
the revisions, the bag holds every revision of the profile, the states follow each from the step
it took effect, and ``hybrid-em report`` marks the revisions and draws the flown profile.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import pytest
from ros_helpers import import_or_skip, spin_until

from hybrid_em.amendments import parse_amendments
from hybrid_em.params import load_scenario
from hybrid_em.studies.closed_loop import ClosedLoopResult, fly

DELTA = 300.0  # 12 steps: a short flight
FOUR_KINDS = [  # all four kinds, a refused cut (no cruise left there) and one after the end
    {"at_s": 900, "cruise_airspeed_m_s": 170}, {"at_s": 1200, "hold_s": 600},
    {"at_s": 1700, "cruise_altitude_m": 11000}, {"at_s": 2100, "cut_s": 300},
    {"at_s": 2400, "cut_s": 3000}, {"at_s": 5000, "hold_s": 60}]
HOLD_AND_REFUSED = [{"at_s": 1200, "hold_s": 600}, {"at_s": 1500, "cut_s": 4000}]
REL_FUEL = 1e-4  # 0.01 %
RECORD_FIELDS = ("amendment", "at_s", "step", "time_s", "accepted", "revision",
                 "mission_length_s", "n_steps", "reason", "refusal", "carried_steps")


def _offline(items: list[dict[str, Any]]) -> ClosedLoopResult:
    scenario = load_scenario("paper", sample_interval_s=DELTA)
    return fly(scenario, "admm", amendments=parse_amendments(items))


def _same_revisions(flown: list[dict[str, Any]], offline: ClosedLoopResult) -> None:
    expected = [dataclasses.asdict(r) for r in offline.revisions]
    assert [{k: r[k] for k in RECORD_FIELDS} for r in flown] == \
        [{k: r[k] for k in RECORD_FIELDS} for r in expected]


def test_the_pause_steps_are_the_offline_boundaries() -> None:
    from hybrid_em_flight.amending import first_pause, plant_arguments

    from hybrid_em.studies.amended_flight import arrival_steps

    amendments = parse_amendments(FOUR_KINDS)
    assert [k for k, _ in arrival_steps(amendments, DELTA)] == [3, 4, 6, 7, 8, 17]
    offline = _offline(FOUR_KINDS)
    assert [r.step for r in offline.revisions] == [3, 4, 6, 7, 8]
    scenario = load_scenario("paper", sample_interval_s=DELTA)
    assert first_pause(scenario, amendments) == 2
    assert plant_arguments(scenario, amendments, 3) == [
        "-p", "pause_at_step:=2", "-p", "wait_for_subscribers:=3"]
    assert first_pause(scenario, parse_amendments([{"at_s": 0, "hold_s": 60}])) == -1
    assert first_pause(scenario, parse_amendments([{"at_s": 3500, "hold_s": 60}])) == -1


def test_four_kinds_in_flight_equal_simulate_amend(ros_context, ros_executor) -> None:  # noqa: ANN001
    rclpy = import_or_skip("rclpy")
    plant_node = import_or_skip("plant_sim.node")
    from hybrid_em_flight.amending import AmendmentClient, first_pause
    from hybrid_em_node.energy_manager import EnergyManagerNode
    from hybrid_em_node.flight_plan import FlightPlanNode
    from rclpy.parameter import Parameter

    from hybrid_em_msgs.msg import AircraftState, GuidanceProfile
    from hybrid_em_ros import interfaces

    scenario = load_scenario("paper", sample_interval_s=DELTA)
    amendments = parse_amendments(FOUR_KINDS)
    served = [Parameter("mission_source", value="profile"),
              Parameter("sample_interval", value=DELTA)]
    flight_plan = FlightPlanNode(context=ros_context, parameter_overrides=[
        Parameter("sample_interval", value=DELTA)])
    plant = plant_node.PlantSimNode(context=ros_context, parameter_overrides=served + [
        Parameter("start_delay", value=0.2), Parameter("republish_period", value=0.2),
        Parameter("setpoint_timeout", value=60.0), Parameter("hold_start", value=True),
        Parameter("wait_for_subscribers", value=2),
        Parameter("pause_at_step", value=first_pause(scenario, amendments))])
    manager = EnergyManagerNode(context=ros_context, parameter_overrides=served + [
        Parameter("autostart", value=True)])
    tester = rclpy.create_node("amend_launcher", context=ros_context)
    profiles: list[GuidanceProfile] = []
    tester.create_subscription(GuidanceProfile, interfaces.PROFILE_TOPIC, profiles.append,
                               interfaces.qos("history"))
    revision_of: dict[int, int] = {}  # step -> the plan revision its state says it is flown on
    tester.create_subscription(
        AircraftState, interfaces.STATE_TOPIC,
        lambda m: revision_of.setdefault(int(m.step), int(m.plan_revision)),
        interfaces.qos("stream"))
    nodes = (flight_plan, plant, manager, tester)
    for node in nodes:
        ros_executor.add_node(node)
    client = AmendmentClient(tester, lambda t: ros_executor.spin_once(timeout_sec=t),
                             scenario, amendments)
    try:
        import time

        deadline = time.monotonic() + 300.0
        client.wait_ready(deadline)
        client.before_release(deadline)
        assert plant.set_parameters([Parameter("hold_start", value=False)])[0].successful

        def flown() -> bool:
            client.poll(deadline)
            return plant.phase is plant_node.Phase.DONE and not client.pending

        assert spin_until(ros_executor, flown, 300.0), \
            f"flight stuck at step {plant.state.step} (pause {plant.pause_at_step})"
        offline = _offline(FOUR_KINDS)
        report = client.report()
        _same_revisions(report["revisions"], offline)
        assert report["not_reached"] == ["hold 60 s at 5000 s"]
        summary = plant.summary()
        assert summary["rejected"] == summary["mismatched"] == summary["timeouts"] == 0
        assert manager.rejections == 0
        assert summary["steps"] == offline.revisions[-2].n_steps == 13
        assert summary["fuel_burnt_kg"] == pytest.approx(offline.fuel_kg, rel=REL_FUEL)
        assert plant.states[-1].energy_mj == pytest.approx(
            offline.final_state.energy_mj, abs=1e-3)
        lo, _ = scenario.battery.energy_bounds_mj
        assert abs(plant.states[-1].energy_mj - lo) <= 1.0
        # Each revision flown from the step it took effect at, as offline.
        first: dict[int, int] = {}
        for step, revision in sorted(revision_of.items()):
            first.setdefault(revision, step)
        assert first == {0: 0, 1: 3, 2: 4, 3: 6, 4: 7}
        assert client.mission.scenario.flight_plan == offline.scenario.flight_plan
        assert sorted({int(p.revision) for p in profiles}) == [0, 1, 2, 3, 4]
    finally:
        client.close()
        for node in nodes:
            node.destroy_node()
