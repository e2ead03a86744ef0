"""What a flight of separate processes runs, without ROS: its options' rules, the command line
of each process, and the timeline the summary reads from the bag and the launcher's facts."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest
from hybrid_em_flight.faults import FaultPlan
from hybrid_em_flight.flight_setup import (
    ENDPOINTS,
    PARAMS_FILES,
    PROCESSES,
    FlightOptions,
    commands,
    ros_double,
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
    assert settings.estimator.enabled and settings.estimator.reserve_sigmas == 3.0
    with pytest.raises(ValueError, match="disturbed=-1"):
        FlightOptions(disturbed=-1)
