"""The flight plan node as the one source of the mission.

The plant and the energy manager (``mission_source: profile``) rebuild their mission from the
served GuidanceProfile: the plan's definition travels in the message and comes back identical
(same fingerprint); a flight follows the flight-plan node's waypoints file alone; a setpoint
planned on another revision of the plan is refused by the plant; configure without a served
profile fails, bounded, naming what is missing.
"""

from __future__ import annotations

import dataclasses

import pytest
import yaml
from ros_helpers import import_or_skip, spin_until

from hybrid_em.amendments import Hold, apply
from hybrid_em.mission import Mission
from hybrid_em.params import FlightPlan, load_scenario
from hybrid_em.plant import PredictionModelPlant
from hybrid_em.plant.consistency import scenario_fingerprint
from hybrid_em.plant.stepping import PlantStepper, SetpointOrigin, SteppingSettings
from hybrid_em.setpoint import Setpoint

DELTA = 300.0  # 12 steps: a short flight


def _plan_file(tmp_path, plan: FlightPlan) -> str:  # noqa: ANN001
    path = tmp_path / "waypoints.yaml"
    path.write_text(yaml.safe_dump({"flight_plan": {
        "plan_id": plan.plan_id, "duration_s": plan.duration_s,
        "speed_waypoints": [list(p) for p in plan.speed_waypoints],
        "altitude_waypoints": [list(p) for p in plan.altitude_waypoints]}}))
    return str(path)


def _lower_cruise() -> FlightPlan:
    """The reference plan at 11 km instead of 12.75 km, under its own id."""
    ref = FlightPlan()
    return dataclasses.replace(ref, plan_id="lower-cruise", altitude_waypoints=tuple(
        (t, 11000.0 if h > 0 else h) for t, h in ref.altitude_waypoints))


def test_older_revision_setpoint_is_refused_by_the_stepper() -> None:
    scenario = load_scenario("paper", sample_interval_s=DELTA)
    amended = scenario.replace(flight_plan=apply(scenario.flight_plan, Hold(1200.0, 600.0), 0.0))
    mission = Mission(amended)
    stepper = PlantStepper(PredictionModelPlant(mission), SteppingSettings(start_delay_s=0.0),
                           0.0, flight_id=7)
    stepper.tick(0.0)
    setpoint = Setpoint(step=0, architecture="parallel", battery_power_mw=0.0,
                        battery_output_power_mw=0.0, gas_turbine_power_mw=0.0,
                        motor_power_mw=0.0, generator_power_mw=0.0, fuel_rate_kg_s=0.0,
                        drive_power_mw=0.0)
    origin = SetpointOrigin(DELTA, scenario_fingerprint(amended), 7, amended.flight_plan.plan_id,
                            0)
    stepper.receive(0, setpoint, 0.0, None, origin)
    assert stepper.stats.mismatched == 1 and stepper.stats.setpoints_applied == 0




def test_profile_message_rebuilds_the_identical_plan() -> None:
    import_or_skip("hybrid_em_msgs.msg")
    from hybrid_em_msgs.msg import GuidanceProfile, PlanChange
    from hybrid_em_ros import conversions

    scenario = load_scenario("paper", sample_interval_s=60.0)
    plan = apply(scenario.flight_plan, Hold(1800.0, 600.0), 0.0)
    msg = conversions.fill_plan(GuidanceProfile(), plan, PlanChange)
    back = conversions.plan_from_msg(msg)
    assert back == plan and back.revision == 1
    assert scenario_fingerprint(scenario.replace(flight_plan=back)) == \
        scenario_fingerprint(scenario.replace(flight_plan=plan)) != scenario_fingerprint(scenario)
    msg.revision = 2
    with pytest.raises(conversions.MessageError, match="revision=2"):
        conversions.plan_from_msg(msg)
    with pytest.raises(conversions.MessageError, match="plan_id"):
        conversions.plan_from_msg(GuidanceProfile())


def test_configure_without_a_served_profile_fails_naming_it(ros_context) -> None:  # noqa: ANN001
    import_or_skip("rclpy")
    from hybrid_em_node.energy_manager import EnergyManagerNode
    from rclpy.lifecycle import TransitionCallbackReturn
    from rclpy.parameter import Parameter

    node = EnergyManagerNode(context=ros_context, parameter_overrides=[
        Parameter("mission_source", value="profile"), Parameter("profile_timeout", value=0.3)])
    try:
        assert node.trigger_configure() != TransitionCallbackReturn.SUCCESS
        assert "profile_timeout=0.3" in node.configure_error
        assert "/flight_plan/profile" in node.configure_error
        assert node.session is None
    finally:
        node.destroy_node()


def test_plant_and_energy_manager_follow_the_flight_plan_nodes_file(
        ros_context, ros_executor, tmp_path) -> None:  # noqa: ANN001
    import_or_skip("rclpy")
    plant_node = import_or_skip("plant_sim.node")
    from hybrid_em_node.energy_manager import EnergyManagerNode
    from hybrid_em_node.flight_plan import FlightPlanNode
    from rclpy.parameter import Parameter

    from hybrid_em.studies.closed_loop import fly

    plan = _lower_cruise()
    served = [Parameter("mission_source", value="profile"),
              Parameter("sample_interval", value=DELTA)]
    flight_plan = FlightPlanNode(context=ros_context, parameter_overrides=[
        Parameter("flight_plan_file", value=_plan_file(tmp_path, plan)),
        Parameter("sample_interval", value=DELTA)])
    plant = plant_node.PlantSimNode(context=ros_context, parameter_overrides=served + [
        Parameter("start_delay", value=0.2), Parameter("republish_period", value=0.2),
        Parameter("setpoint_timeout", value=30.0)])
    manager = EnergyManagerNode(context=ros_context, parameter_overrides=served + [
        Parameter("autostart", value=True)])
    for node in (flight_plan, plant, manager):
        ros_executor.add_node(node)
    try:
        assert spin_until(ros_executor, lambda: plant.phase is plant_node.Phase.DONE, 120.0), \
            f"flight stuck ({plant.phase})"
        assert plant.mission.scenario.flight_plan == plan
        assert manager.session is not None
        assert manager.session.mpc.mission.scenario.flight_plan == plan
        assert manager.session.identity.fingerprint == plant.fingerprint
        states = plant.states
        assert max(s.altitude_m for s in states) == pytest.approx(11000.0, abs=1.0)
        summary = plant.summary()
        assert summary["rejected"] == summary["mismatched"] == summary["timeouts"] == 0
        assert manager.rejections == 0
        scenario = load_scenario("paper", sample_interval_s=DELTA)
        offline = fly(scenario.replace(flight_plan=plan), "admm")
        reference = fly(scenario, "admm")
        assert summary["fuel_burnt_kg"] == pytest.approx(offline.fuel_kg, rel=1e-3)
        assert abs(offline.fuel_kg - reference.fuel_kg) > 1.0  # kg: another flight
    finally:
        for node in (flight_plan, plant, manager):
            node.destroy_node()


def _amend(executor, node, client, **fields):  # noqa: ANN001, ANN003, ANN202
    from hybrid_em_msgs.srv import AmendFlightPlan

    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(AmendFlightPlan.Request(**fields))
    assert spin_until(executor, future.done, 30.0), "no answer from the amend service"
    return future.result()


def test_an_amendment_in_flight_is_flown_and_a_refused_one_changes_nothing(
        ros_context, ros_executor) -> None:  # noqa: ANN001
    """The plant is held at step 3 (its recorder gate, the test acting as the recorder) while
    the amendments go in: a refused one (in the past; unflyable) changes nothing, an accepted
    hold is flown from step 4 by the plant and planned on by the energy manager, and the
    flight equals the offline closed loop with the same amendment."""
    rclpy = import_or_skip("rclpy")
    plant_node = import_or_skip("plant_sim.node")
    from hybrid_em_node.energy_manager import EnergyManagerNode
    from hybrid_em_node.flight_plan import FlightPlanNode
    from rclpy.parameter import Parameter
    from std_msgs.msg import UInt64

    from hybrid_em.flight_identity import progress_value
    from hybrid_em.studies.closed_loop import fly
    from hybrid_em_msgs.msg import GuidanceProfile
    from hybrid_em_msgs.srv import AmendFlightPlan
    from hybrid_em_ros import interfaces

    served = [Parameter("mission_source", value="profile"),
              Parameter("sample_interval", value=DELTA)]
    flight_plan = FlightPlanNode(context=ros_context, parameter_overrides=[
        Parameter("sample_interval", value=DELTA)])
    plant = plant_node.PlantSimNode(context=ros_context, parameter_overrides=served + [
        Parameter("start_delay", value=0.2), Parameter("republish_period", value=0.2),
        Parameter("setpoint_timeout", value=60.0), Parameter("recorder_lead", value=1)])
    manager = EnergyManagerNode(context=ros_context, parameter_overrides=served + [
        Parameter("autostart", value=True)])
    tester = rclpy.create_node("amend_tester", context=ros_context)
    progress = tester.create_publisher(UInt64, interfaces.RECORDER_PROGRESS_TOPIC,
                                       interfaces.qos("latched"))
    profiles: list[GuidanceProfile] = []
    tester.create_subscription(GuidanceProfile, interfaces.PROFILE_TOPIC, profiles.append,
                               interfaces.qos("latched"))
    client = tester.create_client(AmendFlightPlan, interfaces.AMEND_SERVICE)
    nodes = (flight_plan, plant, manager, tester)
    for node in nodes:
        ros_executor.add_node(node)
    try:
        progress.publish(UInt64(data=progress_value(plant.flight_id, 2)))
        assert spin_until(ros_executor, lambda: flight_plan._state is not None
                          and flight_plan._state.step == 3 and len(profiles) == 1, 60.0)
        plan0 = flight_plan.plan

        past = _amend(ros_executor, tester, client, kind=AmendFlightPlan.Request.HOLD,
                      at_time=600.0, value=600.0)
        assert not past.accepted and past.refusal == AmendFlightPlan.Response.REFUSAL_PAST
        assert "at_s=600" in past.reason and past.revision == 0
        long_cut = _amend(ros_executor, tester, client, kind=AmendFlightPlan.Request.CUT,
                          at_time=1500.0, value=3000.0)
        assert not long_cut.accepted and long_cut.reason and long_cut.revision == 0
        bad_kind = _amend(ros_executor, tester, client, kind=9, at_time=1500.0, value=10.0)
        assert not bad_kind.accepted and "kind=9" in bad_kind.reason
        assert bad_kind.refusal == AmendFlightPlan.Response.REFUSAL_MALFORMED
        assert flight_plan.plan is plan0 and len(profiles) == 1

        hold = _amend(ros_executor, tester, client, kind=AmendFlightPlan.Request.HOLD,
                      at_time=1200.0, value=600.0)
        assert hold.accepted, hold.reason
        assert (hold.revision, hold.duration, hold.effective_step) == (1, 4200.0, 4)
        assert spin_until(ros_executor, lambda: len(profiles) == 2
                          and plant.stepper.pending_plan().revision == 1
                          and manager.session.identity.plan_revision == 1, 30.0)
        assert manager.session.mpc.mission.n_steps == 14

        progress.publish(UInt64(data=progress_value(plant.flight_id, 1000)))
        assert spin_until(ros_executor, lambda: plant.phase is plant_node.Phase.DONE, 120.0), \
            f"flight stuck at step {plant.state.step} ({plant.phase})"
        summary = plant.summary()
        assert summary["steps"] == 14 and plant.states[-1].time_s == 4200.0
        assert summary["rejected"] == summary["mismatched"] == summary["timeouts"] == 0
        assert manager.rejections == 0
        scenario = load_scenario("paper", sample_interval_s=DELTA)
        offline = fly(scenario, "admm", amendments=[Hold(1200.0, 600.0)])
        assert [r.accepted for r in offline.revisions] == [True]
        assert offline.revisions[0].step == 4
        assert summary["fuel_burnt_kg"] == pytest.approx(offline.fuel_kg, rel=1e-4)
        lo, _ = scenario.battery.energy_bounds_mj
        assert plant.states[-1].energy_mj == pytest.approx(lo, abs=1.0)
    finally:
        for node in nodes:
            node.destroy_node()


def test_the_stepper_switches_at_the_next_step_boundary() -> None:
    """An amended mission given while a step waits for its setpoint is flown from the next
    step: the waiting step keeps the old revision (its setpoint is accepted), the next state
    and the flight's length are the new revision's."""
    scenario = load_scenario("paper", sample_interval_s=DELTA)
    old = Mission(scenario)
    new = Mission(scenario.replace(flight_plan=apply(scenario.flight_plan,
                                                     Hold(1200.0, 600.0), 900.0)))
    stepper = PlantStepper(PredictionModelPlant(old), SteppingSettings(start_delay_s=0.0),
                           0.0, flight_id=5)
    stepper.tick(0.0)
    setpoint = Setpoint(step=0, architecture="parallel", battery_power_mw=0.0,
                        battery_output_power_mw=0.0, gas_turbine_power_mw=0.0,
                        motor_power_mw=0.0, generator_power_mw=0.0, fuel_rate_kg_s=0.0,
                        drive_power_mw=0.0)

    def answer(step: int, mission: Mission) -> None:
        plan = mission.scenario.flight_plan
        stepper.receive(step, dataclasses.replace(setpoint, step=step), 0.0, None,
                        SetpointOrigin(DELTA, scenario_fingerprint(mission.scenario), 5,
                                       plan.plan_id, plan.revision))

    for k in range(3):
        answer(k, old)
    stepper.switch_mission(new)
    assert stepper.identity.plan_revision == 0 and stepper.pending_plan().revision == 1
    answer(3, old)
    assert stepper.state.step == 4 and stepper.identity.plan_revision == 1
    assert stepper.n_steps == new.n_steps == 14
    answer(4, old)  # planned on the old revision: refused
    assert stepper.stats.mismatched == 1 and stepper.stats.setpoints_applied == 4
