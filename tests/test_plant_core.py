"""Plant physics (ROS-free): settings, the factory, the point-mass plant and sensor noise."""

from __future__ import annotations

import dataclasses
import itertools
import subprocess
import sys

import numpy as np
import pytest

from hybrid_em import battery
from hybrid_em.mission import Mission
from hybrid_em.params import ConfigError, Scenario, load_scenario
from hybrid_em.plant import (
    MeasuredPlant,
    PlantSettings,
    PlantState,
    PredictionModelPlant,
    make_plant,
    step_inputs,
)
from hybrid_em.plant.limits import LIMIT_BATTERY_EMPTY, LIMIT_MOTOR_RATING
from hybrid_em.plant.point_mass import GuidanceReference, PointMassPlant
from hybrid_em.setpoint import Setpoint
from hybrid_em.solvers.baselines import cdcs_plan

POINT_MASS = PlantSettings(physics="point_mass")


def _scenario(architecture: str = "parallel", **changes: object) -> Scenario:
    return load_scenario("paper", architecture=architecture).replace(**changes)


def _fly_cdcs(plant) -> tuple[PlantState, list[Setpoint], list[PlantState]]:  # noqa: ANN001
    """Closed loop with the CDCS planner on the plant's measured states."""
    state = plant.reset()
    setpoints, states = [], [state]
    while not state.final:
        program = plant.mission.program_at(state.step, state.mass_kg, state.energy_mj)
        setpoint = Setpoint.from_result(cdcs_plan(program), state.step)
        setpoints.append(setpoint)
        state = plant.advance(setpoint)
        states.append(state)
    return state, setpoints, states


def _replay(plant, setpoints: list[Setpoint | None]) -> list[PlantState]:  # noqa: ANN001
    states = [plant.reset()]
    for setpoint in setpoints:
        states.append(plant.advance(setpoint))
    return states


def _asking(step: int, architecture: str, battery_output_power_mw: float) -> Setpoint:
    """A setpoint asking for a battery output power (the other fields do not matter here)."""
    return Setpoint(step=step, architecture=architecture, battery_power_mw=0.0,
                    battery_output_power_mw=battery_output_power_mw, gas_turbine_power_mw=0.0,
                    motor_power_mw=0.0, generator_power_mw=0.0, fuel_rate_kg_s=0.0,
                    drive_power_mw=0.0)


def _fuel(scenario: Scenario, state: PlantState) -> float:
    return scenario.aircraft.initial_mass_kg - state.mass_kg


@pytest.fixture(scope="module", params=["parallel", "series"])
def nominal(request: pytest.FixtureRequest) -> tuple[Scenario, list[Setpoint], float]:
    """The paper's mission flown with CDCS on the prediction model: setpoints and fuel."""
    scenario = _scenario(request.param)
    final, setpoints, _ = _fly_cdcs(PredictionModelPlant(Mission(scenario)))
    return scenario, setpoints, _fuel(scenario, final)


# ---------------------------------------------------------------------------- settings, factory


@pytest.mark.parametrize("changes, field", [
    ({"physics": "rigid_body"}, "physics"),
    ({"physics": "point_mass", "integration_step_s": 0.0}, "integration_step_s"),
    ({"physics": "point_mass", "integration_step_s": float("nan")}, "integration_step_s"),
    ({"physics": "point_mass", "atmosphere": "us_standard"}, "atmosphere"),
    ({"physics": "point_mass", "thrust_term": 1}, "thrust_term"),
    ({"physics": "point_mass", "drag_error": -1.0}, "drag_error"),
    ({"physics": "point_mass", "drag_error": float("inf")}, "drag_error"),
    ({"physics": "point_mass", "fuel_map_error": 1.5}, "fuel_map_error"),
    ({"mass_noise_std_kg": -1.0}, "mass_noise_std_kg"),
    ({"energy_noise_std_mj": float("nan")}, "energy_noise_std_mj"),
    ({"seed": -3}, "seed"),
    ({"seed": 1.5}, "seed"),
    ({"physics": "point_mass", "speed_gain_per_s": 0.0}, "speed_gain_per_s"),
    ({"physics": "point_mass", "integration_step_s": 6.0}, "path_angle_gain_per_s"),
    ({"drag_error": 0.03}, "drag_error"),          # mismatch needs the point-mass physics
    ({"atmosphere": "isa"}, "atmosphere"),
    ({"thrust_term": True}, "thrust_term"),
    ({"fuel_map_error": 0.03}, "fuel_map_error"),
])
def test_bad_settings_are_rejected_naming_the_field(changes: dict, field: str) -> None:
    with pytest.raises(ValueError, match=rf"plant\.{field}=") as info:
        PlantSettings(**changes)
    assert isinstance(info.value, ConfigError)


def test_factory_builds_each_physics() -> None:
    mission = Mission(_scenario())
    assert type(make_plant(mission)) is PredictionModelPlant
    assert type(make_plant(mission, PlantSettings(mass_noise_std_kg=1.0))) is MeasuredPlant
    assert type(make_plant(mission, POINT_MASS)) is PointMassPlant
    with pytest.raises(ValueError, match="physics"):
        PointMassPlant(mission, PlantSettings())
    noisy = make_plant(mission, dataclasses.replace(POINT_MASS, energy_noise_std_mj=1.0))
    assert type(noisy) is MeasuredPlant and type(noisy.plant) is PointMassPlant
    with pytest.raises(ValueError, match="noise"):   # the noise is make_plant's, not the physics'
        PointMassPlant(mission, dataclasses.replace(POINT_MASS, mass_noise_std_kg=1.0))


@pytest.mark.parametrize("module", ["state", "settings", "inputs", "noise", "prediction",
                                    "point_mass", "stepping"])
def test_each_plant_module_imports_on_its_own(module: str) -> None:
    """No import cycles: every module of the package can be the first one imported."""
    done = subprocess.run([sys.executable, "-c", f"import hybrid_em.plant.{module}"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize("physics", ["prediction_model", "point_mass"])
def test_noise_free_plants_report_their_true_state(physics: str) -> None:
    plant = make_plant(Mission(_scenario(sample_interval_s=300.0)),
                       PlantSettings(physics=physics))
    assert plant.true_state is plant.state
    plant.advance(None)
    assert plant.true_state is plant.state and plant.state.step == 1


@pytest.mark.parametrize("architecture", ["parallel", "series"])
def test_step_inputs_clip_and_idle(architecture: str) -> None:
    """The held inputs of a step: P_c held within its physical limits (here the motor's rating
    in parallel; in series the energy held, which over 60 s allows less than U^2/4R),
    P_b = g(P_c), h^-1(P_c) in parallel."""
    mission = Mission(_scenario(architecture, sample_interval_s=60.0))
    program = mission.program
    u, r = program.voltage_v, program.resistance_ohm
    k = 3
    state = dataclasses.replace(PredictionModelPlant(mission).state, step=k)
    k0, k1, k2 = (float(np.asarray(c)[k]) for c in (program.motor_map.c0, program.motor_map.c1,
                                                     program.motor_map.c2))
    pc_max = battery.max_output_power_mw(u, r)
    huge = step_inputs(mission, state, _asking(k, architecture, 10.0 * pc_max))
    emptied = float(battery.output_power_mw(state.energy_mj / 60.0, u, r))
    assert emptied < pc_max
    held_at = k0 + 5.0 * k1 + 25.0 * k2 if architecture == "parallel" else emptied
    assert huge.battery_output_power_mw == pytest.approx(held_at, rel=1e-12)
    assert huge.limits == (LIMIT_MOTOR_RATING if architecture == "parallel"
                           else LIMIT_BATTERY_EMPTY)
    assert huge.battery_deficit_mw == pytest.approx(10.0 * pc_max - held_at)
    assert huge.battery_power_mw == pytest.approx(float(battery.chemical_power_mw(held_at, u, r)))
    held = step_inputs(mission, state, _asking(k, architecture, 0.8))
    assert held.battery_power_mw == pytest.approx(float(battery.chemical_power_mw(0.8, u, r)))
    assert held.motor_coefficients == (k0, k1, k2)
    assert held.fuel_rate_low_kg_s == float(program.bounds.fuel_rate_low_kg_s[k])
    assert held.limits == 0 and held.battery_deficit_mw == 0.0
    idle = step_inputs(mission, state, None)
    if architecture == "parallel":
        # h(P_em) = P_c: the motor's shaft power for the battery's output; idle: P_em = 0.
        assert held.motor_map(held.motor_power_mw) == pytest.approx(0.8, rel=1e-12)
        assert idle.battery_output_power_mw == k0 and idle.motor_power_mw == pytest.approx(0.0)
    else:
        assert held.motor_power_mw == 0.0 and idle.battery_output_power_mw == 0.0
    assert idle.demand_mw(-1.0) == (0.0 if idle.floored else -1.0)


def test_measured_plant_continues_from_a_true_state() -> None:
    mission = Mission(_scenario(sample_interval_s=300.0))
    clean = make_plant(mission)
    clean.advance(None)
    noisy = make_plant(mission, PlantSettings(mass_noise_std_kg=5.0, seed=1))
    noisy.with_state(clean.state)
    assert noisy.true_state == clean.state and noisy.state.mass_kg != clean.state.mass_kg
    assert noisy.advance(None).step == 2 and noisy.true_state == clean.advance(None)


def test_perfect_model_plant_reproduces_the_offline_closed_loop() -> None:
    """make_plant's default is the prediction model: fly() with it equals fly() bit for bit."""
    from hybrid_em.studies.closed_loop import fly

    scenario = _scenario(sample_interval_s=300.0)
    reference = fly(scenario, "cdcs")
    flown = fly(scenario, "cdcs", plant=make_plant(Mission(scenario), PlantSettings()))
    assert flown.final_state == reference.final_state
    untimed = lambda result: [{**r, "solve_time_s": 0.0} for r in result.records()]  # noqa: E731
    assert untimed(flown) == untimed(reference)


# ---------------------------------------------------------------------------- point-mass physics


def test_guidance_reference_equals_the_flight_profile() -> None:
    mission = Mission(_scenario())
    t = np.linspace(0.0, mission.scenario.flight_plan.duration_s, 721)
    ref = GuidanceReference(mission.flight_profile).sample(t)
    np.testing.assert_allclose(ref.airspeed_m_s, mission.flight_profile.airspeed_m_s(t),
                               rtol=1e-14)
    np.testing.assert_allclose(ref.altitude_m, mission.flight_profile.altitude_m(t), atol=1e-9)
    # gamma's rate is the derivative of gamma (central differences, away from the knots).
    h = 1e-3
    tm = np.array([250.0, 700.0, 1500.0, 2600.0, 3300.0])
    up, dn = (GuidanceReference(mission.flight_profile).sample(tm + s * h)
              for s in (1.0, -1.0))
    rate = GuidanceReference(mission.flight_profile).sample(tm).flight_path_angle_rate_rad_s
    np.testing.assert_allclose(rate, (up.flight_path_angle_rad - dn.flight_path_angle_rad)
                               / (2 * h), rtol=1e-5, atol=1e-10)


def test_point_mass_tracks_the_guidance(nominal: tuple[Scenario, list[Setpoint], float]) -> None:
    scenario, setpoints, _ = nominal
    plant = PointMassPlant(Mission(scenario), POINT_MASS)
    states = _replay(plant, setpoints)
    speed_error, path_error = plant.max_tracking_error
    assert speed_error < 1e-4           # m/s, over every sub-step of the mission
    assert path_error < 1e-4            # rad
    profile = plant.mission.flight_profile
    t = np.array([s.time_s for s in states])
    np.testing.assert_allclose([s.airspeed_m_s for s in states], profile.airspeed_m_s(t),
                               atol=1e-4)
    np.testing.assert_allclose([s.altitude_m for s in states], profile.altitude_m(t), atol=0.5)
    assert states[-1].final and not any(s.final for s in states[:-1])
    assert [s.step for s in states] == list(range(len(states)))
    assert max(s.demand_shortfall_mw for s in states) == 0.0


def test_point_mass_fuel_is_close_to_the_prediction_model(
        nominal: tuple[Scenario, list[Setpoint], float]) -> None:
    """Same setpoints, continuous physics: the prediction model's discretisation costs little."""
    scenario, setpoints, predicted = nominal
    final = _replay(PointMassPlant(Mission(scenario), POINT_MASS), setpoints)[-1]
    assert _fuel(scenario, final) == pytest.approx(predicted, rel=5e-3)
    # The battery energy follows from the held setpoints alone: the same in both plants.
    reference = _replay(PredictionModelPlant(Mission(scenario)), setpoints)[-1]
    assert final.energy_mj == pytest.approx(reference.energy_mj, rel=1e-12)


def test_point_mass_closed_loop_and_step_averages() -> None:
    scenario = _scenario()
    final, _, states = _fly_cdcs(PointMassPlant(Mission(scenario), POINT_MASS))
    for prev, nxt in itertools.pairwise(states):
        delta = nxt.time_s - prev.time_s
        assert delta == pytest.approx(scenario.sample_interval_s)
        # Step averages: fuel rate from the mass burnt, energy from the battery power.
        burnt = prev.mass_kg - nxt.mass_kg
        assert nxt.fuel_rate_kg_s == pytest.approx(
            burnt / (scenario.aircraft.n_systems * delta), rel=1e-12)
        assert prev.fuel_mass_kg - nxt.fuel_mass_kg == pytest.approx(burnt, rel=1e-12)
        assert prev.energy_mj - nxt.energy_mj == pytest.approx(delta * nxt.battery_power_mw)
        if nxt.gas_turbine_power_mw > 0.3:  # turbine never at its floor: P_drv = P_gt + P_em
            assert nxt.gas_turbine_power_mw + nxt.motor_power_mw == pytest.approx(
                nxt.drive_power_mw, rel=1e-9)
    assert final.final
    with pytest.raises(RuntimeError, match="mission is over"):
        PointMassPlant(Mission(scenario), POINT_MASS).with_state(final).advance(None)


def test_integration_step_converges() -> None:
    scenario = _scenario(sample_interval_s=300.0)
    setpoints = _fly_cdcs(PredictionModelPlant(Mission(scenario)))[1]
    fuels = [_fuel(scenario, _replay(PointMassPlant(Mission(scenario), dataclasses.replace(
        POINT_MASS, integration_step_s=dt)), setpoints)[-1]) for dt in (4.0, 1.0, 0.25)]
    assert fuels[1] == pytest.approx(fuels[2], abs=1e-3)
    assert fuels[0] == pytest.approx(fuels[2], abs=0.05)   # 300 s in 75 sub-steps


@pytest.mark.parametrize("changes, sign", [
    ({"drag_error": 0.03}, +1), ({"drag_error": -0.03}, -1),
    ({"fuel_map_error": 0.03}, +1), ({"fuel_map_error": -0.03}, -1),
    ({"thrust_term": True}, -1),        # T sin(alpha) carries some weight: less lift, less drag
])
def test_mismatch_changes_fuel_in_the_expected_direction(
        nominal: tuple[Scenario, list[Setpoint], float], changes: dict, sign: int) -> None:
    scenario, setpoints, _ = nominal
    base = _fuel(scenario, _replay(PointMassPlant(Mission(scenario), POINT_MASS), setpoints)[-1])
    plant = PointMassPlant(Mission(scenario), dataclasses.replace(POINT_MASS, **changes))
    fuel = _fuel(scenario, _replay(plant, setpoints)[-1])
    assert sign * (fuel - base) > 0.002 * base
    assert abs(fuel - base) < 0.05 * base
    if "fuel_map_error" in changes:
        # A 3 % richer map burns a little less than 3 % more: the aircraft gets lighter faster.
        assert 0.02 < abs(fuel / base - 1.0) < 0.03


def test_isa_atmosphere_is_a_mismatch_the_prediction_model_can_describe() -> None:
    """Flying the faithful ISA changes the fuel as a prediction model with ISA predicts."""
    scenario = _scenario()
    isa = scenario.replace(options=dataclasses.replace(scenario.options, atmosphere="isa"))
    setpoints = _fly_cdcs(PredictionModelPlant(Mission(scenario)))[1]
    nominal = _fuel(scenario, _replay(PointMassPlant(Mission(scenario), POINT_MASS),
                                      setpoints)[-1])
    override = PointMassPlant(Mission(scenario), dataclasses.replace(POINT_MASS,
                                                                     atmosphere="isa"))
    mismatched = _fuel(scenario, _replay(override, setpoints)[-1])
    predicted_isa = _fuel(isa, _replay(PredictionModelPlant(Mission(isa)), setpoints)[-1])
    assert mismatched < nominal - 0.005 * nominal          # denser low-level air: less drag
    assert predicted_isa < _fuel(scenario, _replay(PredictionModelPlant(Mission(scenario)),
                                                   setpoints)[-1])
    assert mismatched == pytest.approx(predicted_isa, rel=5e-3)
    assert override.alpha_excursion_s == 0.0               # ISA keeps alpha within its range
    # The scenario's own ISA and the override are the same physics.
    own = PointMassPlant(Mission(isa), POINT_MASS)
    assert _fuel(isa, _replay(own, setpoints)[-1]) == pytest.approx(mismatched, rel=1e-12)


def test_gas_turbine_saturation_slows_the_aircraft() -> None:
    """Without battery help a 3 MW gas turbine cannot fly the climb: the plant says so."""
    scenario = _scenario(sample_interval_s=300.0)
    pt = dataclasses.replace(scenario.powertrain, gas_turbine_power_bounds_mw=(0.0, 3.0))
    scenario = scenario.replace(powertrain=pt)
    plant = PointMassPlant(Mission(scenario), POINT_MASS)
    states = _replay(plant, [None] * 4)
    assert max(s.demand_shortfall_mw for s in states) > 0.0
    assert max(s.gas_turbine_power_mw for s in states) <= 3.0 + 1e-12
    assert plant.max_tracking_error[0] > 0.1                # fell behind the speed guidance
    predicted = _replay(PredictionModelPlant(Mission(scenario)), [None] * 4)
    assert max(s.demand_shortfall_mw for s in predicted) > 0.0


# ---------------------------------------------------------------------------- sensor noise


@pytest.mark.parametrize("physics", ["prediction_model", "point_mass"])
def test_noise_is_seeded_reproducible_and_leaves_the_truth_alone(physics: str) -> None:
    scenario = _scenario(sample_interval_s=300.0)
    setpoints = _fly_cdcs(PredictionModelPlant(Mission(scenario)))[1]
    noisy = PlantSettings(physics=physics, mass_noise_std_kg=5.0, energy_noise_std_mj=2.0,
                          seed=42)
    a, b = make_plant(Mission(scenario), noisy), make_plant(Mission(scenario), noisy)
    first, second = _replay(a, setpoints), _replay(b, setpoints)
    assert first == second
    assert _replay(a, setpoints) == first                   # reset() restarts the sequence
    other = _replay(make_plant(Mission(scenario), dataclasses.replace(noisy, seed=43)),
                    setpoints)
    assert [s.mass_kg for s in other] != [s.mass_kg for s in first]
    clean_plant = make_plant(Mission(scenario), PlantSettings(physics=physics))
    clean = _replay(clean_plant, setpoints)
    assert a.true_state == clean[-1]
    pairs = list(zip(first, clean, strict=True))
    dm = np.array([n.mass_kg - c.mass_kg for n, c in pairs])
    de = np.array([n.energy_mj - c.energy_mj for n, c in pairs])
    np.testing.assert_allclose([n.fuel_mass_kg - c.fuel_mass_kg for n, c in pairs], dm,
                               atol=1e-9)
    assert 1.0 < np.std(dm) < 15.0 and 0.4 < np.std(de) < 6.0
    assert np.all(dm != 0.0) and np.all(de != 0.0)
    for n, c in pairs:                         # only mass and energy are noisy
        assert dataclasses.replace(n, mass_kg=0.0, fuel_mass_kg=0.0, energy_mj=0.0) == \
            dataclasses.replace(c, mass_kg=0.0, fuel_mass_kg=0.0, energy_mj=0.0)



def test_step_bounds_are_the_one_step_windows() -> None:
    """The plant's and a flight's per-step check (HorizonProgram.step_battery_power_bounds_mw)
    gives the one-step window's bounds bit for bit, on a mission's program, on a factor root
    with a step-end drive and on a tail of it, and refuses what tail refuses, alike."""
    from hybrid_em.estimation import ModelBasis
    from hybrid_em.program import ProgramError

    for architecture in ("parallel", "series"):
        mission = Mission(load_scenario("paper", architecture=architecture))
        basis = ModelBasis(mission)
        rng = np.random.default_rng(8)
        root = basis.program(1.04, 0.97, True)
        for program in (mission.program, root, root.tail(7, 41_000.0, 900.0)):
            for _ in range(25):
                k = int(rng.integers(0, program.horizon))
                mass, energy = float(rng.uniform(36_000, 43_000)), float(rng.uniform(0, 1400))
                b = program.tail(k, mass, energy, stop=k + 1).bounds
                assert program.step_battery_power_bounds_mw(k, mass, energy) == (
                    float(b.battery_power_low_mw[0]), float(b.battery_power_up_mw[0]))
            for k, mass, energy in ((0, float("nan"), 10.0), (0, 40_000.0, -1.0),
                                    (program.horizon, 40_000.0, 10.0), (0, 1e9, 10.0)):
                with pytest.raises(ProgramError) as want:
                    program.tail(k, mass, energy, stop=k + 1)
                with pytest.raises(ProgramError) as got:
                    program.step_battery_power_bounds_mw(k, mass, energy)
                assert str(got.value) == str(want.value)
