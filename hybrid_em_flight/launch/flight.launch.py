"""The four hybrid-em nodes with their installed parameter files, for ``ros2 launch``.

    ros2 launch hybrid_em_flight flight.launch.py [architecture:=series] \
        [params_set:=authors-code] [sample_interval:=300.0] [bag_path:=runs/demo/bag] \
        [namespace:=/ac1]

plant_sim (lockstep, on /clock it publishes), flight_plan, the energy manager (a lifecycle node:
configured at launch, activated once inactive, through launch_ros lifecycle events) and the
recorder (a bag, until the final state). The nodes, topics and QoS are the ones ``make flight``
starts; ``make flight`` (hybrid_em_flight's ``flight``) also waits for the graph, fault-injects
and summarises, which a launch file does not.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
from launch.events import matches_action
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import LifecycleNode, Node
from launch_ros.event_handlers import OnStateTransition
from launch_ros.events.lifecycle import ChangeState
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare
from lifecycle_msgs.msg import Transition

ARGUMENTS = {
    "architecture": ("parallel", "'parallel' or 'series'"),
    "params_set": ("paper", "'paper', 'authors-code' or the path of a scenario YAML"),
    "sample_interval": ("60.0", "decision interval delta, the plant's step (s)"),
    "bag_path": ("", "the recorder's bag directory; empty: hybrid_em_<date>_<time>"),
    "namespace": ("", "namespace of all four nodes (their topics are node-relative)"),
}


def _config(package: str, name: str) -> PathJoinSubstitution:
    """share/<package>/config/<name>, the installed parameter file."""
    return PathJoinSubstitution([FindPackageShare(package), "config", name])


def generate_launch_description() -> LaunchDescription:
    arg = {name: LaunchConfiguration(name) for name in ARGUMENTS}
    namespace = arg["namespace"]
    scenario = {"params_set": arg["params_set"], "architecture": arg["architecture"],
                "sample_interval": arg["sample_interval"]}
    plant = Node(
        package="plant_sim", executable="plant_sim", name="plant_sim", namespace=namespace,
        output="screen",
        parameters=[_config("plant_sim", "plant_sim.yaml"), scenario,
                    # Lockstep: the first state waits for the energy manager's and the
                    # recorder's subscriptions; a first solve may compile the ADMM kernel.
                    {"lockstep": True, "wait_for_subscribers": 2, "setpoint_timeout": 60.0,
                     "mission_source": "profile"}])
    flight_plan = Node(
        package="hybrid_em_node", executable="flight_plan", name="flight_plan",
        namespace=namespace, output="screen",
        parameters=[_config("hybrid_em_node", "flight_plan.yaml"), scenario,
                    {"use_sim_time": True}])
    energy_manager = LifecycleNode(
        package="hybrid_em_node", executable="energy_manager", name="energy_manager",
        namespace=namespace, output="screen",
        parameters=[_config("hybrid_em_node", "energy_manager.yaml"), scenario,
                    {"autostart": False, "use_sim_time": True, "mission_source": "profile"}])
    recorder = Node(
        package="hybrid_em_node", executable="recorder", name="recorder", namespace=namespace,
        output="screen", parameters=[{"bag_path": ParameterValue(arg["bag_path"], value_type=str),
                                   "stop_on_final": True}])

    def transition(transition_id: int) -> EmitEvent:
        return EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(energy_manager),
                                           transition_id=transition_id))

    activate_when_configured = RegisterEventHandler(OnStateTransition(
        target_lifecycle_node=energy_manager, goal_state="inactive",
        entities=[transition(Transition.TRANSITION_ACTIVATE)]))
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=text)
          for name, (default, text) in ARGUMENTS.items()),
        recorder, flight_plan, energy_manager, plant,
        activate_when_configured,
        transition(Transition.TRANSITION_CONFIGURE),
    ])
