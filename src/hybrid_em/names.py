"""The names of the hybrid-em ROS graph, defined once: nodes, topics, services, message types.

ROS-free, so that the nodes, the launcher and the report (which finds a bag's topics by type)
share them. Topic and service names are node-relative, as ROS users expect: a node started with
``--ros-args -r __ns:=/ac1`` publishes ``/ac1/aircraft/state``. :func:`absolute` gives the name
in a namespace (the root one by default), which is what the graph and a bag show.
"""

from __future__ import annotations

PLANT_NODE = "plant_sim"
FLIGHT_PLAN_NODE = "flight_plan"
ENERGY_MANAGER_NODE = "energy_manager"
RECORDER_NODE = "recorder"

STATE_TOPIC = "aircraft/state"
"""hybrid_em_msgs/AircraftState, published by plant_sim at the start of every step."""
TRUE_STATE_TOPIC = "plant_sim/true_state"
"""hybrid_em_msgs/AircraftState, the simulated aircraft's true state (no sensor noise), published
by plant_sim beside each measured state when its sensors are noisy: ground truth for the record,
never for the controller."""
SETPOINT_TOPIC = "energy_manager/setpoint"
"""hybrid_em_msgs/PowerSplitSetpoint, one per state, answering its step."""
DIAGNOSTICS_TOPIC = "energy_manager/diagnostics"
"""hybrid_em_msgs/SolverDiagnostics, one per solve (and per rejected input)."""
PROFILE_TOPIC = "flight_plan/profile"
"""hybrid_em_msgs/GuidanceProfile, the whole sampled profile, transient-local."""
GUIDANCE_SERVICE = "flight_plan/get_guidance"
"""hybrid_em_msgs/srv/GetGuidance."""
AMEND_SERVICE = "flight_plan/amend"
"""hybrid_em_msgs/srv/AmendFlightPlan: an amendment in flight, answered with the new revision."""
RECORDER_PROGRESS_TOPIC = "recorder/progress"
"""std_msgs/UInt64, the recorder's progress (hybrid_em.flight_identity.progress_value), latched."""
ROS_DIAGNOSTICS_TOPIC = "/diagnostics"
"""diagnostic_msgs/DiagnosticArray, one per SolverDiagnostics: absolute, the standard topic of
ROS diagnostics (what diagnostic_aggregator and rqt read)."""
CLOCK_TOPIC = "/clock"
"""rosgraph_msgs/Clock from plant_sim: absolute, the topic rclpy's sim time reads."""

STATE_TYPE = "hybrid_em_msgs/msg/AircraftState"
SETPOINT_TYPE = "hybrid_em_msgs/msg/PowerSplitSetpoint"
DIAGNOSTICS_TYPE = "hybrid_em_msgs/msg/SolverDiagnostics"
PROFILE_TYPE = "hybrid_em_msgs/msg/GuidanceProfile"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"
ROS_DIAGNOSTICS_TYPE = "diagnostic_msgs/msg/DiagnosticArray"

TOPIC_TYPES = {STATE_TOPIC: STATE_TYPE, TRUE_STATE_TOPIC: STATE_TYPE,
               SETPOINT_TOPIC: SETPOINT_TYPE, DIAGNOSTICS_TOPIC: DIAGNOSTICS_TYPE,
               PROFILE_TOPIC: PROFILE_TYPE, CLOCK_TOPIC: CLOCK_TYPE,
               ROS_DIAGNOSTICS_TOPIC: ROS_DIAGNOSTICS_TYPE}
"""Message type of each hybrid-em topic."""


def absolute(name: str, namespace: str = "/") -> str:
    """``name`` resolved in ``namespace`` as rcl resolves it (an absolute name stays as it is):
    ``absolute("aircraft/state")`` is ``/aircraft/state``, in ``/ac1`` ``/ac1/aircraft/state``."""
    if name.startswith("/"):
        return name
    if not namespace.startswith("/"):
        raise ValueError(f"namespace={namespace!r}: must be absolute (start with '/')")
    return namespace.rstrip("/") + "/" + name
