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
from hybrid_em.mission import Mission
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
    # The sample file of the README: all four kinds and a refused cut.
    from hybrid_em.amendments import KINDS, load_amendments

    root = Path(__file__).resolve().parents[1]
    sample = load_amendments(root / "hybrid_em_flight" / "config" / "amendments.yaml")
    assert {type(a) for a in sample} == set(KINDS) and len(sample) == 5
    assert first_pause(scenario, parse_amendments([{"at_s": 3500, "hold_s": 60}])) == -1


AT_TAKE_OFF = [{"at_s": 0, "hold_s": 300}, {"at_s": 1200, "hold_s": 300}]
"""One due at step 0 (sent before the plant is released; refused: the aircraft cannot hold at
take-off speed on the ground), one accepted later."""


@pytest.mark.parametrize(("items", "first_steps", "not_reached"), [
    (FOUR_KINDS, {0: 0, 1: 3, 2: 4, 3: 6, 4: 7}, ["hold 60 s at 5000 s"]),
    (AT_TAKE_OFF, {0: 0, 1: 4}, [])], ids=["four_kinds", "at_take_off"])
def test_amendments_in_flight_equal_simulate_amend(
        ros_context, ros_executor, items, first_steps, not_reached) -> None:  # noqa: ANN001
    rclpy = import_or_skip("rclpy")
    plant_node = import_or_skip("plant_sim.node")
    from hybrid_em_flight.amending import AmendmentClient, first_pause
    from hybrid_em_node.energy_manager import EnergyManagerNode
    from hybrid_em_node.flight_plan import FlightPlanNode
    from rclpy.parameter import Parameter

    from hybrid_em_msgs.msg import AircraftState, GuidanceProfile
    from hybrid_em_ros import interfaces

    scenario = load_scenario("paper", sample_interval_s=DELTA)
    amendments = parse_amendments(items)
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
        offline = _offline(items)
        report = client.report()
        _same_revisions(report["revisions"], offline)
        assert report["not_reached"] == not_reached
        summary = plant.summary()
        assert summary["rejected"] == summary["mismatched"] == summary["timeouts"] == 0
        assert manager.rejections == 0
        assert summary["steps"] == Mission(offline.scenario).n_steps
        assert summary["fuel_burnt_kg"] == pytest.approx(offline.fuel_kg, rel=REL_FUEL)
        assert plant.states[-1].energy_mj == pytest.approx(
            offline.final_state.energy_mj, abs=1e-3)
        lo, _ = scenario.battery.energy_bounds_mj
        assert abs(plant.states[-1].energy_mj - lo) <= 1.0
        # Each revision flown from the step it took effect at, as offline.
        first: dict[int, int] = {}
        for step, revision in sorted(revision_of.items()):
            first.setdefault(revision, step)
        assert first == first_steps
        assert client.mission.scenario.flight_plan == offline.scenario.flight_plan
        assert sorted({int(p.revision) for p in profiles}) == sorted(first_steps)
    finally:
        client.close()
        for node in nodes:
            node.destroy_node()


def test_the_recorder_follows_its_flight_onto_an_amended_plan() -> None:
    """The fingerprint covers the plan's revision: the followed flight on a later revision is
    still the flight (its new fingerprint followed from then on); another flight, or an older
    revision's fingerprint after it, is not."""
    from hybrid_em.flight_identity import FlightFollower, StateIdentity

    def s(flight_id: int, step: int, fingerprint: int, revision: int) -> StateIdentity:
        return StateIdentity(flight_id, fingerprint, step, False, (1.0,), revision)

    f = FlightFollower()
    assert f.follows(s(7, 3, 100, 0)) and f.follows(s(7, 4, 101, 1))
    assert f.fingerprint == 101 and f.plan_revision == 1
    assert not f.follows(s(7, 5, 100, 0))  # the old revision's fingerprint
    assert not f.follows(s(8, 5, 102, 2))  # another flight on some revision
    assert f.follows(s(7, 5, 102, 2)) and f.fingerprint == 102


@pytest.fixture(scope="module")
def amended_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """``flight --amend`` as separate processes: a hold at 1200 s and a refused cut."""
    import_or_skip("rclpy")
    import_or_skip("plant_sim.node")
    from hybrid_em_flight.flight import main

    runs = tmp_path_factory.mktemp("runs")
    path = runs / "amend.yaml"
    path.write_text("".join(f"- {json.dumps(item)}\n" for item in HOLD_AND_REFUSED))
    assert main(["--delta", str(DELTA), "--amend", str(path), "--name", "amended",
                 "--runs-dir", str(runs), "--timeout", "300"]) == 0
    run = runs / "amended"
    return run, json.loads((run / "summary.json").read_text())


def test_flight_amend_lists_the_revisions_and_equals_simulate(
        amended_run: tuple[Path, dict[str, Any]]) -> None:
    _, s = amended_run
    offline = _offline(HOLD_AND_REFUSED)
    _same_revisions(s["revisions"], offline)
    hold, cut = s["revisions"]
    assert (hold["accepted"], hold["step"], hold["revision"], hold["mission_length_s"]) == \
        (True, 4, 1, 4200.0)
    assert not cut["accepted"] and cut["refusal"] == "unflyable" and cut["revision"] == 1
    assert "cut_s=4000: longer than the cruise left" in cut["reason"]
    assert (s["plan_revision"], s["mission_length_s"], s["steps_flown"]) == (1, 4200.0, 14)
    assert s["record_complete"] and s["steps_flown_on"]["setpoint"] == 14
    assert s["profile_revisions_recorded"] == [0, 1]
    assert s["revision_steps_recorded"] == {"0": 0, "1": 4}
    assert s["offline_fuel_burnt_kg"] == pytest.approx(offline.fuel_kg, rel=1e-12)
    assert abs(s["fuel_vs_offline_rel"]) <= REL_FUEL
    assert s["offline_revisions"] == [{"step": r.step, "accepted": r.accepted,
                                       "revision": r.revision} for r in offline.revisions]
    assert abs(s["regret_pct"]) <= 0.1
    assert s["fuel_burnt_kg"] == pytest.approx(
        s["clairvoyant_fuel_kg"] * (1 + s["regret_pct"] / 100), rel=1e-12)
    lo = s["energy_bounds_j"][0]
    assert abs(s["final_battery_energy_j"] - lo) <= 1e6 and s["min_energy_margin_mj"] >= -1e-6


def test_report_marks_the_revisions_and_draws_the_flown_profile(
        amended_run: tuple[Path, dict[str, Any]], tmp_path: Path) -> None:
    import numpy as np
    from rosbags.highlevel import AnyReader

    from hybrid_em.studies.report import make_report

    run, s = amended_run
    report = make_report([run], tmp_path / "report")
    (data,) = report.runs
    assert [(m.revision, m.step, m.time_s) for m in data.revisions] == [(1, 4, 1200.0)]
    assert data.revisions[0].label == "rev 1: hold 600 s at 1200 s"
    assert data.scenario.flight_plan.revision == 1 and data.time_s[-1] == 4200.0
    with AnyReader([run / "bag"]) as reader:
        states: dict[int, Any] = {}
        conns = [c for c in reader.connections if c.topic == "/aircraft/state"]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            states.setdefault(int(msg.step), msg)
    for name in ("power_split.png", "energy_fuel.png", "margins.png", "solver.png"):
        fig = report.figures[name]
        marks = [ln for ax in fig.axes for ln in ax.lines if ln.get_gid() == "revision:1"]
        assert marks, name
        x = 4.0 if name == "solver.png" else 1200.0
        assert all(np.allclose(ln.get_xdata(), x) for ln in marks), name
        labels = [t.get_text() for ax in fig.axes for t in ax.texts
                  if t.get_gid() == "revision_label:1"]
        assert labels == ["rev 1: hold 600 s at 1200 s"], name
    fig = report.figures["power_split.png"]
    lines = {ln.get_gid(): ln for ax in fig.axes for ln in ax.lines}
    altitude, airspeed = lines["profile:altitude"], lines["profile:airspeed"]
    assert np.array_equal(altitude.get_xdata(), [float(states[k].time) for k in sorted(states)])
    assert np.allclose(altitude.get_ydata(), [states[k].altitude / 1e3 for k in sorted(states)])
    assert np.allclose(airspeed.get_ydata(), [states[k].airspeed for k in sorted(states)])
    # The hold: level at the cruise altitude and airspeed from 1200 s to 1800 s.
    hold = [k for k in sorted(states) if 1200.0 <= states[k].time <= 1800.0]
    assert len(hold) == 3 and np.ptp([states[k].altitude for k in hold]) < 1e-6
    assert s["fuel_burnt_kg"] == pytest.approx(report.table[0]["fuel_burnt_kg"], rel=1e-12)
    assert any("rev 1: hold 600 s at 1200 s, from step 4" in n for n in data.notes)


def test_flight_amend_refuses_a_free_running_or_faulted_flight(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import_or_skip("rclpy")
    from hybrid_em_flight.flight import main

    path = tmp_path / "amend.yaml"
    path.write_text("- {at_s: 1200, hold_s: 600}\n")
    for extra in (["--free-running", "60"], ["--kill", "energy_manager@3"]):
        assert main(["--amend", str(path), "--runs-dir", str(tmp_path), *extra]) == 2
        assert "--amend: needs a lockstep flight" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("- {at_s: 1200, hold: 600}\n")
    assert main(["--amend", str(bad), "--runs-dir", str(tmp_path)]) == 2
    assert "bad.yaml[0]: must hold exactly one of" in capsys.readouterr().err
    assert {p.name for p in tmp_path.iterdir()} == {"amend.yaml", "bad.yaml"}  # no run made
