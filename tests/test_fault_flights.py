"""Fault flights (``flight --kill/--drop/--delay``) of separate processes on a short mission
(delta = 300 s, 12 steps): each completes, the plant breaks no energy bound, the bag is
readable (after the repair where the recorder was killed), and the fuel stays within a stated
margin of the clean flight's."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from ros_helpers import import_or_skip

import_or_skip("rclpy")
import_or_skip("plant_sim.node")

from hybrid_em_flight.faults import FaultPlan  # noqa: E402
from hybrid_em_flight.flight import run_flight  # noqa: E402
from hybrid_em_flight.launcher import FlightOptions  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402

DELTA = 300.0
STEPS = 12
#: Fuel of a fault flight against the clean one: steps on the held plan or with the battery
#: idle cost fuel (the gas turbine carries more). A few such steps stay within 10 %; the
#: energy manager dead from step 4 of 12 (battery idle for the rest) within 25 % (measured:
#: +20 %).
FUEL_MARGIN_REL = 0.10
FUEL_MARGIN_DEAD_REL = 0.25
#: A setpoint delay that makes a step last long enough for a kill to land at its step (a
#: clean flight of this mission takes about 0.1 s of wall time).
SLOW_STEPS = "/energy_manager/setpoint=300"

pytestmark = pytest.mark.slow


def fly(runs: Path, name: str, plan: FaultPlan | None = None, **kw: Any) -> dict[str, Any]:
    # A generous start_delay (as in test_flight_processes): on a loaded machine the recorder
    # may otherwise match the plant only after state 0, and the checks count every step.
    opts = FlightOptions(sample_interval_s=DELTA, name=name, runs_dir=runs, timeout_s=150.0,
                         compare_offline=False, faults=plan or FaultPlan(), start_delay_s=2.0,
                         **kw)
    return run_flight(opts)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fault-runs")


@pytest.fixture(scope="module")
def clean(runs: Path) -> dict[str, Any]:
    return fly(runs, "clean")


def bag_counts(bag: Path) -> dict[str, int]:
    """Messages per topic, read by rosbags' AnyReader (raises if the bag is unreadable)."""
    counts: dict[str, int] = {}
    with AnyReader([bag]) as reader:
        for conn, _, _ in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
    return counts


def check_flight(s: dict[str, Any], clean: dict[str, Any],
                 fuel_margin: float = FUEL_MARGIN_REL) -> None:
    """What every fault flight must show: completed, within the energy bounds, fuel close."""
    assert s["final_state_recorded"] and s["steps_flown"] == STEPS
    assert s["min_energy_margin_j"] >= 0.0
    assert abs(s["fuel_burnt_kg"] / clean["fuel_burnt_kg"] - 1.0) <= fuel_margin
    on = s["steps_flown_on"]
    assert on["setpoint"] + on["held"] + on["idle"] == STEPS
    for bag in s.get("bags", [s["bag"]]):
        assert bag_counts(Path(bag))["/aircraft/state"] > 0


def test_clean_flight_is_all_on_setpoints(clean: dict[str, Any]) -> None:
    assert clean["steps_flown_on"] == {"setpoint": STEPS, "held": 0, "idle": 0}
    assert clean["plan_source_counts"] == {"solver": STEPS}
    assert "faults" not in clean and clean["flights_recorded"] == 1


def test_energy_manager_killed_and_restarted(runs: Path, clean: dict[str, Any]) -> None:
    # A longer setpoint timeout leaves the restarted energy manager steps to answer.
    s = fly(runs, "em-restart", FaultPlan.from_options(kills=["energy_manager@2+0.5"],
                                                       delays=[SLOW_STEPS]),
            fault_setpoint_timeout_s=3.0)
    check_flight(s, clean)
    (kill,) = s["faults"]["kills"]
    assert kill["fired"] and kill["killed_at_step"] >= 2 and kill["exit_code"] == -9
    assert kill["restarted_at_s"] > kill["killed_at_s"]
    assert kill["lifecycle"] == "configure, activate"  # brought up again through its services
    assert s["exit_codes"]["energy_manager"] == 0  # the restarted one, stopped at the end
    # The restarted energy manager answered later steps; the step it died in is flown on a held
    # plan or idle, or on its setpoint when the restart answers within the plant's timeout.
    assert s["solves"] > kill["killed_at_step"]


def test_energy_manager_killed_for_good(runs: Path, clean: dict[str, Any]) -> None:
    s = fly(runs, "em-dead", FaultPlan.from_options(kills=["energy_manager@4"],
                                                    delays=[SLOW_STEPS]),
            timeout_policy="battery_idle")
    check_flight(s, clean, FUEL_MARGIN_DEAD_REL)
    (kill,) = s["faults"]["kills"]
    assert kill["fired"] and kill["restarted_at_s"] is None
    assert s["exit_codes"]["energy_manager"] == -9
    # Every step after the kill's flown on the plant's safe default (the energy manager sees
    # state STEP when the probe does, so it may have answered that one before it died).
    assert s["steps_flown_on"]["idle"] >= STEPS - kill["killed_at_step"] - 1
    assert s["solves"] <= kill["killed_at_step"] + 1


def test_recorder_killed_and_restarted(runs: Path, clean: dict[str, Any]) -> None:
    # Slower steps still: the new recorder must be up before the final state.
    plan = FaultPlan.from_options(kills=["recorder@3+0.5"],
                                  delays=["/energy_manager/setpoint=600"])
    s = fly(runs, "rec-restart", plan, fault_setpoint_timeout_s=2.0)
    first, second = (Path(b) for b in s["bags"])
    assert (first.name, second.name) == ("bag", "bag-2")
    (repair,) = s["repairs"]
    assert repair["bag"] == str(first) and "error" not in repair
    # Readable after the repair, and it holds the states up to the kill; the new bag the
    # final state (the flight's end).
    before, after = bag_counts(first), bag_counts(second)
    assert before["/aircraft/state"] >= 3
    assert after["/aircraft/state"] >= 1
    assert s["final_state_recorded"] and s["steps_flown"] == STEPS
    assert s["min_energy_margin_j"] >= 0.0
    assert abs(s["fuel_burnt_kg"] / clean["fuel_burnt_kg"] - 1.0) <= FUEL_MARGIN_REL
    assert s["exit_codes"]["recorder"] == 0


def test_dropped_states_and_delayed_setpoints(runs: Path, clean: dict[str, Any]) -> None:
    plan = FaultPlan.from_options(drops=["/aircraft/state=0.2"],
                                  delays=["/energy_manager/setpoint=50"], seed=1)
    s = fly(runs, "lossy", plan)
    check_flight(s, clean)
    links = {link["topic"]: link for link in s["faults"]["links"]}
    states, setpoints = links["/aircraft/state"], links["/energy_manager/setpoint"]
    assert states["dropped"] >= 1 and states["received"] == states["dropped"] \
        + states["forwarded"]
    assert setpoints["dropped"] == 0 and setpoints["delayed"] == setpoints["forwarded"] >= 1
    # The plant re-sends a state nobody answered, so a dropped one costs a re-send, and the
    # delayed setpoints still arrive within the timeout: every step on the energy manager's.
    assert s["steps_flown_on"]["setpoint"] >= STEPS - 2


def test_plant_killed_and_restarted(runs: Path, clean: dict[str, Any]) -> None:
    plan = FaultPlan.from_options(kills=["plant_sim@4+0.5"], delays=[SLOW_STEPS])
    s = fly(runs, "plant-restart", plan)
    # The restarted plant flew a new flight from step 0, recorded in the same bag, and the
    # summary is of that one: complete, like the clean flight.
    assert s["flights_recorded"] == 2 and s["faults"]["plant_flights_seen"] == 2
    check_flight(s, clean)
    assert s["states_complete"]
    assert s["exit_codes"]["plant_sim"] == 0
