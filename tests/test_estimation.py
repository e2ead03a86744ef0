"""State estimation and model adaptation against known truth; the disturbances seeded; the MPC
planning from the estimate, with a soft energy floor."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import stats

from hybrid_em.estimation import EstimatorSettings, ModelBasis, Reported, StateEstimator
from hybrid_em.mission import Mission
from hybrid_em.mpc import MpcSettings, ShrinkingHorizonMPC
from hybrid_em.params import Scenario
from hybrid_em.plant import PlantSettings, make_plant
from hybrid_em.result import PlanSource
from hybrid_em.studies.closed_loop import fly

QUICK = Scenario(sample_interval_s=300.0)


def _mission(delta: float = 300.0) -> Mission:
    return Mission(Scenario(sample_interval_s=delta))


def _filter_run(seed: int, n_steps: int = 60, commanded: bool = False
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A synthetic flight with known truth: (errors (E, m), their covariances, the truth)."""
    mission = _mission(60.0)
    rng = np.random.default_rng(seed)
    cfg = EstimatorSettings(enabled=True, mass_noise_std_kg=5.0, energy_noise_std_mj=2.0,
                            fuel_rate_noise_std_kg_s=0.002, battery_power_noise_std_mw=0.01,
                            adapt=False)
    est = StateEstimator(mission, cfg)
    n = mission.scenario.aircraft.n_systems
    delta = mission.delta
    e, m = 400.0, mission.scenario.aircraft.initial_mass_kg
    errors, covs = [], []
    reported = None
    command = None
    for k in range(n_steps):
        z_e = e + 2.0 * rng.standard_normal()
        z_m = m + 5.0 * rng.standard_normal()
        out = est.update(k, z_m, z_e, reported, command if commanded else None)
        errors.append((out.energy_mj - e, out.mass_kg - m))
        covs.append(np.array(out.covariance))
        pb, phi = 0.5 + 0.2 * math.sin(k / 7.0), 0.15 + 0.02 * math.cos(k / 5.0)
        command = pb
        pb += cfg.command_error_std_mw * rng.standard_normal()  # the inverter's tracking
        e -= delta * pb
        m -= n * delta * phi
        reported = Reported(pb + 0.01 * rng.standard_normal(),
                            phi + 0.002 * rng.standard_normal(), 2.0, 1.5)
    return np.array(errors), np.array(covs), np.array([e, m])


def test_kalman_filter_is_unbiased_and_consistent_on_known_truth() -> None:
    """Over seeded runs: the mean error is within its standard error of zero, and the
    normalised estimation error squared (NEES, 2 dof per step) within its chi^2 bounds."""
    runs = 40
    nees, errs = [], []
    for seed in range(runs):
        e, c, _ = _filter_run(seed)
        errs.append(e)
        nees.append([float(x @ np.linalg.solve(p, x)) for x, p in zip(e, c, strict=True)])
    errs_a = np.array(errs)           # runs x steps x 2
    nees_a = np.array(nees)           # runs x steps
    # Bias: the late-flight mean error is within 4 standard errors of 0 on each channel.
    late = errs_a[:, 30:, :].reshape(-1, 2)
    stderr = late.std(axis=0) / math.sqrt(runs)  # steps within a run are correlated: per run
    assert np.all(np.abs(late.mean(axis=0)) < 4.0 * stderr * math.sqrt(30))
    # Consistency: the average NEES per step within the 99 % chi^2 interval of 2*runs dof.
    lo, hi = stats.chi2.ppf([0.005, 0.995], 2 * runs) / runs
    mean_nees = nees_a.mean(axis=0)
    assert np.mean((mean_nees >= lo) & (mean_nees <= hi)) >= 0.95
    # And the filter is better than the raw measurement late in the flight.
    assert late[:, 0].std() < 0.6 * 2.0 and late[:, 1].std() < 0.6 * 5.0


def test_commanded_battery_power_sharpens_the_energy_estimate() -> None:
    """With the commanded battery power as the prediction (applied within
    command_error_std_mw), the energy estimate's error shrinks well below the reported power's,
    and stays consistent with its sigma."""
    errs, nees = [], []
    for seed in range(30):
        e, c, _ = _filter_run(seed, commanded=True)
        errs.append(e[40:, 0])
        nees.extend(float(x[0] ** 2 / p[0, 0]) for x, p in zip(e[40:], c[40:], strict=True))
    late = np.concatenate(errs)
    assert late.std() < 0.2 * 2.0
    assert 0.5 < np.mean(nees) < 1.5


def test_filter_without_noise_passes_the_measurement_through() -> None:
    mission = _mission(60.0)
    est = StateEstimator(mission, EstimatorSettings(enabled=True))
    a = est.update(0, 40000.0, 400.0)
    b = est.update(1, 39990.0, 380.0, Reported(0.1, 0.05, 2.0, 1.5))
    assert (a.mass_kg, a.energy_mj, b.mass_kg, b.energy_mj) == (40000.0, 400.0, 39990.0, 380.0)
    assert b.energy_std_mj == b.mass_std_kg == 0.0


def test_model_basis_is_the_scenario_with_scaled_drag_and_fuel_map() -> None:
    mission = _mission(300.0)
    basis = ModelBasis(mission)
    ac = mission.scenario.aircraft
    pt = mission.scenario.powertrain
    scaled = Mission(mission.scenario.replace(
        aircraft=dataclasses.replace(ac, drag_a0=1.07 * ac.drag_a0,
                                     drag_a1_per_deg=1.07 * ac.drag_a1_per_deg,
                                     drag_a2_per_deg2=1.07 * ac.drag_a2_per_deg2),
        powertrain=dataclasses.replace(pt, fuel_beta0_kg_s=0.95 * pt.fuel_beta0_kg_s,
                                       fuel_beta1_kg_mj=0.95 * pt.fuel_beta1_kg_mj,
                                       fuel_beta2_kg_s_mw2=0.95 * pt.fuel_beta2_kg_s_mw2)))
    a, b = basis.program(1.07, 0.95), scaled.program
    m = np.full(a.horizon, 40000.0)
    np.testing.assert_allclose(a.drive.power_mw(m), b.drive.power_mw(m), rtol=1e-12, atol=1e-12)
    pb = 0.5 * (a.bounds.battery_power_low_mw + a.bounds.battery_power_up_mw)
    np.testing.assert_allclose(a.fuel_rate(m, pb), b.fuel_rate(m, pb), rtol=1e-12)


def test_model_basis_roots_share_nothing_their_factors_change() -> None:
    """A factor root's tables take the mission's constants but the fuel map's (the same
    numbers as computing all of them), shared by the roots of one fuel factor; its step-end
    drive is next_step_drive of its drive, bit for bit."""
    from hybrid_em.program import MissionTables, next_step_drive

    for architecture in ("parallel", "series"):
        mission = Mission(Scenario(architecture=architecture))
        basis = ModelBasis(mission)
        for drag, fuel in ((1.03, 0.96), (0.97, 0.96), (1.0, 1.04), (0.91, 1.0)):
            root = basis.program(drag, fuel, True)
            const, phi_lo = root.tables.constants
            full, full_lo = MissionTables(root).constants
            assert np.array_equal(const, full) and phi_lo == full_lo
            end = next_step_drive(root.drive)
            for name in ("eta2_mw_per_kg2", "eta1_mw_per_kg", "eta0_mw"):
                assert np.array_equal(getattr(root.step_end_drive, name), getattr(end, name))
        assert basis.program(1.03, 0.96, True).tables.constants is \
            basis.program(0.97, 0.96, True).tables.constants


@pytest.mark.parametrize("drag,fuel", [(0.08, -0.06), (-0.09, 0.05)])
def test_adaptation_converges_to_a_known_factor(drag: float, fuel: float) -> None:
    """On a point-mass plant with known drag and fuel-map errors, the factor estimates end
    near 1 + error, within a few of their own standard deviations (and the structural model
    error's share)."""
    scenario = Scenario(sample_interval_s=300.0)
    plant = PlantSettings(physics="point_mass", integration_step_s=5.0, drag_error=drag,
                          fuel_map_error=fuel, fuel_rate_noise_std_kg_s=0.002,
                          drive_power_noise_std_mw=0.02, seed=3)
    mpc = MpcSettings(estimator=EstimatorSettings.matching(plant))
    res = fly(scenario, "admm", mpc, make_plant(Mission(scenario), plant))
    last = res.estimates[-1]
    assert abs(last["fuel_factor"] - (1 + fuel)) < max(4 * last["fuel_factor_std"], 0.01)
    assert abs(last["drag_factor"] - (1 + drag)) < max(4 * last["drag_factor_std"], 0.03)
    assert last["drag_factor_std"] < 0.05 and last["fuel_factor_std"] < 0.01
    first = res.estimates[0]
    assert (first["drag_factor"], first["fuel_factor"]) == (1.0, 1.0)


def test_power_disturbance_is_seeded_and_reproducible() -> None:
    mission = _mission(300.0)

    def drive(seed: int, std: float = 0.03) -> list[float]:
        plant = make_plant(mission, PlantSettings(physics="point_mass", integration_step_s=5.0,
                                                  power_disturbance_std=std, seed=seed))
        out = []
        for _ in range(4):
            out.append(plant.advance(None).drive_power_mw)
        plant.reset()
        again = [plant.advance(None).drive_power_mw for _ in range(4)]
        assert again == out
        return out

    a, b, none = drive(1), drive(2), drive(1, 0.0)
    assert a == drive(1) and a != b
    rel = np.array(a) / np.array(none) - 1.0
    assert 0 < np.max(np.abs(rel)) < 0.2


def test_power_disturbance_is_an_ou_process() -> None:
    from hybrid_em.plant.point_mass import PowerDisturbance

    w = np.array(PowerDisturbance(0.03, 120.0, 5).draw(200_000, 1.0))
    assert w.std() == pytest.approx(0.03, rel=0.05)
    lag = 120
    rho = np.corrcoef(w[:-lag], w[lag:])[0, 1]
    assert rho == pytest.approx(math.exp(-1.0), abs=0.05)


def test_draws_in_blocks_are_the_generators_sequence() -> None:
    """The disturbance and the sensor noise draw their normals a block at a time: the values
    are the generator's own sequence, across block boundaries, restarted by reset()."""
    from hybrid_em.plant.noise import BLOCK, SensorNoise
    from hybrid_em.plant.point_mass import DISTURBANCE_BLOCK, PowerDisturbance

    std, tau, dt, seed = 0.03, 120.0, 1.0, 11
    dist = PowerDisturbance(std, tau, seed)
    got = [v for _ in range(3 * DISTURBANCE_BLOCK // 60 + 2) for v in dist.draw(60, dt)]
    rng = np.random.default_rng([seed, 0x0D15])
    w = std * rng.standard_normal()
    a = math.exp(-dt / tau)
    want = []
    for xi in rng.standard_normal(len(got)):
        want.append(w)
        w = a * w + std * math.sqrt(1.0 - a * a) * xi
    assert got == want
    dist.reset()
    assert dist.draw(5, dt) == want[:5]
    import hybrid_em.plant.point_mass_kernel as kernel

    compiled = PowerDisturbance(std, tau, seed)
    assert [v for _ in range(len(got) // 60)
            for v in compiled.draw_array(60, dt, kernel).tolist()] == got

    noise = SensorNoise(5.0, 2.0, seed, 0.002, 0.02, 0.01)
    mission = _mission(300.0)
    state = make_plant(mission, PlantSettings()).state
    n = BLOCK // 6 + 3
    measured = [noise.measure(state) for _ in range(n)]
    xi = np.random.default_rng(seed).standard_normal(6 * n).reshape(n, 6)
    assert [m.mass_kg for m in measured] == (state.mass_kg + 5.0 * xi[:, 0]).tolist()
    assert [m.energy_mj for m in measured] == (state.energy_mj + 2.0 * xi[:, 1]).tolist()
    assert [m.battery_power_mw for m in measured] == \
        (state.battery_power_mw + 0.01 * xi[:, 5]).tolist()
    assert dataclasses.replace(measured[0], mass_kg=state.mass_kg, energy_mj=state.energy_mj,
                               fuel_mass_kg=state.fuel_mass_kg,
                               fuel_rate_kg_s=state.fuel_rate_kg_s,
                               drive_power_mw=state.drive_power_mw,
                               gas_turbine_power_mw=state.gas_turbine_power_mw,
                               battery_power_mw=state.battery_power_mw) == state
    noise.reset()
    assert noise.measure(state) == measured[0]


def test_reported_noise_is_seeded_and_separate() -> None:
    mission = _mission(300.0)
    cfg = PlantSettings(fuel_rate_noise_std_kg_s=0.01, drive_power_noise_std_mw=0.1,
                        battery_power_noise_std_mw=0.05, seed=4)
    plant = make_plant(mission, cfg)
    a = plant.advance(None)
    t = plant.true_state
    assert a.fuel_rate_kg_s != t.fuel_rate_kg_s and a.drive_power_mw != t.drive_power_mw
    assert a.battery_power_mw != t.battery_power_mw
    assert (a.mass_kg, a.energy_mj) == (t.mass_kg, t.energy_mj)
    plant.reset()
    assert plant.advance(None) == a


def test_state_below_the_floor_is_planned_not_idled() -> None:
    """An energy below E_low + reserve (and below E_low itself) is planned back, not refused:
    the plan spends no battery energy below the state."""
    mission = Mission(QUICK)
    lo, _ = QUICK.battery.energy_bounds_mj
    mpc = ShrinkingHorizonMPC(mission, MpcSettings(energy_reserve_mj=6.0))
    m0 = QUICK.aircraft.initial_mass_kg
    for energy in (lo + 3.0, lo - 1.0):
        mpc.reset()
        d = mpc.step(5, m0 - 500.0, energy)
        assert d.source is PlanSource.SOLVER, d.fallback_reason
        assert d.energy_floor_mj == energy
        assert np.min(d.result.energy_mj) >= energy - 1e-6


def test_undisturbed_flight_with_the_estimator_on_is_unchanged() -> None:
    """With no noise and the prediction-model plant, the estimator changes nothing: the same
    fuel (the filter passes the state through, the factors stay 1)."""
    base = fly(QUICK, "admm")
    est = fly(QUICK, "admm", MpcSettings(estimator=EstimatorSettings(enabled=True)))
    assert est.fuel_kg == pytest.approx(base.fuel_kg, rel=1e-9)
    assert all(abs(e["drag_factor"] - 1.0) < 1e-9 and abs(e["fuel_factor"] - 1.0) < 1e-9
               for e in est.estimates)


def test_compiled_point_mass_step_gives_the_same_numbers() -> None:
    """The compiled integration (PlantSettings.compiled) flies the Python loop's states,
    disturbance and mismatch included, to the last bit."""
    mission = _mission(300.0)
    flights = []
    for compiled in (False, True):
        plant = make_plant(mission, PlantSettings(
            physics="point_mass", integration_step_s=5.0, drag_error=0.05,
            fuel_map_error=-0.03, power_disturbance_std=0.03, seed=2, compiled=compiled))
        flights.append([plant.advance(None) for _ in range(mission.n_steps)])
        flights[-1].append((plant.alpha_excursion_s, plant.max_tracking_error))
    assert flights[0] == flights[1]


def test_session_passes_what_the_plant_reports_to_the_estimator() -> None:
    """MpcSession.handle with the plant's reports: the estimator predicts from them (its
    estimate differs from the noisy measurement) and the answer's decision carries it."""
    from hybrid_em.session import MpcSession

    mission = Mission(QUICK)
    plant = make_plant(mission, PlantSettings(mass_noise_std_kg=5.0, energy_noise_std_mj=2.0,
                                              seed=1))
    cfg = MpcSettings(estimator=EstimatorSettings(enabled=True, mass_noise_std_kg=5.0,
                                                  energy_noise_std_mj=2.0))
    session = MpcSession(ShrinkingHorizonMPC(mission, cfg))
    state, reported = plant.state, None
    for _ in range(3):
        answer = session.handle(state.step, state.mass_kg, state.energy_mj, reported=reported)
        est = answer.decision.estimate
        assert est is not None and est.step == state.step
        nxt = plant.advance(answer.setpoint)
        reported = Reported(nxt.battery_power_mw, nxt.fuel_rate_kg_s, nxt.drive_power_mw,
                            nxt.gas_turbine_power_mw)
        state = nxt
    assert est.energy_std_mj < 2.0 and est.mass_std_kg < 5.0


def test_a_series_state_below_the_floor_climbs_back_above_it() -> None:
    """Where the physics allows a recharge (a series generator with power to spare), a state
    below E_low + reserve is planned back up: the floor planned against lies above the state
    (a share of the first step's largest recharge), the first step recharges, the plan never
    drops below that floor, and flown step by step the energy climbs back above E_low +
    reserve; no step idles. A parallel aircraft, whose motor does not generate, keeps the
    state's own floor."""
    from hybrid_em.mpc import recovery_floor

    series = Scenario(architecture="series", sample_interval_s=300.0)
    mission = Mission(series)
    lo, _ = series.battery.energy_bounds_mj
    reserve = 30.0
    mpc = ShrinkingHorizonMPC(mission, MpcSettings(energy_reserve_mj=reserve))
    m0 = series.aircraft.initial_mass_kg
    k, mass, energy = 3, m0 - 400.0, lo + 1.0
    program = mission.program_at(k, mass, energy)
    assert recovery_floor(program, energy, lo + reserve) > energy
    d = mpc.step(k, mass, energy)
    assert d.source is PlanSource.SOLVER, d.fallback_reason
    assert energy < d.energy_floor_mj <= lo + reserve
    assert d.result.battery_power_mw[0] < 0.0  # recharging
    assert np.min(d.result.energy_mj) >= d.energy_floor_mj - 1e-6
    # Flown on the prediction model: back above the floor within a few steps.
    climbed = None
    while k < mission.n_steps - 1:
        e_next = float(d.result.energy_mj[0])
        mass = float(d.result.mass_kg[1]) if d.result.horizon > 1 else mass
        k += 1
        d = mpc.step(k, mass, e_next)
        assert d.source is PlanSource.SOLVER, d.fallback_reason
        if e_next >= lo + reserve - 1e-6:
            climbed = k
            break
    assert climbed is not None
    # Parallel: no recharge, the state's own floor.
    parallel = Mission(QUICK)
    p = parallel.program_at(5, QUICK.aircraft.initial_mass_kg - 500.0, lo + 1.0)
    assert recovery_floor(p, lo + 1.0, lo + 6.0) == lo + 1.0


def test_a_command_held_back_is_predicted_with_the_reported_power() -> None:
    """A reported battery power far from the commanded one (a physical limit held the command
    back) is the step's prediction; one within its noise leaves the command's."""
    mission = _mission(60.0)
    cfg = EstimatorSettings(enabled=True, energy_noise_std_mj=2.0,
                            battery_power_noise_std_mw=0.01, command_error_std_mw=0.0,
                            adapt=False)
    est = StateEstimator(mission, cfg)
    for k in range(40):  # a settled filter: sigma_E well below the measurement's
        est.update(k, 40000.0, 400.0, None if k == 0 else Reported(0.0, 0.1, 2.0, 1.5), 0.0)
    before = est.estimate
    assert before is not None and before.energy_std_mj < 0.4
    # Commanded 0.5 MW, applied 0 (reported 0.002): the energy stays at 400 MJ.
    held = est.update(40, 40000.0, 400.0, Reported(0.002, 0.1, 2.0, 1.5), 0.5)
    assert abs(held.energy_mj - 400.0) < 1.0 < 0.5 * mission.delta
    assert held.energy_std_mj > before.energy_std_mj  # the reported power's noise
    # Applied as commanded (reported within its noise): predicted with the command.
    est2 = StateEstimator(mission, cfg)
    for k in range(40):
        est2.update(k, 40000.0, 400.0, None if k == 0 else Reported(0.0, 0.1, 2.0, 1.5), 0.0)
    kept = est2.update(40, 40000.0, 400.0 - 30.0, Reported(0.51, 0.1, 2.0, 1.5), 0.5)
    assert kept.energy_mj == pytest.approx(370.0, abs=1e-6)
    assert kept.energy_std_mj < before.energy_std_mj


def test_bound_slack_lowers_the_later_steps_bound_only() -> None:
    """bound_slack: the first step's battery bound as it was, every later one slack_mw lower
    but never below its lower bound; last_spending_step is the last step with a free battery
    power (the reserve's horizon)."""
    from hybrid_em.mpc import bound_slack, last_spending_step

    program = _mission(60.0).program
    b = program.bounds
    slack = 0.003
    out = bound_slack(program, slack)
    up, lo = out.bounds.battery_power_up_mw, out.bounds.battery_power_low_mw
    assert up[0] == b.battery_power_up_mw[0]
    np.testing.assert_allclose(up[1:], np.maximum(b.battery_power_up_mw[1:] - slack,
                                                  b.battery_power_low_mw[1:]))
    assert np.all(up >= lo) and np.array_equal(out.bounds_rows[3], up)
    assert np.array_equal(program.bounds.battery_power_up_mw, b.battery_power_up_mw)
    free = b.battery_power_up_mw > b.battery_power_low_mw + 1e-6
    last = last_spending_step(program)
    assert free[last] and not free[last + 1:].any()


def test_bound_slack_spends_what_the_estimate_reveals_in_the_descent() -> None:
    """A noisy disturbed flight: with the later steps' bound held back, the energy left at
    landing is less than without, and the true energy never goes below E_low."""
    from hybrid_em.studies import disturbed_flights as study

    mission = _mission(60.0)
    lo = mission.scenario.battery.energy_bounds_mj[0]
    left = {}
    for slack in (0.0, study.BOUND_SLACK_MW):
        ctl = study.controller()
        ctl["estimator"] = {**ctl["estimator"], "bound_slack_mw": slack}
        plant = PlantSettings(**study.plant_of(0.05, 0.03, 7, {"physics": "point_mass",
                                                               "compiled": True}))
        flown = fly(mission.scenario, "admm", MpcSettings(**ctl),
                    make_plant(mission, plant))
        assert flown.lowest_energy_mj >= lo
        left[slack] = flown.final_state.energy_mj - lo
    assert left[study.BOUND_SLACK_MW] < left[0.0] - 0.02
