"""recorder node: raw CDR of every hybrid-em topic into a rosbag2 (v9, MCAP) bag that rosbags
reads back with the live type hashes and offered QoS; flushed while recording; stops after the
final state when asked."""

from __future__ import annotations

import signal
import subprocess
from pathlib import Path

import pytest
import yaml
from ros_helpers import import_or_skip, spin_until

rclpy = import_or_skip("rclpy")
import_or_skip("hybrid_em_msgs.msg")

from builtin_interfaces.msg import Time  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from hybrid_em_node.recorder import RecorderNode, flight_typestore  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from hybrid_em_msgs.msg import (  # noqa: E402
    AircraftState,
    GuidanceProfile,
    PowerSplitSetpoint,
    SolverDiagnostics,
)
from hybrid_em_ros import interfaces  # noqa: E402


def test_records_all_topics_and_stops_after_final(ros_context, ros_executor, tmp_path) -> None:
    talker = rclpy.create_node("talker", context=ros_context)
    stream = interfaces.qos("history")
    state_pub = talker.create_publisher(AircraftState, interfaces.STATE_TOPIC, stream)
    setpoint_pub = talker.create_publisher(PowerSplitSetpoint, interfaces.SETPOINT_TOPIC, stream)
    profile_pub = talker.create_publisher(GuidanceProfile, interfaces.PROFILE_TOPIC,
                                          interfaces.qos("latched"))
    clock_pub = talker.create_publisher(Clock, interfaces.CLOCK_TOPIC, interfaces.qos("clock"))
    profile_pub.publish(GuidanceProfile(sample_interval=60.0, time=[0.0, 60.0]))  # before

    bag = tmp_path / "bag"
    recorder = RecorderNode(context=ros_context, parameter_overrides=[
        Parameter("bag_path", value=str(bag)), Parameter("stop_on_final", value=True),
        Parameter("stop_delay", value=0.2), Parameter("flush_interval", value=0.1)])
    ros_executor.add_node(talker)
    ros_executor.add_node(recorder)
    assert spin_until(ros_executor, lambda: state_pub.get_subscription_count() > 0
                      and setpoint_pub.get_subscription_count() > 0
                      and clock_pub.get_subscription_count() > 0, 10.0)
    assert spin_until(ros_executor, lambda: recorder.counts["/flight_plan/profile"] == 1, 10.0)

    for k in range(3):
        state_pub.publish(AircraftState(step=k, mass=42000.0 - k, final=k == 2))
        if k < 2:
            setpoint_pub.publish(PowerSplitSetpoint(step=k, battery_power=1e6 * k))
        clock_pub.publish(Clock(clock=Time(sec=60 * k)))
    assert spin_until(ros_executor, lambda: recorder.counts["/aircraft/state"] == 3
                      and recorder.counts["/energy_manager/setpoint"] == 2, 10.0)
    # Flushed while still open (after every state): the MCAP file holds the messages and
    # metadata.yaml counts them before close.
    assert spin_until(ros_executor, lambda: _metadata_counts(bag).get("/aircraft/state") == 3,
                      5.0)
    assert (bag / "bag.mcap").stat().st_size > 1000
    assert spin_until(ros_executor, lambda: recorder.done, 5.0)
    recorder.close()
    recorder.close()  # idempotent

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in meta["topics_with_message_count"]}
    assert counts["/aircraft/state"] == 3 and counts["/energy_manager/setpoint"] == 2
    assert counts["/flight_plan/profile"] == 1 and 1 <= counts["/clock"] <= 3  # best effort
    assert meta["message_count"] == sum(counts.values()) == sum(recorder.counts.values())

    with AnyReader([bag]) as reader:
        by_topic = {c.topic: c for c in reader.connections}
        assert set(by_topic) >= {"/aircraft/state", "/energy_manager/setpoint",
                                 "/flight_plan/profile", "/clock"}
        # The recorded type hash is the one the live publisher announces.
        live = talker.get_publishers_info_by_topic("/aircraft/state")[0].topic_type_hash
        assert by_topic["/aircraft/state"].digest == str(live)
        profile_qos = by_topic["/flight_plan/profile"].ext.offered_qos_profiles[0]
        assert profile_qos.durability.name == "TRANSIENT_LOCAL"
        states = [reader.deserialize(raw, c.msgtype) for c, _, raw in
                  reader.messages(connections=[by_topic["/aircraft/state"]])]
    assert [s.step for s in states] == [0, 1, 2] and states[-1].final
    assert states[1].mass == pytest.approx(41999.0)


def _metadata_counts(bag: Path) -> dict[str, int]:
    """Messages per topic as the bag's metadata.yaml says now (empty if not there yet)."""
    meta = bag / "metadata.yaml"
    if not meta.is_file():
        return {}
    info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
    return {t["topic_metadata"]["name"]: t["message_count"]
            for t in info["topics_with_message_count"]}


def test_refuses_existing_bag_path(ros_context, tmp_path) -> None:
    with pytest.raises(ValueError, match="exists already"):
        RecorderNode(context=ros_context,
                     parameter_overrides=[Parameter("bag_path", value=str(tmp_path))])


@pytest.mark.parametrize("lost", [None, "diagnostics", "profile"])
def test_stops_once_the_last_steps_messages_are_in(ros_context, ros_executor, tmp_path,
                                                   lost) -> None:
    """With a long stop_delay the recorder is done as soon as the final state and the last
    step's setpoint, diagnostics and clock are recorded, in whatever order they come, and the
    profile of a flight plan that publishes one; with one of them lost it keeps recording
    (until stop_delay)."""
    talker = rclpy.create_node("talker", context=ros_context)
    stream = interfaces.qos("history")
    pubs = {
        "state": talker.create_publisher(AircraftState, interfaces.STATE_TOPIC, stream),
        "setpoint": talker.create_publisher(PowerSplitSetpoint, interfaces.SETPOINT_TOPIC,
                                            stream),
        "diagnostics": talker.create_publisher(SolverDiagnostics, interfaces.DIAGNOSTICS_TOPIC,
                                               stream),
        "ros_diagnostics": talker.create_publisher(DiagnosticArray,
                                                   interfaces.ROS_DIAGNOSTICS_TOPIC, stream),
        "clock": talker.create_publisher(Clock, interfaces.CLOCK_TOPIC, interfaces.qos("clock")),
        "profile": talker.create_publisher(GuidanceProfile, interfaces.PROFILE_TOPIC,
                                           interfaces.qos("latched")),
    }
    recorder = RecorderNode(context=ros_context, parameter_overrides=[
        Parameter("bag_path", value=str(tmp_path / "bag")), Parameter("stop_on_final", value=True),
        Parameter("stop_delay", value=60.0)])
    ros_executor.add_node(talker)
    ros_executor.add_node(recorder)
    assert spin_until(ros_executor, lambda: all(p.get_subscription_count() > 0
                                                for p in pubs.values()), 10.0)
    final = 3
    if lost != "profile":
        pubs["profile"].publish(GuidanceProfile())
    for k in range(final):
        pubs["state"].publish(AircraftState(step=k, mass=42000.0 - k))
        pubs["clock"].publish(Clock(clock=Time(sec=60 * k)))
        pubs["setpoint"].publish(PowerSplitSetpoint(step=k))
        pubs["ros_diagnostics"].publish(DiagnosticArray())
        if not (lost == "diagnostics" and k == final - 1):
            pubs["diagnostics"].publish(SolverDiagnostics(step=k))
    # The final state overtakes the last step's diagnostics and clock.
    pubs["state"].publish(AircraftState(step=final, mass=42000.0 - final, final=True))
    assert spin_until(ros_executor, lambda: recorder.counts["/aircraft/state"] == final + 1,
                      10.0)
    last = final - 1 if lost == "diagnostics" else final
    assert spin_until(ros_executor, lambda: recorder.counts["/energy_manager/diagnostics"]
                      == last and recorder.counts["/clock"] == final, 10.0)
    if lost is None:
        assert not recorder.done  # the final step's clock is still to come
        pubs["clock"].publish(Clock(clock=Time(sec=60 * final)))
        assert spin_until(ros_executor, lambda: recorder.done, 10.0)
        assert recorder.counts["/clock"] == final + 1
        assert recorder.counts["/flight_plan/profile"] == 1
    else:
        pubs["clock"].publish(Clock(clock=Time(sec=60 * final)))
        assert spin_until(ros_executor, lambda: recorder.counts["/clock"] == final + 1, 10.0)
        # The diagnostics of step final - 1, or the published profile, never came.
        assert not recorder.done
        if lost == "profile":  # the latched profile comes late: then it is done
            pubs["profile"].publish(GuidanceProfile())
            assert spin_until(ros_executor, lambda: recorder.done, 10.0)
    recorder.close()


def test_typestore_has_custom_types() -> None:
    store = flight_typestore()
    assert "hybrid_em_msgs/msg/SolverDiagnostics" in store.types
    assert store.hash_rihs01("hybrid_em_msgs/msg/AircraftState").startswith("RIHS01_")


def test_flight_typestore_defines_every_recorded_type_as_jazzys_store_does() -> None:
    """The lean store holds every recorded type and what it uses, with the definitions and
    type hashes of rosbags' whole Jazzy store (with hybrid_em_msgs registered)."""
    from hybrid_em_node.recorder import recorded_topics
    from rosbags.typesys import Stores, get_typestore

    store = flight_typestore()
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    jazzy.register({k: v for k, v in store.fielddefs.items() if k.startswith("hybrid_em_msgs/")})
    recorded = {type_name for _, _, type_name, _ in recorded_topics()}
    assert recorded <= set(store.fielddefs)
    assert {"std_msgs/msg/Header", "builtin_interfaces/msg/Time",
            "diagnostic_msgs/msg/KeyValue"} <= set(store.fielddefs)
    for name in sorted(store.fielddefs):
        assert store.generate_msgdef(name) == jazzy.generate_msgdef(name), name
        assert store.hash_rihs01(name) == jazzy.hash_rihs01(name), name


def _recorder_process(bag, **params):  # noqa: ANN001, ANN202
    """The installed recorder executable (what `ros2 run hybrid_em_node recorder` execs),
    its output in <bag>.log."""
    from ament_index_python.packages import get_package_prefix

    exe = Path(get_package_prefix("hybrid_em_node")) / "lib" / "hybrid_em_node" / "recorder"
    args = [str(exe), "--ros-args", "-p", f"bag_path:={bag}"]
    for k, v in params.items():
        args += ["-p", f"{k}:={v}"]
    with open(f"{bag}.log", "wb") as log:
        return subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL)


def _publish_states(ros_context, ros_executor, proc, bag, n: int):  # noqa: ANN001, ANN202
    """Publish n states once the recorder process is subscribed, both ways: the publisher sees
    the subscription and the recorder logs that it matched the publisher."""
    node = rclpy.create_node("state_source", context=ros_context)
    pub = node.create_publisher(AircraftState, interfaces.STATE_TOPIC, interfaces.qos("history"))
    ros_executor.add_node(node)
    log = Path(f"{bag}.log")

    def matched() -> bool:
        return (pub.get_subscription_count() > 0
                and "matched /aircraft/state: 1" in log.read_text(errors="replace"))

    ok = spin_until(ros_executor, lambda: matched() or proc.poll() is not None, 20.0)
    assert ok and proc.poll() is None, f"recorder did not subscribe:\n{log.read_text()}"
    for k in range(n):
        pub.publish(AircraftState(step=k, mass=42000.0 - k))
        spin_until(ros_executor, lambda: False, 0.005)
    return node


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["sigterm", "sigint"])
def test_process_closes_bag_cleanly_on_signal(ros_context, ros_executor, tmp_path, sig) -> None:
    bag = tmp_path / "bag"
    proc = _recorder_process(bag, flush_interval=0.2)
    try:
        _publish_states(ros_context, ros_executor, proc, bag, 20)
        assert spin_until(ros_executor,  # all recorded before the signal
                          lambda: _metadata_counts(bag).get("/aircraft/state") == 20, 10.0)
        proc.send_signal(sig)
        proc.wait(timeout=15.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5.0)
    assert proc.returncode == 0, Path(f"{bag}.log").read_text()
    assert (bag / "metadata.yaml").is_file()
    with AnyReader([bag]) as reader:
        steps = [reader.deserialize(raw, c.msgtype).step for c, _, raw in reader.messages()
                 if c.topic == "/aircraft/state"]
    assert steps == list(range(20))


def test_process_crash_keeps_what_was_flushed(ros_context, ros_executor, tmp_path) -> None:
    """SIGKILL (no chance to close): the MCAP file, without footer, holds every state (a flush
    after each); `ros2 run hybrid_em_flight bag_repair` makes the bag readable with all of them."""
    from hybrid_em_ros.recording import on_disk, readable

    from hybrid_em_flight import bag_repair

    bag = tmp_path / "bag"
    proc = _recorder_process(bag, flush_interval=60.0)  # only the per-state flushes
    try:
        _publish_states(ros_context, ros_executor, proc, bag, 20)
        assert spin_until(ros_executor, lambda: on_disk(bag).get("/aircraft/state") == 20, 10.0)
        proc.kill()
        proc.wait(timeout=5.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5.0)
    assert readable(bag) is None  # no MCAP footer: not readable as it is
    assert bag_repair.main([str(bag)]) == 0
    with AnyReader([bag]) as reader:
        steps = [reader.deserialize(raw, c.msgtype).step for c, _, raw in reader.messages()
                 if c.topic == "/aircraft/state"]
    assert steps == list(range(20))
