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
RECORDER_PROGRESS_TOPIC = "recorder/progress"
"""std_msgs/UInt64, the recorder's progress (hybrid_em.flight_identity.progress_value), latched."""

STATE_DEPTH = 10
#: Depth of the history the flight's publishers keep for late joiners ('history'): every
#: message of a mission (a state, its re-sent copies, a setpoint and two diagnostics per step)
#: at the smallest sample interval flown, so that a restarted recorder receives the flight so far.
HISTORY_DEPTH = 5000


def qos(kind: str) -> Any:
    """QoS profile by kind: 'stream' (reliable, volatile, keep-last 10) for the subscriptions
    of state, setpoints and diagnostics that act on them (a restarted consumer must not act on
    old messages); 'history' (reliable, transient-local, keep-last HISTORY_DEPTH) for their
    publishers and the recorder, which gets the flight so far when it joins late; 'latched'
    (reliable, transient-local, depth 1) for the profile."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    if kind == "stream":
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STATE_DEPTH,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
    if kind == "history":
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=HISTORY_DEPTH,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
    if kind == "latched":
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
    raise ValueError(f"qos kind={kind!r}: must be 'stream', 'history' or 'latched'")
