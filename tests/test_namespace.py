"""The nodes' topic and service names are node-relative: started with ``-r __ns:=/ac1`` every
node's publishers, subscriptions and services live under /ac1 (but /clock, /diagnostics and
rclpy's own /rosout, /parameter_events), and a plant and an energy manager in /ac1 fly a few
steps in lockstep, unseen by a listener in the root namespace."""

from __future__ import annotations

from pathlib import Path

from ros_helpers import import_or_skip, spin_until

rclpy = import_or_skip("rclpy")
import_or_skip("hybrid_em_msgs.msg")
plant_node = import_or_skip("plant_sim.node")

from hybrid_em_node.energy_manager import EnergyManagerNode  # noqa: E402
from hybrid_em_node.flight_plan import FlightPlanNode  # noqa: E402
from hybrid_em_node.recorder import RecorderNode  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from hybrid_em import names  # noqa: E402
from hybrid_em_msgs.msg import SolverDiagnostics  # noqa: E402
from hybrid_em_ros import interfaces  # noqa: E402

NAMESPACE = "/ac1"
NS_ARGS = ["--ros-args", "-r", f"__ns:={NAMESPACE}"]
DELTA = 300.0
#: Absolute on purpose: sim time, ROS diagnostics, and what every rclpy node has.
GLOBAL = {names.CLOCK_TOPIC, names.ROS_DIAGNOSTICS_TOPIC, "/rosout", "/parameter_events"}


def _entities(node) -> list[str]:  # noqa: ANN001
    return ([p.topic_name for p in node.publishers]
            + [s.topic_name for s in node.subscriptions]
            + [s.service_name for s in node.services])


def test_every_node_resolves_its_names_in_its_namespace(ros_context, ros_executor,
                                                       tmp_path: Path) -> None:
    common = [Parameter("sample_interval", value=DELTA)]
    plant = plant_node.PlantSimNode(context=ros_context, cli_args=NS_ARGS,
                                    parameter_overrides=common + [
                                        Parameter("lockstep", value=True),
                                        Parameter("max_steps", value=3),
                                        Parameter("start_delay", value=0.2),
                                        Parameter("republish_period", value=0.2),
                                        Parameter("setpoint_timeout", value=60.0)])
    manager = EnergyManagerNode(context=ros_context, cli_args=NS_ARGS, parameter_overrides=common
                                + [Parameter("autostart", value=True)])
    flight_plan = FlightPlanNode(context=ros_context, cli_args=NS_ARGS,
                                 parameter_overrides=common)
    recorder = RecorderNode(context=ros_context, cli_args=NS_ARGS, parameter_overrides=[
        Parameter("bag_path", value=str(tmp_path / "bag"))])
    nodes = (plant, manager, flight_plan, recorder)
    for node in nodes:
        assert node.get_namespace() == NAMESPACE
        own = _entities(node)
        assert own, node.get_name()
        stray = [n for n in own if n not in GLOBAL and not n.startswith(NAMESPACE + "/")]
        assert not stray, f"{node.get_name()}: outside {NAMESPACE}: {stray}"
    assert names.absolute(names.STATE_TOPIC, NAMESPACE) in _entities(plant)
    assert names.absolute(names.SETPOINT_TOPIC, NAMESPACE) in _entities(manager)
    assert names.absolute(names.GUIDANCE_SERVICE, NAMESPACE) in _entities(flight_plan)
    assert names.absolute(names.PROFILE_TOPIC, NAMESPACE) in _entities(recorder)

    inside, outside = (rclpy.create_node("listener", context=ros_context, cli_args=args)
                       for args in (NS_ARGS, None))
    heard: dict[str, list[SolverDiagnostics]] = {"inside": [], "outside": []}
    for key, node in (("inside", inside), ("outside", outside)):
        node.create_subscription(SolverDiagnostics, interfaces.DIAGNOSTICS_TOPIC,
                                 heard[key].append, interfaces.qos("stream"))
    for node in (*nodes, inside, outside):
        ros_executor.add_node(node)
    assert spin_until(ros_executor, lambda: plant.phase is plant_node.Phase.DONE, 120.0), \
        f"flight stuck at step {plant.state.step} ({plant.phase})"
    assert spin_until(ros_executor, lambda: len(heard["inside"]) >= 3, 10.0)
    assert plant.summary()["setpoints_applied"] == 3 == manager.solves
    assert heard["outside"] == []
