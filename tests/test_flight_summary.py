"""The summary of a recorded flight, from synthetic messages (no DDS, no bag): latency
percentiles, step de-duplication, margins from the core's one margin function."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from hybrid_em.mission import Mission
from hybrid_em.params import load_scenario
from hybrid_em.studies.closed_loop import fly
from hybrid_em.studies.flight_summary import (
    FlightRecord,
    FlightRecordError,
    Percentiles,
    Received,
    first_by_step,
    latencies_s,
    summarise_flight,
)
from hybrid_em.studies.margins import FlownStep, flight_margins, power_margin_mw

MS = 1_000_000  # ns


def state(step: int, *, final: bool = False, mass: float = 0.0, energy_j: float = 0.0,
          battery_power_w: float = 0.0, time_s: float = 0.0) -> SimpleNamespace:
    return SimpleNamespace(step=step, final=final, mass=mass, battery_energy=energy_j,
                           battery_power=battery_power_w, time=time_s)


def setpoint(step: int, battery_power_w: float = 0.0) -> SimpleNamespace:
    return SimpleNamespace(step=step, battery_power=battery_power_w)


def diag(step: int, iterations: int = 10, solve_time: float = 0.001) -> SimpleNamespace:
    return SimpleNamespace(step=step, iterations=iterations, solve_time=solve_time,
                           fallback=False, status=0, source=0)


def test_latency_uses_the_first_copy_of_each_state_and_setpoint() -> None:
    states = [Received(0, state(0)), Received(1000 * MS, state(0)),  # re-sent copy
              Received(2000 * MS, state(1)), Received(3000 * MS, state(2)),
              Received(4000 * MS, state(3, final=True))]
    setpoints = [Received(10 * MS, setpoint(0)), Received(1005 * MS, setpoint(0)),
                 Received(2002 * MS, setpoint(1)), Received(3040 * MS, setpoint(2))]
    assert latencies_s(states, setpoints) == pytest.approx([0.010, 0.002, 0.040])
    # Steps are keyed by the earliest receive time, whatever the order they are listed in.
    assert first_by_step(reversed(states))[0].receive_ns == 0
    # A step never answered is left out, not counted as zero.
    assert latencies_s(states, setpoints[:1]) == pytest.approx([0.010])


def test_percentiles() -> None:
    p = Percentiles.of([0.004, 0.001, 0.003, 0.002, 0.100])
    assert (p.count, p.p50_s, p.max_s) == (5, pytest.approx(0.003), pytest.approx(0.100))
    assert p.p90_s == pytest.approx(float(np.percentile([1, 2, 3, 4, 100], 90)) / 1000)
    assert p.as_ms() == {"count": 5, "p50_ms": pytest.approx(3.0),
                         "p90_ms": pytest.approx(p.p90_s * 1e3), "max_ms": pytest.approx(100.0)}
    empty = Percentiles.of([])
    assert empty.count == 0 and math.isnan(empty.p50_s)
    assert empty.as_ms() == {"count": 0, "p50_ms": None, "p90_ms": None, "max_ms": None}


def _flown_record(scenario, n_steps: int, *, energy_shift_j: float = 0.0,
                  power_shift_w: float = 0.0) -> tuple[FlightRecord, object]:
    """A record built from the offline closed loop's first steps (1 ms per answer)."""
    result = fly(scenario, "admm")
    record = FlightRecord(message_counts={"/aircraft/state": n_steps + 1}, size_bytes=123)
    t = 0
    for rec in result.steps[:n_steps]:
        k = rec.step
        prev_power = result.steps[k - 1].battery_power_mw * 1e6 if k > 0 else 0.0
        record.states.append(Received(t, state(k, mass=rec.mass_kg,
                                                energy_j=rec.energy_mj * 1e6 + energy_shift_j,
                                                battery_power_w=prev_power + power_shift_w,
                                                time_s=rec.time_s)))
        record.setpoints.append(Received(t + (k + 1) * MS, setpoint(k)))
        record.diagnostics.append(Received(t + (k + 1) * MS, diag(k, iterations=k + 1)))
        t += 100 * MS
    last = result.steps[n_steps - 1]
    if n_steps < len(result.steps):
        nxt = result.steps[n_steps]
        end_mass, end_energy = nxt.mass_kg, nxt.energy_mj
    else:
        end_mass, end_energy = result.final_state.mass_kg, result.final_state.energy_mj
    record.states.append(Received(t, state(n_steps, final=True, mass=end_mass,
                                           energy_j=end_energy * 1e6 + energy_shift_j,
                                           battery_power_w=last.battery_power_mw * 1e6
                                           + power_shift_w, time_s=0.0)))
    return record, result


def test_summary_of_a_whole_flight_matches_the_offline_closed_loop() -> None:
    scenario = load_scenario("paper", sample_interval_s=600.0)
    n = Mission(scenario).n_steps
    record, result = _flown_record(scenario, n)
    s = summarise_flight(scenario, record)
    assert s["steps_flown"] == n and s["final_state_recorded"] and s["states_complete"]
    assert s["fuel_burnt_kg"] == pytest.approx(result.fuel_kg, rel=1e-12)
    assert s["min_energy_margin_mj"] == pytest.approx(result.min_energy_margin_mj, abs=1e-9)
    assert s["min_battery_power_margin_mw"] == pytest.approx(result.min_power_margin_mw,
                                                             abs=1e-9)
    assert s["solves"] == n and s["solver_iterations_total"] == n * (n + 1) // 2
    assert s["latency_state_to_setpoint"]["count"] == n
    assert s["latency_state_to_setpoint"]["max_ms"] == pytest.approx(n)
    assert s["latency_state_to_setpoint"]["p50_ms"] == pytest.approx(np.median(
        np.arange(1, n + 1)))
    assert s["message_counts"] == {"/aircraft/state": n + 1} and s["bag_size_bytes"] == 123


def test_answers_taken_before_their_state_count_when_marked_with_the_flight() -> None:
    """The recorder's readers are independent: under load it may take a step's setpoint and
    diagnostics before the state they answer. Marked with the flight's id they are the
    flight's (every solve counted); a setpoint taken before its state has a latency below 0."""
    scenario = load_scenario("paper", sample_interval_s=600.0)
    n = Mission(scenario).n_steps
    record, _ = _flown_record(scenario, n)
    for r in (*record.states, *record.setpoints, *record.diagnostics):
        r.msg.flight_id = 7
    # Step 0's answers taken 1 ms before state 0; another flight's answer is not this one's.
    record.setpoints[0] = Received(-MS, record.setpoints[0].msg)
    record.diagnostics[0] = Received(-MS, record.diagnostics[0].msg)
    stray = diag(1, iterations=1000)
    stray.flight_id = 8
    record.diagnostics.append(Received(50 * MS, stray))
    s = summarise_flight(scenario, record)
    assert s["solves"] == n and s["solver_iterations_total"] == n * (n + 1) // 2
    assert s["latency_state_to_setpoint"]["count"] == n
    # Unmarked (flight_id 0), what came before the first state is taken for another flight's
    # (a restarted plant's): step 0's diagnostics is left out.
    for r in (*record.states, *record.setpoints, *record.diagnostics):
        r.msg.flight_id = 0
    assert summarise_flight(scenario, record)["solves"] == n - 1


def test_margins_go_negative_on_a_violated_bound() -> None:
    scenario = load_scenario("paper", sample_interval_s=600.0)
    lo_mj, up_mj = scenario.battery.energy_bounds_mj
    # Every energy moved below E_low by at least 5 MJ.
    record, _ = _flown_record(scenario, 3, energy_shift_j=-(up_mj - lo_mj + 5.0) * 1e6)
    s = summarise_flight(scenario, record)
    assert s["steps_flown"] == 3 and s["final_state_recorded"]
    assert s["min_energy_margin_mj"] <= -5.0
    # A battery power far above every bound violates the power margin by about that much.
    record, _ = _flown_record(scenario, 3, power_shift_w=1e9)
    assert summarise_flight(scenario, record)["min_battery_power_margin_mw"] < -900.0


def test_flight_margins_is_the_closed_loops_definition() -> None:
    scenario = load_scenario("paper", sample_interval_s=300.0)
    mission = Mission(scenario)
    result = fly(scenario, "admm")
    steps = [FlownStep(r.step, r.mass_kg, r.energy_mj, r.battery_power_mw) for r in result.steps]
    energies = [r.energy_mj for r in result.steps] + [result.final_state.energy_mj]
    m = flight_margins(mission, energies, steps)
    assert m.min_energy_margin_mj == pytest.approx(result.min_energy_margin_mj, abs=1e-9)
    assert m.min_power_margin_mw == pytest.approx(result.min_power_margin_mw, abs=1e-9)
    # One step by hand: the distance to the nearer bound of that step's program.
    b = mission.program_at(0, steps[0].mass_kg, steps[0].energy_mj).bounds
    pb = steps[0].battery_power_mw
    assert power_margin_mw(mission, steps[0]) == pytest.approx(
        min(pb - b.battery_power_low_mw[0], b.battery_power_up_mw[0] - pb))
    assert flight_margins(mission, [], []).min_power_margin_mw == math.inf


def test_nothing_recorded_is_an_error() -> None:
    with pytest.raises(FlightRecordError, match="no AircraftState"):
        summarise_flight(load_scenario("paper"), FlightRecord())
