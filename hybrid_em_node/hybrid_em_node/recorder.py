"""Node ``recorder``: a rosbag2 bag of every hybrid-em topic, written with the ``rosbags`` library.

There is no rosbag2 in the PyPI ROS environment, so this node records the way ``ros2 bag record``
does: it subscribes with ``raw=True`` and writes the serialized CDR bytes unchanged, into a
rosbag2 bag (metadata version 9, MCAP storage) that rosbag2 Jazzy, rosbags and the ``mcap``
tools read. The custom interfaces are registered from the installed
``share/hybrid_em_msgs/msg/*.msg`` into rosbags' Jazzy typestore, so each connection carries the
message definition, the RIHS01 type hash and the publishers' offered QoS profiles.

Crash-safe (:mod:`hybrid_em_ros.recording`): the bag is flushed (MCAP chunk closed and written,
``metadata.yaml`` brought up to date) after every AircraftState — a step of a lockstep flight —
and every ``flush_interval`` seconds, so a crash loses at most the messages since; ``ros2 run
hybrid_em_flight bag_repair BAG`` then makes the footer-less bag readable. ``metadata.yaml``
exists from the start. SIGINT and SIGTERM close the bag cleanly. With ``stop_on_final`` the node
closes the bag and exits once it recorded an AircraftState with ``final=True`` of the flight it
follows (:class:`hybrid_em.flight_identity.FlightFollower`: its flight_id and fingerprint, finite
values) and the messages of the last step that may arrive after it (the energy manager's
setpoint and diagnostics, the plant's clock, the flight plan's profile), or ``stop_delay``
seconds after the final state when one of them does not come; a foreign final state is
recorded and logged, never acted on.
After each state of that flight it publishes its progress (flight_id and step, std_msgs/UInt64
on :data:`interfaces.RECORDER_PROGRESS_TOPIC`), which a lockstep plant with ``recorder_lead``
waits for. The flight's topics are subscribed transient-local: a restarted
recorder receives the flight so far from the publishers' history.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from hybrid_em_ros.parameters import ParamSpec
from hybrid_em_ros.recording import flush, write_metadata
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import UInt64

from hybrid_em import names
from hybrid_em.flight_identity import FlightFollower, progress_value, state_identity
from hybrid_em.throttle import Throttle
from hybrid_em_msgs.msg import (
    AircraftState,
    GuidanceProfile,
    PowerSplitSetpoint,
    SolverDiagnostics,
)
from hybrid_em_ros import interfaces, parameters

#: One warning about foreign states per this many wall seconds.
WARN_THROTTLE_S = 2.0
#: Period of the check for matched publishers (wall s).
MATCH_CHECK_S = 0.05
#: History depth of the recorder's reliable subscriptions: a deep reader history, so that a
#: burst of messages is not overwritten while this (Python) process is slow to take them; depth
#: does not affect QoS compatibility with the publishers (keep-last 10).
RECORD_DEPTH = 1000


def recorded_topics() -> list[tuple[str, Any, str, QoSProfile]]:
    """What is recorded: (topic, message class, ROS type name, subscription QoS)."""
    # The flight's own topics with their history: a restarted recorder gets the flight so far.
    stream = interfaces.qos("history")
    latched = interfaces.qos("latched")
    latched.depth = RECORD_DEPTH  # every revision of the profile, however close together
    clock = interfaces.qos("clock")
    clock.depth = RECORD_DEPTH
    return [
        (names.STATE_TOPIC, AircraftState, names.STATE_TYPE, stream),
        (names.TRUE_STATE_TOPIC, AircraftState, names.STATE_TYPE, stream),
        (names.SETPOINT_TOPIC, PowerSplitSetpoint, names.SETPOINT_TYPE, stream),
        (names.DIAGNOSTICS_TOPIC, SolverDiagnostics, names.DIAGNOSTICS_TYPE, stream),
        (names.PROFILE_TOPIC, GuidanceProfile, names.PROFILE_TYPE, latched),
        (names.ROS_DIAGNOSTICS_TOPIC, DiagnosticArray, names.ROS_DIAGNOSTICS_TYPE, stream),
        (names.CLOCK_TOPIC, ClockMsg, names.CLOCK_TYPE, clock),
    ]


PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("bag_path", "",
              "Directory of the bag to create (must not exist); empty: "
              "hybrid_em_<date>_<time> in the working directory",
              read_only=True),
    ParamSpec("stop_on_final", False,
              "Close the bag and exit once the final AircraftState is recorded (1)",
              read_only=True),
    ParamSpec("stop_delay", 0.5,
              "Longest wall time to keep recording after the final state, for the last "
              "step's late messages (s)",
              read_only=True, low=0.0, high=60.0),
    ParamSpec("flush_interval", 0.25,
              "Wall time between flushes of the bag to disk, besides the flush after every "
              "AircraftState; a crash loses at most this (s)",
              read_only=True, low=0.05, high=3600.0),
)


@dataclass(frozen=True)
class RecorderConfig:
    """Snapshot of the recorder's parameters."""

    bag_path: Path
    """The bag directory."""
    stop_on_final: bool
    """Exit after the final state."""
    stop_delay_s: float
    """Grace period after the final state (wall, s)."""
    flush_interval_s: float
    """Flush period (wall, s)."""

    @classmethod
    def from_values(cls, v: dict[str, Any]) -> RecorderConfig:
        path = str(v["bag_path"]) or datetime.now().strftime("hybrid_em_%Y%m%d_%H%M%S")
        return cls(Path(path), bool(v["stop_on_final"]), float(v["stop_delay"]),
                   float(v["flush_interval"]))


def flight_typestore(msg_dirs: list[Path] | None = None) -> Any:
    """A rosbags typestore of what a flight records: the hybrid_em_msgs types (their .msg files
    in ``msg_dirs``, by default the installed ``share/hybrid_em_msgs/msg``) and the types they
    and the other recorded topics use, read from the installed .msg files of their packages
    (std_msgs/Header, builtin_interfaces, diagnostic_msgs, rosgraph_msgs/Clock). About ten
    definitions, instead of rosbags' whole Jazzy store, whose import costs ~0.3 s of a
    recorder's start-up and of reading a bag; the same definitions and hashes (tested)."""
    from ament_index_python.packages import get_package_share_directory
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if msg_dirs is None:
        msg_dirs = [Path(get_package_share_directory("hybrid_em_msgs")) / "msg"]
    types: dict[str, Any] = {}
    for d in msg_dirs:
        for path in sorted(d.glob("*.msg")):
            types.update(get_types_from_msg(path.read_text(encoding="utf-8"),
                                            f"{d.parent.name}/msg/{path.stem}"))
    wanted = [type_name for _, _, type_name, _ in recorded_topics()]
    wanted += [ref for fields in list(types.values()) for ref in _references(fields)]
    while wanted:
        name = wanted.pop()
        if name in types:
            continue
        package, _, stem = name.split("/")
        path = Path(get_package_share_directory(package)) / "msg" / f"{stem}.msg"
        found = get_types_from_msg(path.read_text(encoding="utf-8"), name)
        types.update(found)
        wanted += [ref for fields in found.values() for ref in _references(fields)]
    store = get_typestore(Stores.EMPTY)
    store.register(types)
    return store


def _references(node: Any) -> list[str]:
    """The message types a parsed definition (rosbags' nested tuples) refers to by name."""
    from rosbags.typesys.base import Nodetype

    if isinstance(node, tuple) and len(node) == 2 and node[0] == Nodetype.NAME \
            and isinstance(node[1], str):
        return [node[1]]
    if isinstance(node, (tuple, list)):
        return [ref for item in node for ref in _references(item)]
    return []


def rosbags_qos(profile: Any) -> Any:
    """An rclpy QoSProfile as rosbags' Qos (the enums share the rmw values)."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    def t(duration: Any) -> QosTime:
        ns = int(duration.nanoseconds)
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    return Qos(QosHistory(int(profile.history)), int(profile.depth),
               QosReliability(int(profile.reliability)), QosDurability(int(profile.durability)),
               t(profile.deadline), t(profile.lifespan), QosLiveliness(int(profile.liveliness)),
               t(profile.liveliness_lease_duration),
               bool(profile.avoid_ros_namespace_conventions))


class RecorderNode(Node):
    """Subscribes to the hybrid-em topics (raw CDR) and writes them to a rosbag2 bag."""

    def __init__(self, **kwargs: Any) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        super().__init__("recorder", **kwargs)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        parameters.declare(self, PARAMETERS)
        self.config = RecorderConfig.from_values(parameters.values(self, PARAMETERS))
        self.typestore = flight_typestore()
        if self.config.bag_path.exists():
            raise ValueError(f"bag_path={str(self.config.bag_path)!r}: exists already")
        try:
            self.config.bag_path.parent.mkdir(parents=True, exist_ok=True)
            self.writer = Writer(self.config.bag_path, version=9,
                                 storage_plugin=StoragePlugin.MCAP)
            self.writer.open()
            write_metadata(self.writer)
        except OSError as exc:
            raise ValueError(f"bag_path={str(self.config.bag_path)!r}: cannot be created "
                             f"({exc.strerror or exc})") from None
        self.counts: dict[str, int] = {}
        self._metadata_total = 0
        """Messages counted in metadata.yaml as last written."""
        self.final_recorded_at: float | None = None
        self.final_step = 0
        self.follower = FlightFollower()
        """The flight whose final state stops the recording (a foreign one does not)."""
        self._throttle = Throttle(WARN_THROTTLE_S)
        self.closed = False
        self._connections: dict[str, Any] = {}
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._recorded_subs: list[Any] = []
        for topic, cls, type_name, qos in recorded_topics():
            sub = self.create_subscription(
                cls, topic, lambda data, t=topic, n=type_name, q=qos: self._on_message(
                    t, n, q, data), qos, raw=True)
            self.counts[sub.topic_name] = 0
            self._recorded_subs.append(sub)
        self.matched: dict[str, int] = {sub.topic_name: 0 for sub in self._recorded_subs}
        # How far this flight is recorded: a lockstep plant that requires the recorder waits
        # for it (recorder_lead); latched, so that the plant gets the latest when it matches.
        self._progress_pub = self.create_publisher(UInt64, interfaces.RECORDER_PROGRESS_TOPIC,
                                                   interfaces.qos("latched"))
        self._flush_timer = self.create_timer(self.config.flush_interval_s, self._flush,
                                              clock=self._wall)
        self._match_timer = self.create_timer(MATCH_CHECK_S, self._check_matches,
                                              clock=self._wall)
        self._announced = False
        """Whether the start of the recording was logged (at the first spin: a start-up that
        node_main refuses logs one line, its refusal)."""

    @property
    def done(self) -> bool:
        """True once the final state was recorded (stop_on_final) and either every per-step
        topic holds its message of the last step or stop_delay has passed (a message lost)."""
        return (self.config.stop_on_final and self.final_recorded_at is not None
                and (self._last_step_recorded()
                     or time.monotonic() - self.final_recorded_at >= self.config.stop_delay_s))

    def _last_step_recorded(self) -> bool:
        """Whether the messages that may still follow the final state are in: the energy
        manager's setpoint and both diagnostics of every step before it, the plant's clock and
        true state of every step to it (those the plant publishes at all), and the flight
        plan's profile when a flight plan publishes one (latched: a subscription that matched
        it late, on a loaded machine, has it still to come)."""
        final = self.final_step

        def count(topic: str) -> int:
            return self.counts.get(self.resolve_topic_name(topic), 0)

        profile = self.resolve_topic_name(names.PROFILE_TOPIC)
        return (all(count(t) >= final for t in (names.SETPOINT_TOPIC, names.DIAGNOSTICS_TOPIC,
                                                 names.ROS_DIAGNOSTICS_TOPIC))
                and all(count(t) == 0 or count(t) >= final + 1
                        for t in (names.CLOCK_TOPIC, names.TRUE_STATE_TOPIC))
                and (count(profile) > 0 or self.count_publishers(profile) == 0))

    def _on_set_parameters(self, params: list[Any]) -> SetParametersResult:
        why = parameters.check(PARAMETERS, params)
        return SetParametersResult(successful=why is None, reason=why or "")

    def _on_message(self, topic: str, type_name: str, qos: QoSProfile, data: bytes) -> None:
        if self.closed:
            return
        name = self.resolve_topic_name(topic)
        conn = self._connections.get(name)
        if conn is None:
            conn = self._add_connection(name, type_name, qos)
        self.writer.write(conn, time.time_ns(), data)
        self.counts[name] = self.counts.get(name, 0) + 1
        if topic == names.STATE_TOPIC:  # a step (the true state is only recorded)
            self._flush(metadata=False)  # a step: a crash loses at most the current one
            msg = deserialize_message(data, AircraftState)
            if not self.follower.follows(state_identity(msg)):
                self._warn_foreign(msg)
                return
            self._progress_pub.publish(UInt64(data=progress_value(int(msg.flight_id),
                                                                  int(msg.step))))
            if self.final_recorded_at is None and msg.final:
                self.final_step = int(msg.step)
                self.final_recorded_at = time.monotonic()
                self.get_logger().info(f"final state recorded (flight_id {msg.flight_id})")

    def _warn_foreign(self, msg: AircraftState) -> None:
        """A foreign state is recorded (the bag keeps what was sent) but never acted on."""
        suffix = self._throttle.allow("foreign", time.monotonic())
        if suffix is not None:
            self.get_logger().warning(
                f"state for step {msg.step}{' (final)' if msg.final else ''} not this "
                f"flight's: {self.follower.last_refusal}; recorded, not acted on{suffix}")

    def _add_connection(self, name: str, type_name: str, qos: QoSProfile) -> Any:
        """The bag connection of a topic, made on its first message with the offered QoS."""
        offered = [rosbags_qos(info.qos_profile)
                   for info in self.get_publishers_info_by_topic(name)] or [rosbags_qos(qos)]
        msgdef, _ = self.typestore.generate_msgdef(type_name, ros_version=2)
        conn = self.writer.add_connection(name, type_name, msgdef=msgdef,
                                          rihs01=self.typestore.hash_rihs01(type_name),
                                          offered_qos_profiles=offered)
        self._connections[name] = conn
        write_metadata(self.writer)
        return conn

    def _check_matches(self) -> None:
        """Log each change in the number of publishers matched per topic ("matched <topic>: N
        publisher(s)"): a starter can wait for these lines before letting the plant fly."""
        if not self._announced:
            self._announced = True
            self.get_logger().info(f"recording {len(self.counts)} topics to "
                                   f"{self.config.bag_path}")
        for sub in self._recorded_subs:
            n = sub.get_publisher_count()
            if n != self.matched[sub.topic_name]:
                self.matched[sub.topic_name] = n
                self.get_logger().info(f"matched {sub.topic_name}: {n} publisher(s)")

    def _flush(self, metadata: bool = True) -> None:
        """The bag to disk; metadata.yaml too when something was recorded since it was last
        written, except on the per-state flushes (the periodic one refreshes it)."""
        if self.closed:
            return
        total = sum(self.counts.values())
        fresh = metadata and total != self._metadata_total
        flush(self.writer, fresh)
        if fresh:
            self._metadata_total = total

    def close(self) -> None:
        """Close the bag (writes metadata.yaml); idempotent."""
        if self.closed:
            return
        self.closed = True
        self.writer.close()
        counts = ", ".join(f"{k} {v}" for k, v in self.counts.items())
        self.get_logger().info(f"bag {self.config.bag_path} closed: {counts}")

    def abandon(self) -> None:
        """Close and remove the bag this node made, nothing recorded in it: the start-up was
        refused (hybrid_em_ros.node_main), and the corrected rerun must not find its folder."""
        import shutil

        self.closed = True
        self.writer.close()
        shutil.rmtree(self.config.bag_path, ignore_errors=True)

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Entry point ``recorder``: record until SIGINT/SIGTERM (or the final state), then close."""
    from hybrid_em_ros.node_main import run_node

    return run_node(RecorderNode, args, spin_timeout_s=0.05)


if __name__ == "__main__":
    sys.exit(main())
