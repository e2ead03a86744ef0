"""The nonconvex NLP (15)/(16) against the convex oracle, at the paper's delta = 60 s.

Tolerances. Without ``thrust_lift`` the NLP and (30) describe the same flight: the lift balance
gives alpha(m) exactly, so P_drv(m, alpha(m)) is eq. (26) (checked below to rounding). Their
optima then differ only by what the relaxation (27) and the change of variables could change,
which is nothing at an optimum, plus the solvers' tolerances. Measured: fuel within 1e-9
relative, plans within 2e-4 MW (the optimum is flat: moving 1e-4 MW between steps changes the
fuel by micrograms). The checks use 1e-6 relative on fuel (1.6 g of 1556 kg) and 2e-3 MW on
P_b: three orders above what is measured, far below the paper's 0.1 % differences between
strategies, so a wrong model term (e.g. a kinetic or density mismatch, ~1 %) cannot pass.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hybrid_em.mission import Mission
from hybrid_em.params import load_scenario
from hybrid_em.result import SolveResult, SolverStatus
from hybrid_em.solvers.nlp import NlpInputs, NlpSettings, _Nlp, solve_nlp
from hybrid_em.solvers.oracle import solve_oracle
from hybrid_em.studies.nlp_monte_carlo import monte_carlo_battery_sizes

FUEL_RTOL = 1e-6
PLAN_ATOL_MW = 2e-3
METHODS = ("ipopt", "slsqp")


def _mission(name: str = "paper", architecture: str = "parallel", **options: object) -> Mission:
    s = load_scenario(name, architecture=architecture)
    if options:
        s = s.replace(options=dataclasses.replace(s.options, **options))
    return Mission(s)


def _assert_matches(nlp: SolveResult, oracle: SolveResult) -> None:
    assert nlp.status == SolverStatus.OPTIMAL, nlp.message
    assert oracle.status == SolverStatus.OPTIMAL, oracle.message
    assert nlp.fuel_kg == pytest.approx(oracle.fuel_kg, rel=FUEL_RTOL)
    np.testing.assert_allclose(nlp.battery_power_mw, oracle.battery_power_mw, rtol=0,
                               atol=PLAN_ATOL_MW)
    # The NLP's own objective is the re-simulated plan's fuel: one model, not two.
    assert nlp.objective_iterate_kg == pytest.approx(nlp.fuel_kg, rel=FUEL_RTOL)
    # KKT: constraints met, stationarity with the solver's own multipliers.
    assert nlp.primal_residual < 1e-8
    assert nlp.dual_residual < 1e-4


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("architecture", ["parallel", "series"])
def test_nominal_instance_matches_oracle(architecture: str, method: str) -> None:
    mission = _mission(architecture=architecture)
    nlp = solve_nlp(mission, settings=NlpSettings(method=method))  # type: ignore[arg-type]
    _assert_matches(nlp, solve_oracle(mission.program))
    assert nlp.solver == f"nlp-{method}" and nlp.message.startswith(method.upper())
    assert nlp.iterations > 0
    assert nlp.architecture == architecture
    # Table I needs alpha above the aircraft's range at take-off: reported, not hidden.
    assert "leaves the range" in nlp.message


def test_lift_balance_reproduces_eq_26() -> None:
    """alpha from (11) substituted into (12) is the quadratic in mass of eq. (26)."""
    for name in ("paper", "authors-code"):
        mission = _mission(name)
        nlp = _Nlp(NlpInputs.from_mission(mission), NlpSettings())
        mass = np.linspace(42000.0, 38000.0, mission.n_steps)
        alpha = nlp.alpha_for(mass)
        np.testing.assert_allclose(alpha, mission.angle_of_attack_deg(mass), atol=1e-10)
        drive, _, _ = nlp.drive(mass, alpha)
        np.testing.assert_allclose(drive, mission.program.drive.power_mw(mass), rtol=0,
                                   atol=1e-9)


@pytest.mark.parametrize("method", METHODS)
def test_shrinking_horizon_and_windmilling(method: str) -> None:
    mission = _mission("authors-code", "series", windmilling=True)
    nlp = solve_nlp(mission, 41000.0, 900.0, step=20,
                    settings=NlpSettings(method=method))  # type: ignore[arg-type]
    assert nlp.horizon == mission.n_steps - 20
    _assert_matches(nlp, solve_oracle(mission.program_at(20, 41000.0, 900.0)))


@pytest.mark.parametrize("method", METHODS)
def test_program_only_form_matches_oracle(method: str) -> None:
    """From a bare program (a problem-v1 instance): drive power of eq. (26), no alpha."""
    program = _mission(architecture="series").program
    nlp = solve_nlp(program, settings=NlpSettings(method=method))  # type: ignore[arg-type]
    assert "eq. (26)" in nlp.message
    _assert_matches(nlp, solve_oracle(program))


def test_thrust_lift_changes_the_model_not_the_plan_much() -> None:
    """Keeping T sin(alpha) relieves the wing a little: less drag, less fuel in the NLP's own
    model; its plan, flown through (30)'s model, stays close to the optimum of (30). Both
    methods reach the same optimum of that (other) model."""
    mission = _mission("authors-code")
    oracle = solve_oracle(mission.program)
    nlp = solve_nlp(mission, settings=NlpSettings(thrust_lift=True))
    slsqp = solve_nlp(mission, settings=NlpSettings(thrust_lift=True, method="slsqp"))
    assert nlp.status == SolverStatus.OPTIMAL, nlp.message
    assert slsqp.status == SolverStatus.OPTIMAL, slsqp.message
    assert nlp.objective_iterate_kg == pytest.approx(slsqp.objective_iterate_kg, rel=FUEL_RTOL)
    assert nlp.primal_residual < 1e-8 and nlp.dual_residual < 1e-4
    assert nlp.objective_iterate_kg < oracle.fuel_kg
    assert nlp.objective_iterate_kg > 0.95 * oracle.fuel_kg
    assert nlp.fuel_kg == pytest.approx(oracle.fuel_kg, rel=1e-4)


@pytest.mark.parametrize("method", METHODS)
def test_iteration_limit_is_reported(method: str) -> None:
    result = solve_nlp(_mission(), settings=NlpSettings(
        max_iterations=2, method=method))  # type: ignore[arg-type]
    assert result.status == SolverStatus.MAX_ITERATIONS
    assert not result.success
    assert result.iterations == 2
    assert result.battery_power_mw.size == 60  # the last iterate's plan, still re-simulated


@pytest.mark.parametrize("bad", [{"max_iterations": 0}, {"max_iterations": 2.5},
                                 {"tolerance": 0.0}, {"tolerance": float("nan")},
                                 {"start": "random"}, {"method": "fmincon"}])
def test_settings_are_validated(bad: dict[str, object]) -> None:
    with pytest.raises(ValueError, match=next(iter(bad))):
        NlpSettings(**bad)  # type: ignore[arg-type]


def test_ipopt_prints_nothing(capfd: pytest.CaptureFixture[str]) -> None:
    """IPOPT writes from C: its banner, iteration log and timings must all be off."""
    result = solve_nlp(_mission(architecture="series").program)
    assert result.status == SolverStatus.OPTIMAL
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_infeasible_instance_is_reported() -> None:
    """Starting below E_low with a battery that cannot recharge: returned, not raised."""
    result = solve_nlp(_mission(), initial_energy_mj=100.0)
    assert result.status == SolverStatus.INFEASIBLE
    assert "E_low" in result.message


def test_step_out_of_range() -> None:
    with pytest.raises(ValueError, match="step"):
        solve_nlp(_mission(), step=60)


def test_monte_carlo_three_battery_sizes() -> None:
    calls: list[int] = []

    def counting_oracle(program):  # type: ignore[no-untyped-def]
        calls.append(program.horizon)
        return solve_oracle(program)

    mc = monte_carlo_battery_sizes(3, seed=1, solver=counting_oracle)
    assert calls == [60, 60, 60]
    assert mc.battery_mass_kg.shape == (3,)
    assert np.all((mc.battery_mass_kg >= 1000.0) & (mc.battery_mass_kg <= 3000.0))
    assert len(set(np.round(mc.battery_mass_kg))) == 3
    assert mc.nlp_load_time_s > 0.0  # CasADi and IPOPT loaded before the first clock
    assert all(s == SolverStatus.OPTIMAL for s in mc.nlp_status + mc.solver_status)
    assert mc.pointwise_error_mw.shape == (3, 60)
    assert np.all(mc.mean_abs_error_mw < 1e-4)
    # Far below the paper's 9.3e-5 MW^2, whose NLP also kept T sin(alpha) and used fmincon.
    assert mc.error_variance_mw2 < 1e-8
    np.testing.assert_allclose(mc.fuel_nlp_kg, mc.fuel_solver_kg, rtol=FUEL_RTOL)
    # A bigger battery saves fuel: the instances really differ.
    order = np.argsort(mc.battery_mass_kg)
    assert np.all(np.diff(mc.fuel_solver_kg[order]) < 0)


def test_single_threaded_blas_restores_thread_counts() -> None:
    from hybrid_em.solvers.blas import _controls, single_threaded

    before = [get() for get, _ in _controls()]
    with single_threaded():
        assert all(get() == 1 for get, _ in _controls())
    assert [get() for get, _ in _controls()] == before
