"""The dual's search as ADMM's cold solver (admm.warm.dual_search): from the even spread of the
usable energy and no weights it certifies the reference missions in a few passes, before any
iteration, within the gap of the tight optimum; when it does not certify, the iterations start
from its plan and bound; a deadline splits its passes without changing them; the state it
leaves starts the next MPC step warm."""

from __future__ import annotations

import numpy as np
import pytest

from hybrid_em.mission import Mission
from hybrid_em.params import load_scenario
from hybrid_em.result import SolverStatus
from hybrid_em.solvers.admm import (
    AdmmSettings,
    dual_passes_of,
    solve_admm,
    solve_admm_with_state,
)
from hybrid_em.solvers.oracle import solve_oracle
from hybrid_em.studies.bench import TIGHT

ARCHS = ("parallel", "series")


def _optimum(program) -> float:  # type: ignore[no-untyped-def]
    ref = solve_oracle(program, "CLARABEL", **TIGHT)
    assert ref.status == SolverStatus.OPTIMAL
    return float(ref.fuel_kg)


@pytest.mark.parametrize("architecture", ARCHS)
@pytest.mark.parametrize("delta", [60.0, 10.0])
def test_the_dual_certifies_the_reference_missions_cold(architecture: str,
                                                        delta: float) -> None:
    program = Mission(load_scenario("paper", architecture=architecture,
                                    sample_interval_s=delta)).program
    res = solve_admm(program)
    opt = _optimum(program)
    assert res.status == SolverStatus.OPTIMAL and res.iterations == 0, res.message
    passes = dual_passes_of(res)
    assert 1 <= passes <= AdmmSettings().dual_passes, res.message
    assert res.lower_bound_kg <= opt * (1 + 1e-9)
    assert res.fuel_kg - res.lower_bound_kg <= 1e-5 * res.lower_bound_kg
    assert res.fuel_kg == pytest.approx(opt, rel=1e-5)
    assert program.simulate(res.battery_power_mw).fuel_kg == pytest.approx(res.fuel_kg,
                                                                           rel=1e-12)
    # The iterations alone reach the same optimum, after iterating.
    alone = solve_admm(program, AdmmSettings(dual_passes=0))
    assert alone.iterations > 0 and dual_passes_of(alone) == 0
    assert alone.fuel_kg == pytest.approx(opt, rel=1e-5)


def test_the_iterations_start_from_the_dual_when_it_does_not_certify() -> None:
    program = Mission(load_scenario("paper", architecture="series")).program
    one = solve_admm_with_state(program, AdmmSettings(dual_passes=1, max_iterations=10,
                                                      check_interval=10))
    res = one.result
    # One pass leaves a gap (about 5e-3 here): the iterations go on from its plan and bound.
    assert res.status == SolverStatus.MAX_ITERATIONS and res.iterations == 10
    cold = solve_admm(program, AdmmSettings(dual_passes=0, max_iterations=10,
                                            check_interval=10))
    assert res.lower_bound_kg >= cold.lower_bound_kg or not np.isfinite(cold.lower_bound_kg)
    assert res.fuel_kg <= cold.fuel_kg
    assert res.lower_bound_kg <= _optimum(program) * (1 + 1e-9)
    assert solve_admm(program, AdmmSettings(dual_passes=1)).status == SolverStatus.OPTIMAL


@pytest.mark.parametrize("architecture", ARCHS)
def test_a_deadline_splits_the_passes_without_changing_them(architecture: str) -> None:
    program = Mission(load_scenario("paper", architecture=architecture,
                                    sample_interval_s=10.0)).program
    whole = solve_admm_with_state(program)
    split = solve_admm_with_state(program, deadline=float("inf"))
    a, b = whole.result, split.result
    assert a.message == b.message and dual_passes_of(a) > 1
    assert a.fuel_kg == b.fuel_kg and a.lower_bound_kg == b.lower_bound_kg
    np.testing.assert_array_equal(a.battery_power_mw, b.battery_power_mw)
    assert whole.state is not None and split.state is not None
    np.testing.assert_array_equal(whole.state.data, split.state.data)


def test_a_dual_certified_state_starts_the_next_step_warm() -> None:
    mission = Mission(load_scenario("paper", sample_interval_s=60.0))
    first = solve_admm_with_state(mission.program)
    assert first.state is not None and dual_passes_of(first.result) > 0
    st = first.state
    # The state sits at the certified plan with the certificate's weights.
    np.testing.assert_array_equal(st.pb, first.result.battery_power_mw)
    np.testing.assert_array_equal(st.mass, first.result.mass_kg)
    assert np.all(np.isfinite(st.cert_weights))
    res = first.result
    program = mission.program_at(1, float(res.mass_kg[1]) + 0.5, float(res.energy_mj[0]) - 0.2)
    warm = solve_admm(program, warm_start=st.shifted(1))
    assert warm.status == SolverStatus.OPTIMAL and warm.iterations == 0
    assert "warm start" in warm.message
    opt = _optimum(program)
    assert warm.lower_bound_kg <= opt * (1 + 1e-9)
    assert warm.fuel_kg == pytest.approx(opt, rel=1e-5)


def test_the_message_names_the_passes() -> None:
    program = Mission(load_scenario("paper", sample_interval_s=600.0)).program
    res = solve_admm(program)
    assert res.message.startswith(f"certified by the dual in {dual_passes_of(res)} passes")
    off = solve_admm(program, AdmmSettings(eps_gap=0.0))  # no certificate: no dual either
    assert dual_passes_of(off) == 0 and off.iterations > 0
