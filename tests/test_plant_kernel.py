"""The plant's fast paths give the numbers of its plain ones, bit for bit: the compiled RK4
against the Python one, the guidance sampled per mission against the guidance sampled per step,
the step inputs' float table against the NumPy formulas of the battery and the loss maps, and
the closed loop's flat records against dataclasses.asdict."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hybrid_em import battery
from hybrid_em.mission import Mission
from hybrid_em.params import load_scenario
from hybrid_em.plant import PlantSettings, PlantState, make_plant, step_inputs
from hybrid_em.plant.limits import (
    LIMIT_BATTERY_EMPTY,
    LIMIT_BATTERY_FULL,
    LIMIT_CIRCUIT_MAX,
    LIMIT_GAS_TURBINE_MAX,
    LIMIT_MOTOR_RATING,
    LIMIT_REQUEST_NOT_FINITE,
)
from hybrid_em.plant.point_mass import GuidanceReference
from hybrid_em.powertrain import QuadraticMap
from hybrid_em.setpoint import Setpoint


def _asking(step: int, architecture: str, pc_mw: float) -> Setpoint:
    return Setpoint(step=step, architecture=architecture, battery_power_mw=0.0,
                    battery_output_power_mw=pc_mw, gas_turbine_power_mw=0.0,
                    motor_power_mw=0.0, generator_power_mw=0.0, fuel_rate_kg_s=0.0,
                    drive_power_mw=0.0)


def _flight(compiled: bool, seed: int, delta_s: float = 60.0, integration_step_s: float = 1.0,
            noisy: bool = False) -> np.ndarray:
    """Every field of every state of a seeded flight on a disturbed, mismatched point-mass
    plant (random battery requests), with the plant's alpha and tracking figures."""
    mission = Mission(load_scenario("paper", sample_interval_s=delta_s))
    rng = np.random.default_rng(seed)
    noise = {"mass_noise_std_kg": 5.0, "energy_noise_std_mj": 2.0,
             "drive_power_noise_std_mw": 0.02} if noisy else {}
    plant = make_plant(mission, PlantSettings(
        physics="point_mass", compiled=compiled, integration_step_s=integration_step_s,
        drag_error=float(rng.uniform(-0.1, 0.1)), fuel_map_error=float(rng.uniform(-0.1, 0.1)),
        power_disturbance_std=0.03, power_disturbance_time_s=120.0, seed=seed, **noise))
    physics = getattr(plant, "plant", plant)
    rows = []
    state = plant.state
    while not state.final:
        state = plant.advance(_asking(state.step, "parallel", float(rng.uniform(-0.3, 0.9))))
        rows.append(dataclasses.astuple(state) + dataclasses.astuple(plant.true_state) + (
            physics.alpha_deg, physics.alpha_excursion_s, *physics.max_tracking_error))
    return np.array(rows, dtype=float)


@pytest.mark.parametrize(("seed", "delta_s", "integration_step_s", "noisy"),
                         [(1, 60.0, 1.0, False), (2, 300.0, 5.0, True), (3, 60.0, 4.5, True)])
def test_compiled_plant_flies_the_python_plant_bit_for_bit(
        seed: int, delta_s: float, integration_step_s: float, noisy: bool) -> None:
    python = _flight(False, seed, delta_s, integration_step_s, noisy)
    compiled = _flight(True, seed, delta_s, integration_step_s, noisy)
    assert python.shape[0] == Mission(load_scenario("paper", sample_interval_s=delta_s)).n_steps
    np.testing.assert_array_equal(compiled, python)


@pytest.mark.parametrize(("delta_s", "n_substeps"), [(60.0, 60), (300.0, 60), (60.0, 7)])
def test_guidance_per_mission_is_the_guidance_per_step(delta_s: float, n_substeps: int) -> None:
    mission = Mission(load_scenario("paper", sample_interval_s=delta_s))
    guidance = GuidanceReference(mission.flight_profile)
    dt = delta_s / n_substeps
    # Beyond the table's last step too (the guidance holds its final values there).
    for k in range(mission.n_steps + 3):
        ref = guidance.sample(k * delta_s + 0.5 * dt * np.arange(2 * n_substeps + 1))
        expected = np.column_stack((ref.airspeed_m_s, ref.airspeed_rate_m_s2,
                                    ref.flight_path_angle_rad,
                                    ref.flight_path_angle_rate_rad_s))
        np.testing.assert_array_equal(guidance.step_references(k, delta_s, n_substeps),
                                      expected, err_msg=f"step {k}")


def _reference_inputs(mission: Mission, state: PlantState, setpoint: Setpoint | None
                      ) -> tuple[object, ...]:
    """The step inputs by the NumPy formulas (QuadraticMap, hybrid_em.battery), field for
    field as StepInputs holds them."""
    program = mission.program
    k = state.step
    motor = program.motor_map
    k0, k1, k2 = (float(np.asarray(c)[k]) for c in (motor.c0, motor.c1, motor.c2))
    h = QuadraticMap(k0, k1, k2)
    u, r = program.voltage_v, program.resistance_ohm
    parallel = program.architecture == "parallel"
    idle = k0 if parallel else 0.0
    limits = 0
    request = idle if setpoint is None else float(setpoint.battery_output_power_mw)
    if not math.isfinite(request):
        request, limits = idle, LIMIT_REQUEST_NOT_FINITE
    floored = bool(program.bounds.floor_drive_power[k])
    capacity = mission.scenario.battery.capacity_mj
    energy = min(max(state.energy_mj, 0.0), capacity)
    delta = mission.delta
    upper = [(battery.max_output_power_mw(u, r), LIMIT_CIRCUIT_MAX)]
    if energy / delta < battery.max_chemical_power_mw(u, r):
        upper.append((float(battery.output_power_mw(energy / delta, u, r)), LIMIT_BATTERY_EMPTY))
    lower = [(float(battery.output_power_mw((energy - capacity) / delta, u, r)),
              LIMIT_BATTERY_FULL)]
    gt_up = program.gas_turbine_power_bounds_mw[1]
    em_up = program.motor_power_bounds_mw[1]
    c = program.drive
    m = state.mass_kg
    drive = float(c.eta2_mw_per_kg2[k]) * m * m + float(c.eta1_mw_per_kg[k]) * m \
        + float(c.eta0_mw[k])
    demand = max(drive, 0.0) if floored else drive
    if parallel:
        vertex = float(h.vertex())
        upper.append((float(h(em_up)), LIMIT_MOTOR_RATING))
        lower.append((float(h(max(-em_up, vertex))), LIMIT_MOTOR_RATING))
        lower.append((float(h(max(min(demand - gt_up, 0.0), vertex))), LIMIT_GAS_TURBINE_MAX))
    else:
        gen_up = float(program.generator_map.inverse(gt_up))
        d = min(demand, em_up)
        lower.append((min(float(h(d)) - gen_up, 0.0), LIMIT_GAS_TURBINE_MAX))
    floor, floor_bit = max(lower)
    ceiling, ceiling_bit = min(upper)
    pc = request
    if pc < floor:
        pc, limits = floor, limits | floor_bit
    if pc > ceiling:
        pc, limits = ceiling, (limits & ~floor_bit) | ceiling_bit
    pb = float(battery.chemical_power_mw(pc, u, r))
    if limits & LIMIT_BATTERY_EMPTY:
        pb = min(pb, energy / delta)
    if limits & LIMIT_BATTERY_FULL:
        pb = max(pb, (energy - capacity) / delta)
    return (pc, pb, float(h.inverse(pc)) if parallel else 0.0, (k0, k1, k2), floored,
            float(program.bounds.fuel_rate_low_kg_s[k]),
            0.0 if limits & LIMIT_REQUEST_NOT_FINITE else request, limits)


@pytest.mark.parametrize("architecture", ["parallel", "series"])
def test_step_inputs_table_gives_the_numpy_formulas(architecture: str) -> None:
    mission = Mission(load_scenario("paper", architecture=architecture))
    start = make_plant(mission).state
    capacity = mission.scenario.battery.capacity_mj
    rng = np.random.default_rng(5)
    bits = 0
    for _ in range(1500):
        k = int(rng.integers(0, mission.n_steps))
        energy = float(rng.choice([rng.uniform(-10.0, capacity + 10.0), 0.0, capacity,
                                   rng.uniform(0.0, 5.0), capacity - rng.uniform(0.0, 5.0)]))
        state = dataclasses.replace(start, step=k, energy_mj=energy,
                                    mass_kg=float(rng.uniform(55_000.0, 80_000.0)))
        pc = float(rng.choice([rng.uniform(-3.0, 3.0), rng.uniform(-0.3, 0.3), math.nan,
                               1e9, -1e9]))
        setpoint = None if rng.random() < 0.1 else _asking(k, architecture, pc)
        got = step_inputs(mission, state, setpoint)
        expected = _reference_inputs(mission, state, setpoint)
        assert dataclasses.astuple(got) == expected, (k, energy, pc)
        assert [type(v) for v in dataclasses.astuple(got)] == [type(v) for v in expected]
        bits |= got.limits
    # Every limit was met on the way (the comparison covered each branch).
    assert bits & LIMIT_BATTERY_EMPTY and bits & LIMIT_BATTERY_FULL
    assert bits & LIMIT_REQUEST_NOT_FINITE and bits & LIMIT_GAS_TURBINE_MAX
    if architecture == "parallel":
        assert bits & LIMIT_MOTOR_RATING


def test_closed_loop_records_are_asdict() -> None:
    from hybrid_em.studies.closed_loop import fly

    scenario = load_scenario("paper", sample_interval_s=600.0)
    flown = fly(scenario, "cdcs")
    assert flown.records() == [dataclasses.asdict(s) for s in flown.steps]
