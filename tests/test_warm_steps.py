"""The warm MPC step of the compiled ADMM: a shifted plan certified before any iteration, and
what the step's result and state are made of."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hybrid_em.mission import Mission
from hybrid_em.mpc import ShrinkingHorizonMPC
from hybrid_em.params import load_scenario
from hybrid_em.plant import MeasuredPlant, PredictionModelPlant, SensorNoise
from hybrid_em.result import SolverStatus
from hybrid_em.solvers.admm import layout, solve_admm_with_state
from hybrid_em.solvers.admm.certificate import certified, lower_bound
from hybrid_em.solvers.admm.model import model_arrays, model_of, model_source
from hybrid_em.solvers.admm.repair import simulate_plan
from hybrid_em.solvers.admm.warm import (
    FIG_PROBLEM,
    FIGURES,
    OUT_MODEL,
    OUT_ROWS,
    begin,
    respread,
    shifted_certificate,
    warm_certificate,
)

EPS_GAP = 1e-5


def _noisy_loop(architecture: str, delta_s: float):  # type: ignore[no-untyped-def]
    """The bench's noisy closed loop (1 kg, 0.5 MJ, seed 0): (step, measured state, the warm
    state the step starts from, its decision) per step."""
    mission = Mission(load_scenario("paper", architecture=architecture,
                                    sample_interval_s=delta_s))
    plant = MeasuredPlant(PredictionModelPlant(mission), SensorNoise(1.0, 0.5, 0))
    mpc = ShrinkingHorizonMPC(mission)
    state = plant.reset()
    while not state.final:
        warm = mpc._state
        decision = mpc.step(state.step, state.mass_kg, state.energy_mj)
        yield mission, state, warm, decision
        state = plant.advance(decision.setpoint)


@pytest.mark.parametrize(("architecture", "delta_s"), [("parallel", 60.0), ("series", 60.0),
                                                        ("parallel", 10.0), ("series", 10.0)])
def test_every_step_of_the_noisy_loops_is_certified_before_iterating(architecture: str,
                                                                     delta_s: float) -> None:
    """Every step of the bench's four noisy loops that has a feasible program is certified
    (or trivial) before any iteration: at its warm start, or by the dual's search (the first
    step, and a step after one with no feasible program). Among them a trivial step followed
    by one that is not (delta = 10 s, parallel: its plan ended above E_low, where the power
    bound left it)."""
    solved = refused = 0
    for mission, state, _, decision in _noisy_loop(architecture, delta_s):
        res = decision.primary
        lo = mission.program.energy_bounds_mj[0]
        if res.status == SolverStatus.INFEASIBLE:
            assert state.energy_mj < lo, (state.step, res.message)  # the noise below E_low
            refused += 1
            continue
        assert res.status in (SolverStatus.OPTIMAL, SolverStatus.TRIVIAL), (state.step,
                                                                           res.message)
        assert res.iterations == 0, (state.step, res.message)
        assert res.duality_gap_kg <= EPS_GAP * res.lower_bound_kg, state.step
        solved += 1
    assert solved >= mission.n_steps - 5 and refused <= 5


def _hard_step(architecture: str):  # type: ignore[no-untyped-def]
    """The first warm step of the noisy delta = 60 s loop whose respread plan the bound at
    its last certificate's weights does not certify: (program, warm state, respread plan,
    the warm state's final energy)."""
    for mission, state, warm, _ in _noisy_loop(architecture, 60.0):
        if warm is None or state.step == 0:
            continue
        program = mission.program_at(state.step, state.mass_kg, state.energy_mj)
        shifted = warm.shifted(1)
        w = shifted.cert_weights.copy()
        if not math.isfinite(w[0]):
            continue
        model, bnd, prob = _inputs(program, shifted)
        n = program.horizon
        scalars = prob[[layout.P_M0, layout.P_E0, layout.P_E_LO, layout.P_E_UP, layout.P_STEP,
                        layout.P_DELTA, layout.P_TOL_MJ, layout.P_EPS_GAP, layout.P_FEAS_KG_S,
                        layout.P_SIGMA3]].tolist()
        if begin(model[0], 0, model[1], shifted.data, bnd, np.empty((OUT_ROWS, n)),
                 np.empty(FIGURES), *scalars,
                 int(prob[layout.P_DUAL_PASSES]))[0] != layout.CHECK_OPEN:
            continue
        plan = np.empty(n)
        final_energy = float(shifted.energy[-1])
        respread(shifted.pb, shifted.phi, bnd[layout.B_PB_LO], bnd[layout.B_PB_UP],
                 bnd[layout.B_PHI_LO], prob[layout.P_E0], prob[layout.P_DELTA], final_energy,
                 True, plan)
        flown = np.empty((layout.PLAN_ROWS, n))
        fuel, _, _ = simulate_plan(model, plan, bnd, prob, flown)
        bound = lower_bound(model, w, flown, bnd, prob, np.empty(n), np.empty(n))
        if not certified(fuel, bound, EPS_GAP):
            return program, shifted, plan, final_energy
    raise AssertionError("no warm step needed more than the shifted plan's first bound")


def _inputs(program, state):  # type: ignore[no-untyped-def]
    lo, up = program.energy_bounds_mj
    prob = np.zeros(layout.PROBLEM_SCALARS)
    prob[[layout.P_M0, layout.P_E0, layout.P_E_LO, layout.P_E_UP, layout.P_STEP,
          layout.P_DELTA, layout.P_TOL_MJ, layout.P_EPS_GAP, layout.P_FEAS_KG_S,
          layout.P_SIGMA3, layout.P_DUAL_PASSES]] = (
        program.initial_mass_kg, program.initial_energy_mj, lo, up,
        program.n_systems * program.delta, program.delta, 1e-9, EPS_GAP, 1e-12,
        state.sigma[2], 8)
    return model_of(program), program.bounds_rows, prob


@pytest.mark.parametrize("architecture", ["parallel", "series"])
def test_a_shifted_plan_is_polished_at_its_weights_before_any_refit(architecture: str) -> None:
    """A shifted plan the bound at its certificate's weights leaves short is certified by its
    polish at those same weights (the weights left as given: no refit), at a fuel no worse,
    beyond the gap, than the plan the refitting certificate (warm_certificate) reaches, and
    above every bound either finds (each a valid bound)."""
    program, state, plan, final_energy = _hard_step(architecture)
    model, bnd, prob = _inputs(program, state)
    n = program.horizon
    w = state.cert_weights.copy()
    best = np.empty((layout.PLAN_ROWS, n))
    done, fuel, bound = shifted_certificate(model, plan, w, bnd, prob, final_energy, best)
    assert done and fuel - bound <= EPS_GAP * bound
    np.testing.assert_array_equal(w, state.cert_weights)
    _, fuel_refit, bound_refit = warm_certificate(
        model, plan, state.cert_weights.copy(), bnd, prob, final_energy,
        np.empty((layout.PLAN_ROWS, n)), -np.inf)
    assert fuel <= fuel_refit + EPS_GAP * bound
    assert fuel_refit >= bound and fuel >= bound_refit


def test_a_warm_step_shares_its_penalties_and_leaves_its_warm_state_as_it_was() -> None:
    """The state a warm step returns shares the warm state's penalties (never written in
    place); the warm state's arrays are the same after the solve; the result's arrays are
    rows of one block and its figures those of the plan."""
    mission = Mission(load_scenario("paper", sample_interval_s=60.0))
    first = solve_admm_with_state(mission.program)
    warm = first.state.shifted(1)
    assert warm.sigma is first.state.sigma
    data, sigma = warm.data.copy(), warm.sigma.copy()
    program = mission.program_at(1, float(first.result.mass_kg[1]),
                                 float(first.result.energy_mj[0]) - 0.3)
    out = solve_admm_with_state(program, warm_start=warm)
    res = out.result
    assert res.status == SolverStatus.OPTIMAL and res.iterations == 0, res.message
    assert "at the warm start" in res.message
    assert out.state.sigma is warm.sigma
    np.testing.assert_array_equal(warm.data, data)
    np.testing.assert_array_equal(warm.sigma, sigma)
    base = res.battery_power_mw.base
    assert base is not None and all(getattr(res, name).base is base for name in (
        "mass_kg", "fuel_rate_kg_s", "energy_mj", "drive_power_mw", "motor_power_mw"))
    step = program.n_systems * program.delta
    assert res.fuel_kg == pytest.approx(step * float(np.sum(res.fuel_rate_kg_s)), rel=1e-12)
    assert res.lower_bound_kg <= res.fuel_kg and res.solve_time_s > 0
    np.testing.assert_allclose(program.simulate(res.battery_power_mw).energy_mj,
                               res.energy_mj, rtol=0, atol=1e-9)


@pytest.mark.parametrize("windmilling", [False, True])
def test_begin_cuts_a_steps_model_from_its_missions_table(windmilling: bool) -> None:
    """A shrinking-horizon program (a tail, a window) takes its mission's whole table and its
    first step there, and begin's cut of it is the table model_arrays builds for the program
    itself; with windmilling (the table depends on the state) the program's own, from step 0.
    The problem's scalars begin fills are the arguments it was given."""
    scenario = load_scenario("paper", sample_interval_s=60.0)
    if windmilling:
        scenario = dataclasses.replace(scenario, options=dataclasses.replace(
            scenario.options, windmilling=True))
    mission = Mission(scenario)
    model_of(mission.program)  # the whole table, as the MPC builds it
    root = mission.program
    for k, stop in ((0, None), (7, None), (7, 30), (59, None)):
        program = root.tail(k, root.initial_mass_kg - 50.0 * k, root.initial_energy_mj - 3.0 * k,
                            stop)
        table, first, scal = model_source(program)
        assert (first, table.shape[1]) == ((0, program.horizon) if windmilling
                                           else (k, root.horizon))
        n = program.horizon
        out, figures = np.empty((OUT_ROWS, n)), np.empty(FIGURES)
        lo, up = program.energy_bounds_mj
        scalars = (program.initial_mass_kg, program.initial_energy_mj, lo, up,
                   program.n_systems * program.delta, program.delta, 1e-9, EPS_GAP, 1e-12, 0.0)
        begin(table, first, scal, np.zeros((layout.STATE_ROWS, 0)), program.bounds_rows, out,
              figures, *scalars, 8)
        own, own_scal = model_arrays(program)
        np.testing.assert_array_equal(out[OUT_MODEL:], own)
        np.testing.assert_array_equal(scal, own_scal)
        prob = figures[FIG_PROBLEM:]
        given = [layout.P_M0, layout.P_E0, layout.P_E_LO, layout.P_E_UP, layout.P_STEP,
                 layout.P_DELTA, layout.P_TOL_MJ, layout.P_EPS_GAP, layout.P_FEAS_KG_S,
                 layout.P_SIGMA3]
        np.testing.assert_array_equal(prob[given], scalars)
        assert prob[layout.P_DUAL_PASSES] == 8
