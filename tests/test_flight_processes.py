"""The separate-process flight (plant_sim, flight_plan, energy_manager, recorder as their own
processes, exactly as `make flight` runs them, started in order of their readiness in the ROS
graph) on a short mission, then its bag read back with two independent readers (rosbags
AnyReader; the mcap package's reader with the mcap_ros2 decoder) and checked against
summary.json."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import pytest
import yaml
from ros_helpers import import_or_skip

import_or_skip("rclpy")
import_or_skip("plant_sim.node")

from hybrid_em_flight.flight import run_flight  # noqa: E402
from hybrid_em_flight.launcher import FlightOptions  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402

from hybrid_em.params import load_scenario  # noqa: E402

DELTA = 300.0
STEPS = 4
TOPICS = {"/aircraft/state", "/energy_manager/setpoint", "/energy_manager/diagnostics",
          "/diagnostics", "/flight_plan/profile", "/clock"}


@pytest.fixture(scope="module")
def flight(tmp_path_factory):  # noqa: ANN201
    runs = tmp_path_factory.mktemp("runs")
    # A generous start_delay: the test checks that the graph was complete before the first
    # state, which a loaded machine may make take longer than the CLI's default allows for.
    opts = FlightOptions(sample_interval_s=DELTA, max_steps=STEPS, name="short", runs_dir=runs,
                         timeout_s=120.0, compare_offline=False, start_delay_s=2.0)
    summary = run_flight(opts)
    return runs, summary


def test_flight_completes_and_stops_its_processes(flight) -> None:  # noqa: ANN001
    runs, summary = flight
    on_disk = json.loads((runs / "short" / "summary.json").read_text())
    assert on_disk == summary
    assert (runs / "latest").resolve() == (runs / "short").resolve()
    assert summary["exit_codes"] == {"plant_sim": 0, "energy_manager": 0, "flight_plan": 0,
                                     "recorder": 0}
    # Every endpoint was in the graph before the first state, which went out once.
    assert summary["ready_before_first_state"]
    tl = summary["timeline_s"]
    # The plant, held from the launch on, is released once everyone is in the graph.
    assert 0 < tl["ready_s"] <= tl["plant_ready_s"] <= tl["plant_started_s"]
    assert tl["plant_started_s"] <= tl["first_state_s"] <= tl["first_setpoint_s"] \
        <= tl["final_state_s"]
    phases = tl["phases"]
    for name in ("recorder", "flight_plan", "energy_manager", "plant_sim"):
        assert 0 <= phases[f"{name}.started"] <= phases[f"{name}.imports"] \
            <= phases[f"{name}.node_up"] <= tl["first_state_s"], name
        # Seen by the probe before the release (its constructor's end may follow; so may a
        # killed node's ghost of an earlier test in this domain precede it, until its lease
        # runs out): the others before they are ready, the held plant before its endpoints
        # are (the launcher waits for those only once the others are ready).
        seen_by = tl["plant_ready_s"] if name == "plant_sim" else tl["ready_s"]
        assert phases[f"{name}.discovered"] <= seen_by, name
    assert phases["energy_manager.found"] <= phases["energy_manager.configured"] \
        <= phases["energy_manager.active"] <= tl["ready_s"]
    assert phases["plant_sim.released"] == tl["plant_started_s"]
    assert summary["lifecycle"] == "configure, activate"  # through the lifecycle services
    latency = summary["latency_state_to_setpoint"]
    assert latency["count"] == STEPS
    assert 0.0 <= latency["p50_ms"] <= latency["p90_ms"] <= latency["max_ms"]
    assert summary["final_state_recorded"] and summary["states_complete"]
    assert summary["steps_flown"] == STEPS and summary["solves"] == STEPS
    assert summary["fallbacks"] == 0
    assert set(summary["message_counts"]) == TOPICS
    assert summary["message_counts"]["/diagnostics"] == STEPS  # one DiagnosticArray per step
    assert summary["min_energy_margin_j"] >= 0.0
    assert summary["min_battery_power_margin_w"] >= -1e-6
    assert 0.0 < summary["fuel_burnt_kg"] < 4000.0
    assert summary["bag_size_bytes"] > 0


def test_bag_read_back_by_two_readers(flight) -> None:  # noqa: ANN001
    runs, summary = flight
    bag = runs / "short" / "bag"
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    meta_counts = {t["topic_metadata"]["name"]: t["message_count"]
                   for t in meta["topics_with_message_count"]}
    assert all(t["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
               for t in meta["topics_with_message_count"])

    # rosbags
    rb_counts: Counter[str] = Counter()
    rb_states = []
    with AnyReader([bag]) as reader:
        for conn, _, raw in reader.messages():
            rb_counts[conn.topic] += 1
            if conn.topic == "/aircraft/state":
                rb_states.append(reader.deserialize(raw, conn.msgtype))

    # mcap + mcap_ros2, straight from the .mcap file
    mc_counts: Counter[str] = Counter()
    mc_states, mc_diags, mc_profile = [], [], []
    state_ns: dict[int, int] = {}  # first receive (log) time of each step's state, setpoint
    setpoint_ns: dict[int, int] = {}
    (mcap_file,) = bag.glob("*.mcap")
    with mcap_file.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            mc_counts[channel.topic] += 1
            if channel.topic == "/aircraft/state":
                assert schema.name == "hybrid_em_msgs/msg/AircraftState"
                mc_states.append(decoded)
                if not decoded.final:
                    state_ns.setdefault(decoded.step, message.log_time)
            elif channel.topic == "/energy_manager/setpoint":
                setpoint_ns.setdefault(decoded.step, message.log_time)
            elif channel.topic == "/energy_manager/diagnostics":
                mc_diags.append(decoded)
            elif channel.topic == "/flight_plan/profile":
                mc_profile.append(decoded)

    assert dict(rb_counts) == dict(mc_counts) == meta_counts == summary["message_counts"]

    # Contents: one state per step 0..STEPS (re-sent copies aside), the last one final.
    for states in (rb_states, mc_states):
        first = {}
        for s in states:
            first.setdefault(s.step, s)
        assert sorted(first) == list(range(STEPS + 1))
        assert first[STEPS].final and not any(first[k].final for k in range(STEPS))
        scenario = load_scenario("paper", sample_interval_s=DELTA)
        assert first[0].mass == scenario.aircraft.initial_mass_kg
        assert scenario.aircraft.initial_mass_kg - first[STEPS].mass == pytest.approx(
            summary["fuel_burnt_kg"], rel=1e-12)
        assert first[STEPS].battery_energy == pytest.approx(summary["final_battery_energy_j"])
        lo, up = summary["energy_bounds_j"]
        assert all(lo <= s.battery_energy <= up for s in states)
    diags = {d.step: d for d in mc_diags}
    assert sorted(diags) == list(range(STEPS))
    assert sum(d.iterations for d in diags.values()) == summary["solver_iterations_total"]
    assert max(d.solve_time for d in diags.values()) == pytest.approx(summary["solve_time_max_s"])
    assert len(mc_profile) == 1 and mc_profile[0].sample_interval == DELTA
    assert len(mc_profile[0].time) == 12

    # Latency state -> setpoint, recomputed from the mcap log times.
    assert sorted(state_ns) == sorted(setpoint_ns) == list(range(STEPS))
    lat_ms = sorted((setpoint_ns[k] - state_ns[k]) * 1e-6 for k in range(STEPS))
    assert summary["latency_state_to_setpoint"]["max_ms"] == pytest.approx(lat_ms[-1])
    assert summary["latency_state_to_setpoint"]["p50_ms"] == pytest.approx(
        (lat_ms[1] + lat_ms[2]) / 2)  # STEPS = 4: the mean of the middle two


def test_commands_are_what_ros2_run_execs(tmp_path) -> None:
    from hybrid_em_flight.launcher import commands

    cmds = commands(FlightOptions(architecture="series", params_set="authors-code",
                                  sample_interval_s=60, max_steps=3), tmp_path / "bag")
    assert set(cmds) == {"recorder", "flight_plan", "energy_manager", "plant_sim"}
    for name, cmd in cmds.items():
        exe = Path(cmd[0])
        pkg = "plant_sim" if name == "plant_sim" else "hybrid_em_node"
        assert exe.parent.name == pkg and exe.parent.parent.name == "lib", exe
        assert exe.name == name and cmd[1] == "--ros-args"
    for name in ("energy_manager", "plant_sim"):
        args = " ".join(cmds[name])
        assert "architecture:=series" in args and "params_set:=authors-code" in args
        assert "sample_interval:=60.0" in args  # a double literal, not the integer 60
    assert "lockstep:=true" in " ".join(cmds["plant_sim"])
    assert "max_steps:=3" in " ".join(cmds["plant_sim"])
    assert f"bag_path:={tmp_path / 'bag'}" in cmds["recorder"]
    for name in ("flight_plan", "energy_manager", "plant_sim"):  # the installed params files
        path = Path(cmds[name][cmds[name].index("--params-file") + 1])
        assert path.is_file() and path.parent.name == "config", path
        assert path.parent.parent.parent.name == "share", path


def test_the_plant_starts_held_and_a_restart_is_not(tmp_path) -> None:
    from hybrid_em_flight.launcher import commands

    held = commands(FlightOptions(max_steps=3), tmp_path / "bag")["plant_sim"]
    assert held[-2:] == ["-p", "hold_start:=true"]
    plain = commands(FlightOptions(max_steps=3, hold_plant=False), tmp_path / "bag")
    assert not any("hold_start" in a for a in plain["plant_sim"])
