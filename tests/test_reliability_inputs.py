"""Inputs that must not reach an internal error, escape their folder or be accepted silently,
and summaries that agree with the plant (no ROS here): campaign values type-checked and finite,
a case cap, names as single folder names, unwritable outputs one line and exit 2, kill steps
beyond the mission refused, the flight's outcome and steps flown from the plant's account, the
steps the bag lacks named, and ``report`` on a run whose first row burnt nothing."""

from __future__ import annotations

import math
import os
from pathlib import Path
from types import SimpleNamespace

import pytest
import yaml
from hybrid_em_flight.faults import FaultPlan, FaultPlanError
from hybrid_em_flight.summary import apply_plant_account, format_summary, read_account

from hybrid_em.cli import main
from hybrid_em.folders import check_folder_name
from hybrid_em.params import load_scenario
from hybrid_em.studies.campaign import CampaignError, grid_cases, load_grid
from hybrid_em.studies.flight_summary import (
    FlightRecord,
    Received,
    split_flights,
    summarise_flight,
)

# ---------------------------------------------------------------------------- campaign values


@pytest.mark.parametrize("grid,match", [
    ({"battery.mass_kg": ["heavy"]}, "grid.battery.mass_kg: 'heavy' must be a number"),
    ({"battery.mass_kg": [float("nan")]}, "grid.battery.mass_kg: nan must be a finite number"),
    ({"battery.mass_kg": [float("inf")]}, "grid.battery.mass_kg: inf must be a finite number"),
    ({"battery.mass_kg": [True]}, "grid.battery.mass_kg: True must be a number"),
    ({"battery.mass_kg": [[1, 2]]}, "grid.battery.mass_kg: .* must be a single value"),
    ({"battery.mass_kg": [None]}, "grid.battery.mass_kg: None must be a single value"),
])
def test_wrong_typed_or_non_finite_grid_values_are_refused(grid: dict, match: str) -> None:
    with pytest.raises(CampaignError, match=match):
        grid_cases({"grid": grid})


def test_delta_must_be_a_positive_number() -> None:
    for bad in ("fast", float("nan"), 0, -60):
        with pytest.raises(CampaignError, match="delta"):
            grid_cases({"delta": [bad]})


def test_case_cap_counts_before_making_any_case() -> None:
    doc = {"grid": {"battery.mass_kg": list(range(1, 101)),
                    "battery.resistance_ohm": [0.01 * k for k in range(1, 101)],
                    "powertrain.fuel_beta1_kg_mj": [0.1 * k for k in range(1, 101)]}}
    with pytest.raises(CampaignError, match="1000000 cases, more than the cap of 10000"):
        grid_cases(doc)
    with pytest.raises(CampaignError, match="4 cases, more than the cap of 3"):
        grid_cases({"architecture": ["parallel", "series"], "delta": [60, 120]}, max_cases=3)


def test_cli_campaign_bad_value_and_cap_exit_2_naming_the_key(tmp_path: Path, capsys) -> None:
    grid = tmp_path / "g.yaml"
    grid.write_text("grid:\n  battery.mass_kg: [.nan]\n")
    assert main(["campaign", str(grid), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "grid.battery.mass_kg: nan must be a finite number" in err and len(
        err.strip().splitlines()) == 1
    grid.write_text(yaml.safe_dump({"architecture": ["parallel", "series"],
                                    "delta": [60.0, 120.0]}))
    assert main(["campaign", str(grid), "--out", str(tmp_path / "o"), "--max-cases", "3"]) == 2
    assert "4 cases, more than the cap of 3 (--max-cases)" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------------------- names, outputs


@pytest.mark.parametrize("name", ["../../x", "a/b", "..", ".", "", "a\\b", "x\0y"])
def test_names_must_be_single_folder_names(name: str) -> None:
    with pytest.raises(ValueError, match="must be a single folder name"):
        check_folder_name("--name", name)


def test_campaign_name_escaping_its_folder_is_refused(tmp_path: Path, capsys) -> None:
    grid = tmp_path / "g.yaml"
    grid.write_text(yaml.safe_dump({"name": "../../escaped", "architecture": "parallel"}))
    with pytest.raises(CampaignError, match="name='../../escaped'"):
        load_grid(grid)
    assert main(["campaign", str(grid), "--out", str(tmp_path / "o")]) == 2
    assert "single folder name" in capsys.readouterr().err
    assert not (tmp_path.parent / "escaped.png").exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_study_with_an_unwritable_out_is_one_line_exit_2(tmp_path: Path, capsys) -> None:
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        rc = main(["study", "beta0", "--quick", "--out", str(locked / "o"), "--scheduler",
                   "serial", "--no-progress"])
    finally:
        locked.chmod(0o700)
    err = capsys.readouterr().err
    assert rc == 2 and "--out" in err and "cannot be written" in err
    assert len(err.strip().splitlines()) == 1


def test_study_with_an_out_under_a_file_is_one_line_exit_2(tmp_path: Path, capsys) -> None:
    """A path that cannot be a folder (under a regular file): refused as root too."""
    blocker = tmp_path / "file"
    blocker.write_text("x")
    rc = main(["study", "beta0", "--quick", "--out", str(blocker / "o"), "--scheduler",
               "serial", "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2 and f"--out {blocker / 'o'}: cannot be written" in err
    assert len(err.strip().splitlines()) == 1


# ---------------------------------------------------------------------------- kill steps


def test_kill_beyond_the_mission_is_refused() -> None:
    plan = FaultPlan.from_options(["energy_manager@999+1"])
    with pytest.raises(FaultPlanError, match="STEP 999 is beyond the mission .steps 0-12"):
        plan.check_steps(12)
    FaultPlan.from_options(["recorder@12"]).check_steps(12)  # the final state's step: fires


# ---------------------------------------------------------------------------- summaries

def _state(step: int, flight_id: int = 7, final: bool = False, mass: float = 42000.0
           ) -> SimpleNamespace:
    return SimpleNamespace(step=step, flight_id=flight_id, final=final, mass=mass,
                           battery_energy=5e8, battery_power=0.0, time=300.0 * step)


def test_a_restarted_recorders_history_is_not_a_new_flight() -> None:
    """Bag 1 holds steps 0-5, a restarted recorder's bag 2 the flight again from step 0 (the
    publishers' history): one flight, not two (a lower step alone does not split them)."""
    first = [Received(k, _state(k)) for k in range(6)]
    second = [Received(100 + k, _state(k)) for k in range(13)]
    assert len(split_flights(first + second)) == 1
    restarted = [Received(200 + k, _state(k, flight_id=8)) for k in range(3)]
    assert [len(f) for f in split_flights(first + restarted)] == [6, 3]
    # Unmarked states (flight_id 0): a lower step starts a new flight.
    plain = [Received(k, _state(k % 3, flight_id=0)) for k in range(6)]
    assert len(split_flights(plain)) == 2


ACCOUNT = {"steps": 12, "time_s": 3600.0, "final": True, "fuel_burnt_kg": 1564.57,
           "final_mass_kg": 40435.43, "final_energy_mj": 100.0, "setpoints_applied": 9,
           "timeouts": 3, "rejected": 0, "held": 3, "idle": 0, "ignored": 0, "mismatched": 0,
           "safe_default": 0, "limited_steps": 0, "excursion_steps": 0, "flight_id": 7}


def _summary(record: FlightRecord, account: dict | None) -> dict:
    scenario = load_scenario("paper", sample_interval_s=300.0)
    s = apply_plant_account(summarise_flight(scenario, record, allow_empty=True), account,
                            scenario.aircraft.initial_mass_kg)
    s.update(name="x", architecture="parallel", params_set="paper", sample_interval_s=300.0,
             bag="bag", wall_time_s=1.0, flight_wall_time_s=1.0, ros_domain_id=1,
             lifecycle="activated", ready_before_first_state=True,
             timeline_s={"phases": {}})
    return s


def test_outcome_from_the_plant_when_the_bag_lacks_the_final_state() -> None:
    """A killed recorder's bag holds states 0-5 of 13: the summary's outcome, steps flown and
    fuel are the plant's, not the bag's, the record is incomplete and steps 6-12 are named."""
    record = FlightRecord(states=[Received(k, _state(k)) for k in range(6)])
    s = _summary(record, ACCOUNT)
    assert s["outcome_from"] == "plant" and s["steps_flown"] == 12
    assert s["fuel_burnt_kg"] == pytest.approx(1564.57)
    assert s["missing_steps"] == list(range(6, 13)) and s["record_complete"] is False
    assert s["steps_flown_on"] == {"setpoint": 9, "held": 3, "idle": 0}
    text = format_summary(s)
    assert "outcome from the plant's account" in text
    assert "RECORD INCOMPLETE   the bag lacks the states of steps 6-12" in text


def test_a_gap_in_the_middle_is_named_and_a_full_record_is_complete() -> None:
    states = [Received(k, _state(k, final=k == 12)) for k in range(13) if k not in (3, 4, 9)]
    s = _summary(FlightRecord(states=states), ACCOUNT)
    assert s["missing_steps"] == [3, 4, 9] and not s["record_complete"]
    assert s["outcome_from"] == "bag"
    assert "steps 3-4, 9" in format_summary(s)
    full = [Received(k, _state(k, final=k == 12)) for k in range(13)]
    s = _summary(FlightRecord(states=full), ACCOUNT)
    assert s["record_complete"] and s["missing_steps"] == [] and s["states_complete"]


def test_nothing_recorded_still_summarised_from_the_plant() -> None:
    """`--kill recorder@0+0`: with no state in any bag, the summary comes from the plant."""
    s = _summary(FlightRecord(), ACCOUNT)
    assert s["outcome_from"] == "plant" and s["missing_steps"] == list(range(13))
    assert math.isclose(s["fuel_burnt_kg"], 1564.57) and not s["record_complete"]
    assert "the bag lacks the states of steps 0-12" in format_summary(s)


def test_steps_flown_on_are_the_plants_not_the_bags() -> None:
    """Setpoints recorded but dropped before the plant: the bag alone counted them flown."""
    states = [Received(k, _state(k, final=k == 12)) for k in range(13)]
    account = dict(ACCOUNT, setpoints_applied=6, held=4, idle=2)
    s = _summary(FlightRecord(states=states), account)
    assert s["steps_flown_on"] == {"setpoint": 6, "held": 4, "idle": 2}
    assert s["plant"]["timeouts"] == 3


def test_the_plants_account_is_read_from_its_log(tmp_path: Path) -> None:
    import json

    log = tmp_path / "plant_sim.log"
    log.write_text("start\n[INFO] [plant_sim]: flight account: " + json.dumps(ACCOUNT)
                   + "\nshutting down\n")
    assert read_account(log) == ACCOUNT
    log.write_text("killed before the end\n")
    assert read_account(log) is None and read_account(tmp_path / "none.log") is None


def test_report_fuel_table_with_a_first_run_that_burnt_nothing() -> None:
    from hybrid_em.studies.report import fuel_table

    scenario = load_scenario("paper", sample_interval_s=300.0)
    summary = _summary(FlightRecord(), None)
    summary["fuel_burnt_kg"] = 0.0
    run = SimpleNamespace(summary=summary, label="r", kind="run", architecture="parallel",
                          strategy="admm", scenario=scenario)
    rows = fuel_table([run, run])  # a first row burning 0 kg: no ZeroDivisionError
    assert math.isnan(rows[0]["fuel_vs_first_rel"]) and math.isnan(rows[0]
                                                                   ["min_energy_margin_mj"])
