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
