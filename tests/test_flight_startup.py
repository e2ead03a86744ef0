"""The flight command's start-up: the offline reference's solver loaded before the launch (only
when an offline flight follows) and named in the summary's wall-time line."""

from __future__ import annotations

from ros_helpers import import_or_skip

import_or_skip("rclpy")

from hybrid_em_flight.flight import load_offline_solver  # noqa: E402
from hybrid_em_flight.launcher import FlightOptions  # noqa: E402
from hybrid_em_flight.summary import apply_plant_account, format_summary  # noqa: E402

from hybrid_em.params import load_scenario  # noqa: E402
from hybrid_em.studies import closed_loop  # noqa: E402
from hybrid_em.studies.flight_summary import FlightRecord, summarise_flight  # noqa: E402


def test_offline_solver_loaded_only_when_an_offline_flight_follows() -> None:
    assert load_offline_solver(FlightOptions(compare_offline=False)) is None
    assert load_offline_solver(FlightOptions(max_steps=3)) is None  # no offline flight then
    first = load_offline_solver(FlightOptions())  # 0.0 when an earlier test loaded it
    assert first is not None and first >= 0.0
    assert "admm" in closed_loop._LOADED
    assert load_offline_solver(FlightOptions()) == 0.0  # once per process


def _summary(**extra: object) -> dict:
    """A summary of an empty record with the keys format_summary reads (as the flight's)."""
    scenario = load_scenario("paper", sample_interval_s=300.0)
    s = apply_plant_account(summarise_flight(scenario, FlightRecord(), allow_empty=True), None,
                            scenario.aircraft.initial_mass_kg)
    s.update(name="x", architecture="parallel", params_set="paper", sample_interval_s=300.0,
             bag="bag", wall_time_s=5.04, flight_wall_time_s=3.51, ros_domain_id=7,
             lifecycle="configure, activate", ready_before_first_state=True,
             timeline_s={"phases": {}}, **extra)
    return s


def _wall_lines(summary: dict) -> list[str]:
    return [line for line in format_summary(summary).split("\n")
            if line.startswith("  wall time")]


def test_wall_time_line_names_the_solver_load_when_there_is_one() -> None:
    assert _wall_lines(_summary(offline_solver_load_s=0.26)) == [
        "  wall time           5.0 s (flight 3.5 s, offline solver loaded 0.3 s before the "
        "launch), ROS_DOMAIN_ID 7, energy manager configure, activate"]
    assert _wall_lines(_summary()) == [
        "  wall time           5.0 s (flight 3.5 s), ROS_DOMAIN_ID 7, energy manager "
        "configure, activate"]


def test_options_used_above_are_the_defaults_of_a_full_flight() -> None:
    opts = FlightOptions()
    assert opts.compare_offline and opts.max_steps == 0 and opts.solver == "admm"
