"""A record that survives its recorder, and flight inputs refused up front (separate processes,
delta = 300 s, 12 steps).

Before: ``--kill recorder@5+1`` kept 0-5 of the 13 states (the lockstep plant ran ahead of the
recorder, whose restart came up after the flight) and the summary printed the bag's partial
figures with ``states_complete: true`` and exit 0; ``@0+0`` wrote no summary at all (the kill
fired before the launcher knew its processes); ``--kill NODE@999`` was accepted and never fired;
``--name ../x`` wrote outside the runs folder; an unmakeable ``--runs-dir`` was a traceback; a
recorder refused for a misspelt parameter left its bag folder behind."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import pytest
from ros_helpers import import_or_skip

import_or_skip("rclpy")
import_or_skip("plant_sim.node")

from hybrid_em_flight.faults import FaultPlan  # noqa: E402
from hybrid_em_flight.flight import main as flight_main  # noqa: E402
from hybrid_em_flight.flight import run_flight  # noqa: E402
from hybrid_em_flight.launcher import FlightOptions, executable  # noqa: E402

DELTA = 300.0
STEPS = 12

pytestmark = pytest.mark.slow


def fly(runs: Path, name: str, kills: list[str], **kw: Any) -> dict[str, Any]:
    opts = FlightOptions(sample_interval_s=DELTA, name=name, runs_dir=runs, timeout_s=150.0,
                         compare_offline=False, faults=FaultPlan.from_options(kills=kills),
                         start_delay_s=2.0, **kw)
    return run_flight(opts)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("record-runs")


def test_recorder_killed_and_restarted_keeps_every_state(runs: Path) -> None:
    s = fly(runs, "k5r1", ["recorder@5+1"])
    (kill,) = s["faults"]["kills"]
    assert kill["fired"] and kill["restarted_at_s"] is not None
    # The plant waited for the restarted recorder, which got the flight so far from the
    # publishers' history: every state of the flight is in the record, one flight.
    assert s["record_complete"] and s["missing_steps"] == [] and s["states_complete"]
    assert s["final_state_recorded"] and s["steps_flown"] == STEPS
    assert s["flights_recorded"] == 1 and s["outcome_from"] == "bag"
    assert s["fuel_burnt_kg"] == pytest.approx(s["plant"]["fuel_burnt_kg"], rel=1e-9)
    assert s["steps_flown_on"] == {"setpoint": STEPS, "held": 0, "idle": 0}


def test_recorder_killed_for_good_names_the_missing_steps(runs: Path) -> None:
    s = fly(runs, "k5", ["recorder@5"])
    (kill,) = s["faults"]["kills"]
    assert kill["fired"] and kill["restarted_at_s"] is None
    # The plant kept within a step of the recorder until the kill, then flew on without it.
    assert s["plant"]["final"] and s["plant"]["steps"] == STEPS
    assert not s["record_complete"] and not s["final_state_recorded"]
    missing = s["missing_steps"]
    assert missing and missing[-1] == STEPS and missing == list(range(missing[0], STEPS + 1))
    assert missing[0] >= kill["killed_at_step"] - 1  # every state up to the kill's is kept
    # The outcome is the plant's, not the partial bag's.
    assert s["outcome_from"] == "plant" and s["steps_flown"] == STEPS
    assert s["fuel_burnt_kg"] == s["plant"]["fuel_burnt_kg"]
    summary = json.loads((runs / "k5" / "summary.json").read_text())
    assert summary["missing_steps"] == missing


def test_recorder_killed_at_step_0_still_summarised(runs: Path) -> None:
    s = fly(runs, "k0r0", ["recorder@0+0"])
    assert (runs / "k0r0" / "summary.json").is_file()
    assert s["faults"]["kills"][0]["fired"] and s["steps_flown"] == STEPS
    assert s["record_complete"]


def test_incomplete_record_exits_non_zero(runs: Path, capsys: pytest.CaptureFixture) -> None:
    rc = flight_main(["--delta", "300", "--no-offline", "--runs-dir", str(runs), "--name",
                      "cli-k3", "--kill", "recorder@3"])
    captured = capsys.readouterr()
    assert rc == 4, captured.err
    assert "RECORD INCOMPLETE" in captured.out
    assert "the record is incomplete" in captured.err


@pytest.mark.parametrize("args,match", [
    (["--kill", "energy_manager@999"], "STEP 999 is beyond the mission (steps 0-12"),
    (["--kill", "recorder@13"], "STEP 13 is beyond the mission"),
    (["--max-steps", "4", "--kill", "recorder@5"], "STEP 5 is beyond the mission (steps 0-4"),
    (["--name", "../escaped"], "--name='../escaped': must be a single folder name"),
    (["--name", ".."], "must be a single folder name"),
])
def test_flight_inputs_refused_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture,
                                           args: list[str], match: str) -> None:
    runs = tmp_path / "runs"
    rc = flight_main(["--delta", "300", "--no-offline", "--runs-dir", str(runs), *args])
    err = capsys.readouterr().err
    assert rc == 2 and match in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "escaped").exists() and not runs.exists()


def test_unmakeable_runs_dir_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    rc = flight_main(["--delta", "300", "--no-offline", "--runs-dir", str(blocker / "runs"),
                      "--name", "x"])
    err = capsys.readouterr().err
    assert rc == 2 and f"--runs-dir {blocker / 'runs'}: cannot make" in err
    assert len(err.strip().splitlines()) == 1


def test_recorder_refused_for_a_misspelt_parameter_leaves_no_bag(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    exe = str(executable("hybrid_em_node", "recorder"))
    done = subprocess.run([exe, "--ros-args", "-p", f"bag_path:={bag}", "-p",
                           "stop_on_finale:=true"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    assert "unknown parameter 'stop_on_finale'" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    assert not bag.exists()  # the corrected rerun is not refused with "exists already"


#: A free-running plant's pace: one 300 s step per wall second, so that a restarted recorder
#: comes up while the flight is still going (it does not wait for the recorder).
FREE_RTF = 300.0


def test_free_running_recorder_killed_and_restarted_gets_the_flight_so_far(runs: Path) -> None:
    """Free running, the plant keeps to its wall schedule while the recorder is down; the
    restarted recorder receives the states it missed from the publishers' history."""
    s = fly(runs, "free-k5r1", ["recorder@5+1"], real_time_factor=FREE_RTF)
    (kill,) = s["faults"]["kills"]
    assert kill["fired"] and kill["restarted_at_s"] is not None
    assert s["plant"]["final"] and s["plant"]["steps"] == STEPS
    assert s["record_complete"] and s["missing_steps"] == [] and s["states_complete"]
    assert s["flights_recorded"] == 1 and s["outcome_from"] == "bag"
    assert s["fuel_burnt_kg"] == pytest.approx(s["plant"]["fuel_burnt_kg"], rel=1e-9)


def test_free_running_recorder_killed_for_good_names_the_missing_steps(runs: Path) -> None:
    s = fly(runs, "free-k5", ["recorder@5"], real_time_factor=FREE_RTF)
    (kill,) = s["faults"]["kills"]
    assert kill["fired"] and kill["restarted_at_s"] is None
    assert s["plant"]["final"] and s["plant"]["steps"] == STEPS
    assert not s["record_complete"]
    missing = s["missing_steps"]
    assert missing and missing[-1] == STEPS and missing == list(range(missing[0], STEPS + 1))
    assert missing[0] >= kill["killed_at_step"] - 1
    assert s["outcome_from"] == "plant" and s["fuel_burnt_kg"] == s["plant"]["fuel_burnt_kg"]


def test_free_running_is_refused_below_zero() -> None:
    with pytest.raises(ValueError, match="real_time_factor"):
        FlightOptions(real_time_factor=-1.0)
