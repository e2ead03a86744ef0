"""Reliability of the core (ROS-free): physics the plant cannot break, the energy
manager's plausibility checks and output guard, only feasible iteration-limited plans, mission
consistency between plant and energy manager, and rejection warnings throttled per kind.

Each test flies one failure scenario; its docstring says what the code does in it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hybrid_em.mission import Mission
from hybrid_em.mpc import MpcSettings, ShrinkingHorizonMPC, output_problem
from hybrid_em.params import BatteryParams, ConfigError, PowertrainParams, Scenario
from hybrid_em.plant import PlantSettings, PredictionModelPlant, make_plant
from hybrid_em.plant.consistency import MissionIdentity, reason_key, scenario_fingerprint
from hybrid_em.plant.limits import (
    EXCURSION_BATTERY_POWER,
    EXCURSION_ENERGY_HIGH,
    EXCURSION_ENERGY_LOW,
    LIMIT_BATTERY_EMPTY,
    LIMIT_BATTERY_FULL,
    LIMIT_GAS_TURBINE_MAX,
)
from hybrid_em.plant.stepping import (
    Log,
    Phase,
    PlantStepper,
    PublishState,
    SetpointOrigin,
    SteppingSettings,
)
from hybrid_em.result import PlanSource, SolverStatus
from hybrid_em.session import MpcSession
from hybrid_em.setpoint import Setpoint
from hybrid_em.solvers.admm import AdmmSettings
from hybrid_em.throttle import Throttle

LOCKSTEP = SteppingSettings(start_delay_s=0.0, setpoint_timeout_s=1.0)
TOL_MJ = 1e-6


def _asking(step: int, architecture: str, battery_output_power_mw: float) -> Setpoint:
    return Setpoint(step=step, architecture=architecture, battery_power_mw=0.0,
                    battery_output_power_mw=battery_output_power_mw, gas_turbine_power_mw=0.0,
                    motor_power_mw=0.0, generator_power_mw=0.0, fuel_rate_kg_s=0.0,
                    drive_power_mw=0.0)


def _origin(mission: Mission, flight_id: int) -> SetpointOrigin:
    return SetpointOrigin(mission.delta, scenario_fingerprint(mission.scenario), flight_id)


# ---------------------------------------------------------------------------- plant physics


@pytest.mark.parametrize("physics", ["prediction_model", "point_mass"])
@pytest.mark.parametrize("architecture", ["parallel", "series"])
@pytest.mark.parametrize("request_w", [1e12, -1e9])
def test_impossible_battery_requests_keep_the_energy_physical(
        physics: str, architecture: str, request_w: float) -> None:
    """A 1e12 W request (clipped at U^2/4R alone: 1487.5 -> -441 MJ in one step) and a -1e9 W
    one (7.4 times the battery's capacity if charged in full): the energy stays within
    [0, capacity], what is not delivered is the deficit, and the limits and excursions are
    counted."""
    scenario = Scenario(architecture=architecture, sample_interval_s=300.0)
    plant = make_plant(Mission(scenario), PlantSettings(physics=physics))
    capacity = scenario.battery.capacity_mj
    state = plant.state
    states = []
    while not state.final:
        state = plant.advance(_asking(state.step, architecture, request_w / 1e6))
        states.append(state)
    energies = [s.energy_mj for s in states]
    assert min(energies) >= 0.0 and max(energies) <= capacity
    assert all(s.limits != 0 for s in states)            # every step held back by physics
    assert all(s.battery_deficit_mw * request_w > 0.0 for s in states)
    # Beyond a bound of the controller's: the battery power's, or (charging) E_up.
    assert states[0].excursions & (EXCURSION_BATTERY_POWER | EXCURSION_ENERGY_HIGH)
    assert state.limited_steps == len(states) and state.excursion_steps >= 1
    if request_w > 0:
        assert min(energies) == 0.0                       # emptied, not overdrawn
        assert any(s.limits & LIMIT_BATTERY_EMPTY for s in states)
        assert any(s.excursions & EXCURSION_ENERGY_LOW for s in states)
    else:
        # The charge is what the gas turbine can spare beside the drive, up to the capacity.
        assert any(s.limits & (LIMIT_BATTERY_FULL | LIMIT_GAS_TURBINE_MAX) for s in states)
        assert max(s.gas_turbine_power_mw for s in states) <= \
            scenario.powertrain.gas_turbine_power_bounds_mw[1] + 1e-9


def test_dead_energy_manager_with_hold_last_stops_at_e_low() -> None:
    """With the energy manager dead and hold_last, the held setpoint flown throughout would
    drain the battery to -426 MJ (E_low 350 MJ): it is flown only while it keeps the energy
    above E_low; then the battery idles and the gas turbine flies alone (counted)."""
    mission = Mission(Scenario(sample_interval_s=60.0))
    stepper = PlantStepper(PredictionModelPlant(mission), LOCKSTEP, 0.0, flight_id=7)
    stepper.tick(0.0)
    stepper.receive(0, _asking(0, "parallel", 3.0), 0.1, origin=_origin(mission, 7))
    now = 0.1
    while stepper.phase is not Phase.DONE:
        now += 1.0
        stepper.tick(now)                                  # nobody answers: timeouts
    lo = mission.scenario.battery.energy_bounds_mj[0]
    energies = [s.energy_mj for s in stepper.states]
    assert min(energies) >= lo - TOL_MJ
    assert stepper.stats.held > 0 and stepper.stats.safe_default > 0
    assert stepper.stats.timeouts == mission.n_steps - 1
    assert stepper.summary()["safe_default"] == stepper.stats.safe_default
    # Once at the safe default the battery gives nothing.
    idle = [s for s in stepper.states[1:] if s.battery_power_mw == 0.0]
    assert len(idle) >= stepper.stats.safe_default


# ---------------------------------------------------------------------------- consistency


def test_fingerprint_names_the_mission() -> None:
    base = Scenario()
    assert scenario_fingerprint(base) == scenario_fingerprint(base.replace(name="renamed"))
    others = [base.replace(sample_interval_s=300.0), base.replace(architecture="series"),
              base.replace(battery=BatteryParams(mass_kg=1999.0))]
    prints = {scenario_fingerprint(s) for s in [base, *others]}
    assert len(prints) == 4 and 0 not in prints


def test_plant_at_300_s_and_energy_manager_at_60_s_are_detected() -> None:
    """A plant at delta = 300 s flown by an energy manager at 60 s (unchecked, it flies to the
    end, 1919 kg, without a warning): the energy manager refuses the plant's states (their
    fingerprint, or their time without one) and the plant rejects the manager's setpoints
    loudly (an error, counted), flying the step by its safe default."""
    plant_mission = Mission(Scenario(sample_interval_s=300.0))
    em_mission = Mission(Scenario(sample_interval_s=60.0))
    stepper = PlantStepper(PredictionModelPlant(plant_mission), LOCKSTEP, 0.0, flight_id=9)
    state0 = stepper.tick(0.0)[0].state
    session = MpcSession(ShrinkingHorizonMPC(em_mission))
    refused = session.handle(0, state0.mass_kg, state0.energy_mj, "parallel",
                             fingerprint=stepper.identity.fingerprint, time_s=state0.time_s)
    assert not refused.solved and refused.message.startswith("scenario_fingerprint=")
    assert session.solves == 0 and refused.setpoint is None
    # The energy manager's setpoint, planned at 60 s, reaches the plant.
    answer = MpcSession(ShrinkingHorizonMPC(em_mission)).handle(0, state0.mass_kg,
                                                                state0.energy_mj)
    origin = SetpointOrigin(60.0, scenario_fingerprint(em_mission.scenario), 9)
    actions = stepper.receive(0, answer.setpoint, 0.1, origin=origin)
    errors = [a.text for a in actions if isinstance(a, Log) and a.error]
    assert len(errors) == 1 and "sample_interval=60.0 s" in errors[0]
    assert stepper.stats.mismatched == 1 and stepper.stats.setpoints_applied == 0
    flown = [a.state for a in actions if isinstance(a, PublishState)][0]
    assert flown.battery_power_mw == 0.0                  # the safe default
    # Without a fingerprint, the time of a later state gives the interval away.
    state1 = flown
    by_time = session.handle(1, state1.mass_kg, state1.energy_mj, time_s=state1.time_s)
    assert by_time.message.startswith("time=300.0 s")


def test_states_of_another_mission_are_refused_naming_the_field() -> None:
    identity = MissionIdentity.of(Mission(Scenario(sample_interval_s=300.0)))
    assert identity.state_mismatch(0, 0.0, "parallel", 4, identity.fingerprint) is None
    assert identity.state_mismatch(0, 0.0, n_systems=2).startswith("n_systems=2")
    assert identity.state_mismatch(12).startswith("step=12")
    assert identity.state_mismatch(0, architecture="series").startswith("architecture=")
    assert identity.state_mismatch(0, fingerprint=0) is None      # not given: not checked


def test_a_new_flight_id_starts_a_new_flight() -> None:
    """A restarted plant's new flight is told apart by its flight_id: the energy manager resets
    on a new one (even at the same step), and the plant ignores setpoints of another flight."""
    mission = Mission(Scenario(sample_interval_s=300.0))
    s0 = PredictionModelPlant(mission).state
    session = MpcSession(ShrinkingHorizonMPC(mission))
    session.handle(0, s0.mass_kg, s0.energy_mj, flight_id=1)
    assert session.handle(0, s0.mass_kg, s0.energy_mj, flight_id=1).repeated
    again = session.handle(0, s0.mass_kg, s0.energy_mj, flight_id=2)
    assert not again.repeated and session.solves == 2
    stepper = PlantStepper(PredictionModelPlant(mission), LOCKSTEP, 0.0, flight_id=5)
    stepper.tick(0.0)
    actions = stepper.receive(0, again.setpoint, 0.1, origin=_origin(mission, 4))
    assert stepper.stats.ignored == 1 and stepper.state.step == 0
    assert "flight_id=0x00000004" in actions[0].text
    stepper.receive(0, again.setpoint, 0.2, origin=_origin(mission, 5))
    assert stepper.stats.setpoints_applied == 1 and stepper.state.step == 1


# ---------------------------------------------------------------------------- plausibility


@pytest.fixture(scope="module")
def mission() -> Mission:
    return Mission(Scenario(sample_interval_s=300.0))


@pytest.mark.parametrize("changes, field", [
    ({"mass_kg": 1e157}, "mass_kg"),
    ({"mass_kg": 1.0}, "mass_kg"),
    ({"mass_kg": 37000.0}, "mass_kg"),                    # below the empty mass (38 000 kg)
    ({"fuel_mass_kg": -1.0}, "fuel_mass_kg"),
    ({"fuel_mass_kg": 4500.0}, "fuel_mass_kg"),
    ({"energy_mj": 1800.0}, "energy_mj"),                 # above the capacity (1750 MJ)
    ({"energy_mj": -1.0}, "energy_mj"),
])
def test_implausible_states_are_refused_before_any_solve(mission: Mission, changes: dict,
                                                         field: str) -> None:
    """A mass of 1e157 kg (it would overflow the program's checks into an INACCURATE plan with
    inf and NaN in it), 1 kg or a mass below the empty mass, a negative fuel mass and an energy
    above the capacity (INFEASIBLE if solved): each is refused, naming the field, and no solve
    is made."""
    s0 = PredictionModelPlant(mission).state
    state = {"mass_kg": s0.mass_kg, "energy_mj": s0.energy_mj, "fuel_mass_kg": s0.fuel_mass_kg,
             **changes}
    session = MpcSession(ShrinkingHorizonMPC(mission))
    answer = session.handle(0, state["mass_kg"], state["energy_mj"],
                            fuel_mass_kg=state["fuel_mass_kg"])
    assert not answer.solved and answer.message.startswith(f"{field}=")
    assert answer.status is SolverStatus.ERROR and session.solves == 0
    assert answer.setpoint is None and answer.kind == f"refused:{field}"


def test_take_off_with_sensor_noise_is_plausible(mission: Mission) -> None:
    s0 = PredictionModelPlant(mission).state
    answer = MpcSession(ShrinkingHorizonMPC(mission)).handle(
        0, s0.mass_kg + 15.0, s0.energy_mj, fuel_mass_kg=s0.fuel_mass_kg + 15.0)
    assert answer.solved and answer.source is PlanSource.SOLVER


def test_an_implausible_state_holds_a_finite_plan(mission: Mission) -> None:
    """A 1e157 kg state is refused, and later rejected states hold the last valid (finite)
    plan, never a non-finite plan of that state."""
    plant = PredictionModelPlant(mission)
    session = MpcSession(ShrinkingHorizonMPC(mission))
    s0 = plant.state
    s1 = plant.advance(session.handle(0, s0.mass_kg, s0.energy_mj).setpoint)
    for step in (1, 2):
        held = session.handle(step, 1e157, s1.energy_mj)
        assert held.source is PlanSource.HELD and held.setpoint is not None
        assert all(math.isfinite(v) for v in dataclasses.astuple(held.setpoint)[2:8])


# ---------------------------------------------------------------------------- output guard


def test_non_finite_plan_is_never_published(mission: Mission, monkeypatch) -> None:  # noqa: ANN001
    """A plan with gas_turbine_power=inf and fuel_rate=nan is never published: the
    output guard replaces it by the safe default (battery idle, status ERROR, source IDLE, the
    guard's reason), and it is not held later."""
    mpc = ShrinkingHorizonMPC(mission)
    solve = mpc._solve

    def poisoned(program, k, deadline):  # noqa: ANN001, ANN202
        good = solve(program, k, deadline)
        return dataclasses.replace(good, fuel_rate_kg_s=np.full(good.horizon, math.nan),
                                   gas_turbine_power_mw=np.full(good.horizon, math.inf))

    monkeypatch.setattr(mpc, "_solve", poisoned)
    session = MpcSession(mpc)
    s0 = PredictionModelPlant(mission).state
    answer = session.handle(0, s0.mass_kg, s0.energy_mj)
    assert answer.status is SolverStatus.ERROR and answer.source is PlanSource.IDLE
    assert "output guard: fuel_rate_kg_s[0]=nan" in answer.message
    assert "output guard" in answer.reason and answer.kind == "guard:fuel_rate_kg_s[0]"
    program = mission.program_at(0, s0.mass_kg, s0.energy_mj)
    assert output_problem(program, answer.plan) is None
    assert answer.setpoint.battery_power_mw == pytest.approx(0.0)
    assert mpc.plan_for(1) is None                        # nothing to hold


def _weak_scenario() -> Scenario:
    """A weak powertrain: a 2 MW gas turbine and an 800 kg battery."""
    return Scenario(battery=BatteryParams(mass_kg=800.0),
                    powertrain=PowertrainParams(gas_turbine_power_bounds_mw=(0.0, 2.0)))


def test_iteration_limited_plan_breaking_a_bound_is_not_applied() -> None:
    """With max_iterations=50 and no fallback, an iteration-limited plan that breaks the
    fuel-rate bound (by 0.070 kg/s) is not applied as the solver's: the safe default is tried,
    and since the gas turbine alone cannot fly that climb either, nothing is published (the
    plant's own safe default flies the step)."""
    mission = Mission(_weak_scenario())
    settings = MpcSettings(admm=AdmmSettings(max_iterations=50), fallback_solver="none")
    mpc = ShrinkingHorizonMPC(mission, settings)
    s0 = PredictionModelPlant(mission).state
    decision = mpc.step(0, s0.mass_kg, s0.energy_mj)
    assert decision.primary.status is SolverStatus.MAX_ITERATIONS
    assert decision.source is not PlanSource.SOLVER
    assert "its repaired plan is not applied (breaks a bound" in decision.fallback_reason
    assert "fuel rate above its bound" in decision.fallback_reason
    assert decision.withheld
    answer = MpcSession(ShrinkingHorizonMPC(mission, settings)).handle(
        0, s0.mass_kg, s0.energy_mj)
    assert answer.setpoint is None and answer.status is SolverStatus.ERROR
    assert "output guard" in answer.message


def test_feasible_iteration_limited_plan_is_still_used() -> None:
    mission = Mission(Scenario(sample_interval_s=300.0))
    settings = MpcSettings(admm=AdmmSettings(max_iterations=40, check_interval=10),
                           fallback_solver="none")
    s0 = PredictionModelPlant(mission).state
    decision = ShrinkingHorizonMPC(mission, settings).step(0, s0.mass_kg, s0.energy_mj)
    if decision.primary.status is SolverStatus.MAX_ITERATIONS:
        assert decision.source is PlanSource.SOLVER and not decision.guard


def test_energy_reserve_above_the_usable_energy_is_refused(mission: Mission) -> None:
    """An energy_reserve above E_up - E_low is refused, not accepted silently."""
    usable = np.diff(mission.scenario.battery.energy_bounds_mj)[0]
    with pytest.raises(ConfigError, match=r"mpc\.energy_reserve_mj=.*usable energy"):
        ShrinkingHorizonMPC(mission, MpcSettings(energy_reserve_mj=usable + 1.0))
    session = MpcSession(ShrinkingHorizonMPC(mission))
    with pytest.raises(ConfigError, match="energy_reserve_mj"):
        session.update_settings(MpcSettings(energy_reserve_mj=usable + 1.0))
    ShrinkingHorizonMPC(mission, MpcSettings(energy_reserve_mj=usable))


# ---------------------------------------------------------------------------- logging


def test_a_second_kind_of_rejection_is_logged_at_once() -> None:
    """Rejection warnings are throttled per kind (the field the reason names), not per call
    site: a second kind within 2 s is logged at once."""
    mission = Mission(Scenario(sample_interval_s=300.0))
    stepper = PlantStepper(PredictionModelPlant(mission), LOCKSTEP, 0.0, flight_id=3)
    stepper.tick(0.0)
    first = stepper.receive(0, None, 0.1, error="PowerSplitSetpoint.fuel_rate=nan: must be "
                            "finite")
    second = stepper.receive(1, _asking(1, "series", 1.0), 0.2)
    third = stepper.receive(2, None, 0.3, error="PowerSplitSetpoint.fuel_rate=inf: must be "
                            "finite")
    fourth = stepper.receive(3, None, 3.0, error="PowerSplitSetpoint.fuel_rate=inf: x")
    texts = [[a.text for a in out if isinstance(a, Log)] for out in (first, second, third,
                                                                     fourth)]
    assert len(texts[0]) == 1 and "fuel_rate=nan" in texts[0][0]
    assert len(texts[1]) == 1 and "architecture='series'" in texts[1][0]
    assert texts[2] == []                                 # the same kind again within 2 s
    assert len(texts[3]) == 1 and "(1 more of this kind held back)" in texts[3][0]
    assert stepper.stats.rejected == 4


def test_reason_keys_and_throttle() -> None:
    assert reason_key("rejected AircraftState at step 3: AircraftState.mass=nan: x") == \
        "AircraftState.mass"
    assert reason_key("mass_kg=1e+157: must lie within") == "mass_kg"
    assert reason_key("no setpoint decoded") == ""
    throttle = Throttle(2.0)
    assert throttle.allow("a", 0.0) == "" and throttle.allow("b", 0.5) == ""
    assert throttle.allow("a", 1.0) is None and throttle.allow("a", 2.0) == \
        " (1 more of this kind held back)"
