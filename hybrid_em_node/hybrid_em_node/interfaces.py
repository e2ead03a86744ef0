"""Topic and service names and QoS profiles shared by every hybrid-em node (defined once).

rclpy is imported lazily by :func:`qos` so that the names can be used without ROS.
"""

from __future__ import annotations

from typing import Any

STATE_TOPIC = "aircraft/state"
"""hybrid_em_msgs/AircraftState, published by plant_sim at the start of every step."""
SETPOINT_TOPIC = "energy_manager/setpoint"
"""hybrid_em_msgs/PowerSplitSetpoint, one per state, answering its step."""
DIAGNOSTICS_TOPIC = "energy_manager/diagnostics"
"""hybrid_em_msgs/SolverDiagnostics, one per solve (and per rejected input)."""
ROS_DIAGNOSTICS_TOPIC = "/diagnostics"
"""diagnostic_msgs/DiagnosticArray, the standard ROS diagnostics: one per SolverDiagnostics."""
PROFILE_TOPIC = "flight_plan/profile"
"""hybrid_em_msgs/GuidanceProfile, the whole sampled profile, transient-local."""
GUIDANCE_SERVICE = "flight_plan/get_guidance"
"""hybrid_em_msgs/srv/GetGuidance."""
CLOCK_TOPIC = "/clock"

STATE_DEPTH = 10


def qos(kind: str) -> Any:
    """QoS profile by kind: 'stream' (reliable, keep-last 10) for state, setpoints and
    diagnostics; 'latched' (reliable, transient-local, depth 1) for the profile."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    if kind == "stream":
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STATE_DEPTH,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
    if kind == "latched":
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
    raise ValueError(f"qos kind={kind!r}: must be 'stream' or 'latched'")
