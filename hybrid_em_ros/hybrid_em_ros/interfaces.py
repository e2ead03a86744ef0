"""The QoS profiles of the hybrid-em topics (defined once) beside their names.

The names are the core's (:mod:`hybrid_em.names`, node-relative but for ``/clock`` and
``/diagnostics``), imported here so that a node reads ``interfaces.STATE_TOPIC`` and
``interfaces.qos("stream")`` from one module. rclpy is imported lazily by :func:`qos`, so that
the names can be used without ROS.
"""

from __future__ import annotations

from typing import Any

from hybrid_em.names import (
    AMEND_SERVICE,
    CLOCK_TOPIC,
    DIAGNOSTICS_TOPIC,
    GUIDANCE_SERVICE,
    PROFILE_TOPIC,
    RECORDER_PROGRESS_TOPIC,
    ROS_DIAGNOSTICS_TOPIC,
    SETPOINT_TOPIC,
    STATE_TOPIC,
)

__all__ = ["AMEND_SERVICE", "CLOCK_TOPIC", "DIAGNOSTICS_TOPIC", "GUIDANCE_SERVICE",
           "HISTORY_DEPTH", "PROFILE_TOPIC", "RECORDER_PROGRESS_TOPIC", "REVISION_DEPTH",
           "ROS_DIAGNOSTICS_TOPIC", "SETPOINT_TOPIC", "STATE_DEPTH", "STATE_TOPIC", "qos"]

STATE_DEPTH = 10
#: Depth of the history the flight's publishers keep for late joiners ('history'): every
#: message of a mission (a state, its re-sent copies, a setpoint and two diagnostics per step)
#: at the smallest sample interval flown, so that a restarted recorder receives the flight so far.
HISTORY_DEPTH = 5000
#: Depth of the flight plan's profile history ('revisions'): every revision of a flight's plan,
#: so that a subscription matched after an amendment (the recorder's, on a loaded machine) still
#: receives the first one; the plant and the energy manager keep the latest (depth 1).
REVISION_DEPTH = 64


def qos(kind: str) -> Any:
    """QoS profile by kind: 'stream' (reliable, volatile, keep-last 10) for the subscriptions
    of state, setpoints and diagnostics that act on them (a restarted consumer must not act on
    old messages); 'history' (reliable, transient-local, keep-last HISTORY_DEPTH) for their
    publishers and the recorder, which gets the flight so far when it joins late; 'latched'
    (reliable, transient-local, depth 1) for the profile's subscriptions that act on the
    latest; 'revisions' (reliable, transient-local, keep-last REVISION_DEPTH) for the profile's
    publisher, whose late subscribers get every revision in order; 'clock' (reliable, keep-last
    1) for /clock."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    depth, durability = {"stream": (STATE_DEPTH, DurabilityPolicy.VOLATILE),
                         "history": (HISTORY_DEPTH, DurabilityPolicy.TRANSIENT_LOCAL),
                         "latched": (1, DurabilityPolicy.TRANSIENT_LOCAL),
                         "revisions": (REVISION_DEPTH, DurabilityPolicy.TRANSIENT_LOCAL),
                         "clock": (1, DurabilityPolicy.VOLATILE)}.get(kind, (0, None))
    if durability is None:
        raise ValueError(f"qos kind={kind!r}: must be 'stream', 'history', 'latched', "
                         "'revisions' or 'clock'")
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)
