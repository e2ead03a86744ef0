"""What a flight of separate processes runs, without ROS: its options' rules, the command line
of each process, and the timeline the summary reads from the bag and the launcher's facts."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest
import yaml
from hybrid_em_flight.faults import FaultPlan
from hybrid_em_flight.fleet import FleetInputError, child_arguments, fleet_namespaces
from hybrid_em_flight.flight_setup import (
    ENDPOINTS,
    PARAMS_FILES,
    PROCESSES,
    FlightOptions,
    commands,
    endpoints,
    point_latest,
    ros_double,
    topic,
)
from hybrid_em_flight.summary import format_phases, timeline
from hybrid_em_ros.recording import repair_summary

from hybrid_em.studies.flight_summary import FlightRecord, Received


def _exe(package: str, name: str) -> Path:
    return Path("/prefix") / package / "lib" / package / name


def _share(package: str) -> Path:
    """The packages' share directories as the sources hold them (config/ beside setup.py)."""
    return Path(__file__).resolve().parents[1] / package


@pytest.mark.parametrize(("kwargs", "names"), [
    ({"architecture": "tandem"}, "architecture='tandem': must be parallel or series"),
    ({"sample_interval_s": 0.0}, "sample_interval_s=0.0: must be > 0"),
    ({"max_steps": -1}, "max_steps=-1: must be >= 0"),
    ({"timeout_s": 0.0}, "timeout_s=0.0: must be > 0"),
    ({"time_budget_s": -1.0}, "time_budget_s=-1.0: must be >= 0"),
    ({"timeout_policy": "pray"}, "timeout_policy='pray': must be hold_last or battery_idle"),
    ({"extra_args": {"planner": []}}, "extra_args: unknown process(es) ['planner']"),
    ({"faults": FaultPlan.from_options(drops=["/clock=0.5"])}, "faults: no relay for ['/clock']"),
    ({"namespace": "ac/1"}, "namespace='ac/1': must be one ROS name token"),
    ({"namespace": "1ac"}, "namespace='1ac': must be one ROS name token"),
    ({"namespace": "ac1", "faults": FaultPlan.from_options(kills=["recorder@2"])},
     "namespace='ac1': a fault flight (kills, drops, delays) runs in the root namespace only"),
])
def test_bad_options_name_the_field_and_rule(kwargs: dict, names: str) -> None:
    with pytest.raises(ValueError) as exc:
        FlightOptions(**kwargs)
    assert names in str(exc.value)


def test_commands_of_a_clean_and_a_fault_flight(tmp_path: Path) -> None:
    cmds = commands(FlightOptions(sample_interval_s=60, max_steps=3,
                                  extra_args={"recorder": ["-p", "x:=1"]}),
                    tmp_path / "bag", _exe, _share)
    assert list(cmds) == list(PROCESSES) == list(ENDPOINTS)
    for name, (package, exe) in PROCESSES.items():
        assert cmds[name][:2] == [str(_exe(package, exe)), "--ros-args"]
    plant = " ".join(cmds["plant_sim"])
    assert "sample_interval:=60.0" in plant and "max_steps:=3" in plant
    assert "setpoint_timeout:=60.0" in plant and "wait_for_subscribers:=2" in plant
    assert cmds["plant_sim"][-2:] == ["-p", "hold_start:=true"]
    assert "autostart:=false" in cmds["energy_manager"]
    assert not any("time_budget" in a for a in cmds["energy_manager"])  # its own: none
    budget = commands(FlightOptions(time_budget_s=0.002), tmp_path / "bag", _exe, _share)
    assert "time_budget:=0.002" in budget["energy_manager"]
    assert cmds["recorder"][-2:] == ["-p", "x:=1"]
    for node, (package, name) in PARAMS_FILES.items():  # each node's own params file
        at = cmds[node].index("--params-file")
        assert cmds[node][at + 1] == str(_share(package) / name)
        assert Path(cmds[node][at + 1]).is_file()
    faulty = commands(FlightOptions(faults=FaultPlan.from_options(
        drops=["/energy_manager/setpoint=0.1"]), hold_plant=False), tmp_path / "bag", _exe, _share)
    plant = " ".join(faulty["plant_sim"])
    assert "setpoint_timeout:=1.0" in plant and "wait_for_subscribers:=3" in plant
    assert "hold_start" not in plant
    assert faulty["plant_sim"][-2:] == ["-r", "/energy_manager/setpoint:="
                                        "/faults/energy_manager/setpoint"]
    assert [ros_double(60), ros_double(0.25), ros_double(1e-7)] == ["60.0", "0.25", "1e-07"]


def test_a_namespaced_flight_puts_every_node_topic_and_output_in_its_namespace(
        tmp_path: Path) -> None:
    opts = FlightOptions(namespace="ac2", runs_dir=tmp_path)
    cmds = commands(opts, tmp_path / "bag", _exe, _share)
    placed = ["-r", "__ns:=/ac2", "-r", "/clock:=/ac2/clock", "-r",
              "/diagnostics:=/ac2/diagnostics"]
    for name in PROCESSES:
        assert cmds[name][2:8] == placed, name
    root = commands(FlightOptions(), tmp_path / "bag", _exe, _share)
    assert all(not any("__ns" in a for a in cmd) for cmd in root.values())
    # The launcher passes the served profile explicitly; the nodes' own files say 'file'.
    for node in ("energy_manager", "plant_sim"):
        assert "mission_source:=profile" in cmds[node] and "mission_source:=profile" in root[node]
        package, name = PARAMS_FILES[node]
        values = yaml.safe_load((_share(package) / name).read_text())[node]["ros__parameters"]
        assert values["mission_source"] == "file", node
    assert topic("aircraft/state", "ac2") == "/ac2/aircraft/state"
    assert topic("/clock", "ac2") == "/ac2/clock" and topic("/clock") == "/clock"
    assert topic("/diagnostics", "ac2") == "/ac2/diagnostics"
    assert opts.ros_namespace == "/ac2" and FlightOptions().ros_namespace == "/"
    assert opts.output_dir("run") == tmp_path / "run" / "ac2"
    assert FlightOptions(runs_dir=tmp_path).output_dir("run") == tmp_path / "run"
    # The launcher waits for the endpoints of its namespace's nodes on its namespace's topics.
    ours = endpoints("ac2")
    assert list(ours) == list(ENDPOINTS)
    for name, expected in ours.items():
        assert [(e.node, e.kind) for e in expected] == [(e.node, e.kind) for e in ENDPOINTS[name]]
        assert all(e.namespace == "/ac2" and e.topic.startswith("/ac2/") for e in expected)
    assert all(e.namespace == "/" for es in ENDPOINTS.values() for e in es)


def test_the_latest_link_is_replaced_atomically(tmp_path: Path) -> None:
    for name in ("one", "two"):
        (tmp_path / name).mkdir()
        point_latest(tmp_path, name)
        assert (tmp_path / "latest").resolve() == (tmp_path / name).resolve()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["latest", "one", "two"]


def test_the_fleets_aircraft_and_what_each_launcher_is_given() -> None:
    assert fleet_namespaces(3) == ["ac1", "ac2", "ac3"]
    with pytest.raises(FleetInputError, match="--aircraft 0: must be an integer >= 1"):
        fleet_namespaces(0)
    argv = ["--delta", "300", "--aircraft", "2", "--name=f", "--runs-dir", "r", "--no-offline",
            "--namespace", "x", "--max-steps", "3"]
    assert child_arguments(argv) == ["--delta", "300", "--no-offline", "--max-steps", "3"]


def _received(t_s: float, step: int, final: bool = False) -> Received:
    return Received(int(t_s * 1e9), SimpleNamespace(step=step, final=final))


def test_timeline_from_the_bag_and_the_launch() -> None:
    facts = {"launch_time_ns": 0, "ready_s": 1.0, "plant_started_s": 1.1, "plant_ready_s": 1.05,
             "phases_s": {"energy_manager.active": 0.9, "recorder.started": 0.0}}
    record = FlightRecord(
        states=[_received(1.2, 0), _received(1.3, 1), _received(1.4, 2, final=True)],
        setpoints=[_received(1.25, 0), _received(1.35, 1)])
    tl = timeline(record, facts)
    assert tl["first_state_s"] == pytest.approx(1.2)
    assert tl["first_setpoint_s"] == pytest.approx(1.25)
    assert tl["final_state_s"] == pytest.approx(1.4)
    assert tl["ready_before_first_state"] and tl["phases"] == facts["phases_s"]
    assert format_phases(dict(tl["phases"], **{"recorder.node_up": 1.0})) == [
        "recorder: started 0.00, node_up 1.00", "energy_manager: active 0.90"]
    # The first state re-sent (nobody answered its first copy): not ready before it.
    record.states.insert(1, _received(1.22, 0))
    assert not timeline(record, facts)["ready_before_first_state"]
    assert not timeline(FlightRecord(), facts)["ready_before_first_state"]


def test_an_unrepairable_bag_is_reported_not_raised(tmp_path: Path) -> None:
    out = repair_summary(tmp_path / "nothing-here")
    assert out["bag"] == str(tmp_path / "nothing-here") and out["repaired"] is False
    assert out["error"]


def test_a_disturbed_flight_is_the_studys_first_flight(tmp_path: Path) -> None:
    """--disturbed SEED flies the plant the disturbed-flights study draws for its first flight
    with that seed (integrated in Python), with the noise and disturbance as plant parameters
    in SI units, and the study's controller as the energy manager's solver_config."""
    from hybrid_em_flight.flight import write_solver_config
    from hybrid_em_flight.flight_setup import disturbed_controller, disturbed_plant

    from hybrid_em.mpc import MpcSettings, load_mpc_settings
    from hybrid_em.studies.disturbed_flights import disturbed_cases
    from hybrid_em.studies.study import StudyOptions

    cases = disturbed_cases(StudyOptions(seed=3, flights=1))
    study = cases[1].spec
    assert study["label"]["flight"] == 0
    plant = disturbed_plant(3)
    assert {**plant, "compiled": True} == study["plant"]
    assert plant["drag_error"] == study["label"]["drag_error"] != 0.0
    cmds = commands(FlightOptions(disturbed=3, solver_config="/runs/x/solver.yaml"),
                    tmp_path / "bag", _exe, _share)
    args = " ".join(cmds["plant_sim"])
    for literal in ("physics:=point_mass", f"drag_error:={ros_double(plant['drag_error'])}",
                    f"fuel_map_error:={ros_double(plant['fuel_map_error'])}",
                    "energy_noise_std:=2000000.0", "mass_noise_std:=5.0",
                    "fuel_rate_noise_std:=0.002", "drive_power_noise_std:=20000.0",
                    "battery_power_noise_std:=10000.0", "power_disturbance_std:=0.03",
                    "power_disturbance_time:=120.0", f"seed:={plant['seed']}"):
        assert f" {literal}" in args, literal
    assert "solver_config:=/runs/x/solver.yaml" in cmds["energy_manager"]
    clean = commands(FlightOptions(), tmp_path / "bag", _exe, _share)
    assert not any("noise" in a or "solver_config" in a for c in clean.values() for a in c)
    path = write_solver_config(tmp_path / "solver.yaml", disturbed_controller())
    settings = load_mpc_settings(path)
    assert settings == MpcSettings(**study["mpc"])  # the study's controller, on the defaults
    assert settings.estimator.enabled and settings.estimator.reserve_sigmas == 3.5
    with pytest.raises(ValueError, match="disturbed=-1"):
        FlightOptions(disturbed=-1)
