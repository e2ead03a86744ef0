"""ADMM's optimality certificate against the tight interior-point oracle.

- Validity: the Lagrangian bound (``admm.certificate.lower_bound``, and ``_bound_of``, the best
  of it with ADMM's energy multipliers and with weights refitted to a plan) never exceeds the
  optimum, whatever plan and multipliers it is given. The multipliers include near-optimal ones,
  so the bounds come close to the optimum and a wrong sign or term would show.
- Tightness: at the oracle's plan with ADMM's final energy multipliers the bound meets the
  optimum (reference missions).
- End to end on held-out instances (``instances.held_out_program``, outside the tuning set):
  ADMM stops certified, close to the optimum, and its duality gap bounds its error.

Run with -s to see the worst figures.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache, cached_property

import numpy as np
import pytest

from hybrid_em.mission import Mission
from hybrid_em.params import ModelOptions, PowertrainParams, Scenario, load_scenario
from hybrid_em.program import HorizonProgram, ProgramError
from hybrid_em.result import SolveResult, SolverStatus
from hybrid_em.solvers.admm import (
    AdmmSettings,
    certificate,
    layout,
    model,
    repair,
    solve_admm,
    solve_admm_with_state,
)
from hybrid_em.solvers.oracle import solve_oracle
from hybrid_em.studies.bench import TIGHT
from hybrid_em.studies.instances import held_out_program, random_program

VALID_RTOL = 1e-9
"""A bound may exceed the oracle's optimum by this much (relative): the oracle's tolerance."""
TIGHT_RTOL = 1e-6
FUEL_RTOL = 1e-5
ARCHS = ("parallel", "series")
HELD_OUT_SEEDS = range(30)
"""End-to-end instances: held_out_program(default_rng(seed)), the architecture by parity."""


def _tight_oracle(program: HorizonProgram) -> SolveResult:
    return solve_oracle(program, **TIGHT)


def _held_out(seed: int, architecture: str) -> tuple[HorizonProgram, SolveResult]:
    """A held-out program and its tight oracle solve (the generator's feasibility check)."""
    seen: list[SolveResult] = []

    def feasible(program: HorizonProgram) -> bool:
        seen.append(_tight_oracle(program))
        return seen[-1].status != SolverStatus.INFEASIBLE

    program = held_out_program(np.random.default_rng(seed), architecture, feasible=feasible)
    return program, seen[-1]


@dataclass(frozen=True)
class _Case:
    label: str
    program: HorizonProgram
    oracle: SolveResult

    @property
    def opt(self) -> float:
        return self.oracle.fuel_kg

    @cached_property
    def model(self) -> tuple[np.ndarray, np.ndarray]:
        return model.model_arrays(self.program)

    @cached_property
    def data(self) -> tuple[np.ndarray, np.ndarray]:
        """The bounds (layout.B_* rows) and the problem's scalars (layout.P_*)."""
        p = self.program
        lo, up = p.energy_bounds_mj
        prob = np.zeros(layout.PROBLEM_SCALARS)
        prob[[layout.P_M0, layout.P_E0, layout.P_E_LO, layout.P_E_UP, layout.P_STEP,
              layout.P_DELTA]] = (p.initial_mass_kg, p.initial_energy_mj, lo, up,
                                  p.n_systems * p.delta, p.delta)
        return p.bounds_rows, prob

    def simulate(self, pb: np.ndarray) -> np.ndarray:
        """(P_b, m, phi, E) of a plan repaired and flown by the kernel."""
        out = np.empty((layout.PLAN_ROWS, self.program.horizon))
        repair.simulate_plan(self.model, np.ascontiguousarray(pb, dtype=float), *self.data, out)
        return out

    def lower_bound(self, w: np.ndarray, pb: np.ndarray, mass: np.ndarray) -> float:
        n = self.program.horizon
        plan = np.zeros((layout.PLAN_ROWS, n))
        plan[layout.PLAN_PB], plan[layout.PLAN_MASS] = pb, mass
        return float(certificate.lower_bound(self.model, np.ascontiguousarray(w), plan,
                                             *self.data, np.empty(n), np.empty(n)))

    def bound_of(self, sigma3: float, lam3: np.ndarray, plan: np.ndarray,
                 w: np.ndarray | None = None) -> float:
        """``_bound_of`` with every refit (no early exit); the last weights go into w."""
        w = np.empty(self.program.horizon) if w is None else w
        return float(certificate._bound_of(self.model, float(sigma3),
                                           np.ascontiguousarray(lam3),
                                           np.ascontiguousarray(plan, dtype=float),
                                           *self.data, w, np.inf, certificate.FINAL_PASSES))

    @property
    def saturates(self) -> bool:
        """The optimal plan holds the gas turbine at its upper limit somewhere."""
        up = self.program.bounds.fuel_rate_up_kg_s
        return bool(np.any(self.oracle.fuel_rate_kg_s >= up * (1 - 1e-7)))


def _case(label: str, program: HorizonProgram, oracle: SolveResult | None = None,
          inaccurate: bool = False) -> _Case:
    """An instance with its tight oracle solve, which must be OPTIMAL (``inaccurate``: or
    INACCURATE; its fuel is still that of a feasible plan, so no bound may exceed it)."""
    oracle = oracle or _tight_oracle(program)
    allowed = (SolverStatus.OPTIMAL, SolverStatus.INACCURATE) if inaccurate else (
        SolverStatus.OPTIMAL,)
    assert oracle.status in allowed, f"{label}: oracle {oracle.message}"
    return _Case(label, program, oracle)


@cache
def _validity_cases() -> tuple[_Case, ...]:
    cases = []
    fig11 = PowertrainParams(gas_turbine_power_bounds_mw=(0.0, 3.0))
    quadratic = PowertrainParams(motor_kappa0_mw=0.01, motor_kappa1=1.05,
                                 motor_kappa2_per_mw=0.01, generator_nu2_per_mw=0.02,
                                 fuel_beta2_kg_s_mw2=0.003)
    for arch in ARCHS:
        cases.append(_case(f"paper {arch} 60 s",
                           Mission(Scenario(architecture=arch)).program))
        sc = Scenario(architecture=arch, powertrain=fig11,
                      options=ModelOptions(windmilling=True))
        cases.append(_case(f"Fig. 11 {arch} (3 MW, windmilling)", Mission(sc).program))
        sc = Scenario(architecture=arch, powertrain=quadratic, sample_interval_s=30.0)
        # Clarabel ends these 'optimal_inaccurate' at the tight tolerances (~1e-8 relative).
        cases.append(_case(f"quadratic maps {arch} 30 s", Mission(sc).program,
                           inaccurate=True))
    for seed in range(100, 124):
        arch = ARCHS[seed % 2]
        program = random_program(np.random.default_rng(seed), architecture=arch)
        cases.append(_case(f"tuning seed {seed} {arch} {program.delta:g} s", program))
    for seed in range(200, 224):
        arch = ARCHS[seed % 2]
        program, oracle = _held_out(seed, arch)
        label = f"held-out seed {seed} {arch} {program.delta:g} s" + (
            " windmilling" if program.windmilling else "")
        cases.append(_case(label, program, oracle))
    return tuple(cases)


def _random_walk(rng: np.random.Generator, n: int, scale: float) -> np.ndarray:
    walk = np.cumsum(rng.normal(size=n))
    return scale * walk / max(float(np.max(np.abs(walk))), 1e-12)


@pytest.mark.filterwarnings("ignore:Solution may be inaccurate")  # the quadratic-map cases
def test_bound_is_valid_for_any_plan_and_multipliers() -> None:
    """Every bound stays below the optimum: random plans (flown, with their own or perturbed
    masses), energy weights near ADMM's, perturbed, constant, rough and zero, and ``_bound_of``
    seeded with ADMM's, random and sparse energy multipliers."""
    cases = _validity_cases()
    assert {c.program.architecture for c in cases} == set(ARCHS)
    assert any(c.program.bounds.fixed.any() for c in cases), "no windmilling case"
    assert any(c.saturates for c in cases), "no saturated case"
    assert any(c.model[1][model.S_ARCH] != model.LINEAR for c in cases), "no non-linear map"
    failures = []
    worst = -np.inf
    worst_label = ""
    evaluations = 0
    near = 0
    for index, case in enumerate(cases):
        rng = np.random.default_rng(1000 + index)
        p = case.program
        n = p.horizon
        b = p.bounds
        lo, up = b.battery_power_low_mw, b.battery_power_up_mw
        # Near-optimal multipliers: ADMM's, and the weights _bound_of fits from them at the
        # oracle's plan (its w is written in place).
        state = solve_admm_with_state(p).state
        sigma3 = float(state.sigma[2]) if state is not None else 1.0
        lam3 = state.lam[2].copy() if state is not None else np.zeros(n)
        w_admm = p.delta * np.cumsum((sigma3 * lam3)[::-1])[::-1]
        optimal = case.simulate(case.oracle.battery_power_mw)
        w_fit = np.empty(n)
        case.bound_of(sigma3, lam3, optimal, w_fit)
        scale = max(float(np.max(np.abs(w_fit))), 1e-3)
        span = up - lo
        plans = [optimal, case.simulate(lo), case.simulate(up)]
        plans += [case.simulate(rng.uniform(lo, up)) for _ in range(3)]
        plans += [case.simulate(case.oracle.battery_power_mw + 0.05 * span * rng.normal(size=n))
                  for _ in range(3)]
        best = -np.inf
        for plan in plans:
            pb, mass = plan[0], plan[1]
            masses = [mass, mass * (1.0 + 0.01 * rng.normal(size=n)),
                      mass + rng.uniform(-500.0, 500.0)]
            weights = [w_fit, w_admm, w_fit * (1.0 + 0.05 * rng.normal(size=n)),
                       w_fit + _random_walk(rng, n, 0.02 * scale),
                       np.full(n, rng.uniform(-0.5, 1.5) * scale),
                       rng.normal(0.0, scale, n), np.zeros(n)]
            values = [(f"lower_bound w#{j} mass#{i}", case.lower_bound(w, pb, m))
                      for i, m in enumerate(masses) for j, w in enumerate(weights)]
            y3_sparse = np.zeros(n)
            picks = rng.choice(n, size=min(3, n), replace=False)
            y3_sparse[picks] = rng.normal(0.0, scale / p.delta, picks.size)
            for j, (s3, l3) in enumerate((
                    (sigma3, lam3),
                    (sigma3 * 10 ** rng.uniform(-2, 2), lam3 * (1 + 0.1 * rng.normal(size=n))),
                    (10 ** rng.uniform(-3, 3), rng.normal(0.0, 1.0, n)),
                    (1.0, y3_sparse),
                    (1.0, np.zeros(n)))):
                values.append((f"_bound_of lam3#{j}", case.bound_of(s3, l3, plan)))
            for what, value in values:
                evaluations += 1
                excess = (value - case.opt) / case.opt
                best = max(best, value)
                if excess > worst:
                    worst, worst_label = excess, f"{case.label}: {what}"
                if not value <= case.opt * (1.0 + VALID_RTOL):  # NaN fails too
                    failures.append(f"{case.label}: {what}: bound {value!r} > optimum "
                                    f"{case.opt!r} (relative {excess:.3e})")
        if best >= case.opt * (1.0 - TIGHT_RTOL):
            near += 1
        # Not vacuous: the best multipliers bring the bound close to the optimum.
        if not best >= case.opt * (1.0 - 1e-4):
            failures.append(f"{case.label}: best bound {best!r} is far below the optimum "
                            f"{case.opt!r} (the check would be vacuous)")
    print(f"\nvalidity: {evaluations} bounds on {len(cases)} instances; largest "
          f"(bound - optimum)/optimum = {worst:.3e} ({worst_label}); {near} instances with a "
          f"bound within {TIGHT_RTOL:g} of the optimum")
    assert not failures, "\n".join(failures[:20])


TIGHTNESS_CASES = [
    ("parallel", 60.0), ("parallel", 10.0), ("series", 60.0),
    ("series", 10.0),
]


@pytest.mark.parametrize(("architecture", "delta"), TIGHTNESS_CASES)
def test_bound_is_tight_at_the_optimum(architecture: str, delta: float) -> None:
    """At the oracle's plan, with ADMM's final energy multipliers, the bound meets the optimum."""
    program = Mission(load_scenario("paper", architecture=architecture,
                                    sample_interval_s=delta)).program
    case = _case(f"paper {architecture} {delta:g} s", program)
    outcome = solve_admm_with_state(program)
    assert outcome.state is not None, outcome.result.message
    st = outcome.state
    bound = case.bound_of(float(st.sigma[2]), st.lam[2],
                          case.simulate(case.oracle.battery_power_mw))
    rel = (case.opt - bound) / case.opt
    print(f"\n{case.label}: (optimum - bound at the optimum)/optimum = {rel:.3e}; ADMM "
          f"{outcome.result.status.label} in {outcome.result.iterations} iterations, gap "
          f"{outcome.result.duality_gap_kg / outcome.result.fuel_kg:.2e}")
    assert bound <= case.opt * (1.0 + VALID_RTOL)
    assert rel <= TIGHT_RTOL


@pytest.mark.parametrize(("architecture", "delta", "k"),
                         [("series", 10.0, 300), ("parallel", 60.0, 40)])
def test_refit_is_tight_where_the_optimum_sits_at_the_rate_floor(architecture: str,
                                                                 delta: float, k: int) -> None:
    """Late in the descent the optimal plan holds most fuel rates at their floor, with the
    battery just at the power that meets it: the sum of the dual's minimisers is flat or jumps
    there. From energy weights 0 (a warm start after a trivial step has no multipliers) the
    refits at the oracle's plan must still reach the optimum: the fit brackets and bisects such
    segments rather than stay at its starting value (4e-4 below the optimum here)."""
    mission = Mission(load_scenario("paper", architecture=architecture,
                                    sample_interval_s=delta))
    whole = _tight_oracle(mission.program)
    program = mission.program_at(k, float(whole.mass_kg[k]), float(whole.energy_mj[k - 1]))
    case = _case(f"{architecture} {delta:g} s from step {k}", program)
    plan = case.simulate(case.oracle.battery_power_mw)
    at_floor = plan[2] <= program.bounds.fuel_rate_low_kg_s * (1 + 1e-7)
    assert at_floor.sum() >= program.horizon // 2  # the case this is about
    zeros = np.zeros(program.horizon)
    rel = (case.opt - case.bound_of(1.0, zeros, plan)) / case.opt
    print(f"\n{case.label}: {int(at_floor.sum())} of {program.horizon} steps at the rate "
          f"floor; (optimum - bound)/optimum = {rel:.2e} after {certificate.FINAL_PASSES} passes "
          f"from w = 0")
    assert rel >= -VALID_RTOL
    assert rel <= TIGHT_RTOL


def test_a_certified_warm_start_passes_its_weights_on() -> None:
    """The state after a solve certified at its warm start carries the certificate's energy
    weights (``AdmmState.cert_weights``), which bound the plan they certified within the gap;
    after a solve that iterated the row is NaN (the ADMM's multipliers are the fresher)."""
    mission = Mission(load_scenario("paper", sample_interval_s=60.0))
    first = solve_admm_with_state(mission.program, AdmmSettings(dual_passes=0))
    assert first.state is not None and first.result.iterations > 0
    assert np.all(np.isnan(first.state.cert_weights))
    res = first.result
    program = mission.program_at(1, float(res.mass_kg[1]) + 0.5, float(res.energy_mj[0]) - 0.2)
    warm = solve_admm_with_state(program, warm_start=first.state.shifted(1))
    assert warm.result.iterations == 0 and "warm start" in warm.result.message
    assert warm.state is not None
    w = warm.state.cert_weights
    assert np.all(np.isfinite(w))
    case = _case("paper parallel 60 s, step 1", program)
    bound = case.lower_bound(w, warm.result.battery_power_mw, warm.result.mass_kg)
    assert bound == pytest.approx(warm.result.lower_bound_kg, rel=1e-12)
    assert bound <= case.opt * (1 + VALID_RTOL)
    assert warm.result.fuel_kg - bound <= 1e-5 * bound


def test_admm_certified_on_held_out_instances() -> None:
    failures = []
    rows = []
    windmilling = saturated = 0
    for seed in HELD_OUT_SEEDS:
        arch = ARCHS[seed % 2]
        program, oracle = _held_out(seed, arch)
        label = f"seed {seed} ({arch}, delta {program.delta:g} s" + (
            ", windmilling)" if program.windmilling else ")")
        if oracle.status != SolverStatus.OPTIMAL:
            failures.append(f"{label}: oracle {oracle.status.label}: {oracle.message}")
            continue
        case = _Case(label, program, oracle)
        windmilling += bool(program.bounds.fixed.any())
        saturated += case.saturates
        opt = oracle.fuel_kg
        res = solve_admm(program)
        err = (res.fuel_kg - opt) / opt
        excess = (res.lower_bound_kg - opt) / opt
        slack = (res.duality_gap_kg - (res.fuel_kg - opt)) / opt
        rows.append((seed, arch, program.delta, res.iterations, err, excess,
                     res.duality_gap_kg / opt, slack))
        problems = []
        if res.status != SolverStatus.OPTIMAL:
            problems.append(f"status {res.status.label} ({res.message})")
        if not abs(err) <= FUEL_RTOL:
            problems.append(f"fuel error {err:.3e}")
        if not res.lower_bound_kg <= opt * (1.0 + VALID_RTOL):
            problems.append(f"lower bound above the optimum by {excess:.3e}")
        if not res.duality_gap_kg >= 0.0:
            problems.append(f"gap {res.duality_gap_kg!r} < 0")
        if not res.fuel_kg - opt <= res.duality_gap_kg + VALID_RTOL * opt:
            problems.append(f"error {err:.3e} exceeds the certified gap "
                            f"{res.duality_gap_kg / opt:.3e}")
        if problems:
            failures.append(f"{label} after {res.iterations} iterations: "
                            + "; ".join(problems))
    finite = [r for r in rows if np.isfinite(r[4]) and np.isfinite(r[6])]
    print(f"\nheld-out: {len(rows)} instances ({windmilling} windmilling, {saturated} "
          f"saturated), {len(failures)} failing")
    if finite:
        def worst(k: int, sign: float = 1.0) -> str:
            r = max(finite, key=lambda r: sign * r[k])
            return f"{r[k]:.3e} (seed {r[0]}, {r[1]}, delta {r[2]:g} s)"

        print(f"  worst |fuel - optimum|/optimum: "
              f"{max(abs(r[4]) for r in finite):.3e}; largest {worst(4)}")
        print(f"  largest (bound - optimum)/optimum: {worst(5)}")
        print(f"  largest gap/optimum: {worst(6)}")
        print(f"  smallest (gap - error)/optimum: {worst(7, -1.0)}")
        most = max(finite, key=lambda r: r[3])
        print(f"  most iterations: {most[3]} (seed {most[0]}, {most[1]}, delta {most[2]:g} s)")
    for f in failures:
        print(f"  FAIL {f}")
    assert not failures, "\n".join(failures)


def test_a_plan_a_little_over_its_rate_limit_is_flown_within_it() -> None:
    """Held-out seed 11 holds the gas turbine at its limit for its first steps: an iterate
    near the optimum has those fuel rates a little over their bound (the mass its own errors
    leave). Flown, such a plan draws the battery power that brings them down to it, within
    the power and energy bounds, and costs no more than the optimum's error; a plan within
    its bounds flies unchanged."""
    program, oracle = _held_out(11, "series")
    case = _case("held-out seed 11 series", program, oracle)
    assert case.saturates  # the case this is about
    up = program.bounds.fuel_rate_up_kg_s
    at_limit = oracle.fuel_rate_kg_s >= up * (1 - 1e-7)
    flown = case.simulate(oracle.battery_power_mw)
    assert np.max(flown[layout.PLAN_PHI] - up) <= 1e-12
    short = oracle.battery_power_mw - 1e-5 * at_limit  # over the limit where it binds
    # The plan as it is, without the flight's correction, is over the limit.
    assert np.max(program.simulate(short).fuel_rate_kg_s - up) > 1e-7
    out = np.empty((layout.PLAN_ROWS, program.horizon))
    fuel, _, excess = repair.simulate_plan(case.model, short, *case.data, out)
    assert excess <= 1e-12
    assert np.all(out[layout.PLAN_PB] >= short - 1e-15)
    assert np.all(out[layout.PLAN_PB] <= program.bounds.battery_power_up_mw)
    lo, hi = program.energy_bounds_mj
    assert np.all(out[layout.PLAN_ENERGY] >= lo - 1e-9)
    assert np.all(out[layout.PLAN_ENERGY] <= hi + 1e-9)
    assert abs(fuel - oracle.fuel_kg) <= 1e-7 * oracle.fuel_kg
    # A plan under the limit: flown as repaired (the energy bounds only).
    more = oracle.battery_power_mw + 1e-4 * at_limit
    assert np.max(program.simulate(more).fuel_rate_kg_s - up) < 0.0
    repaired = np.empty(program.horizon)
    b = program.bounds
    repair.repair_plan(more, b.battery_power_low_mw, b.battery_power_up_mw,
                       program.initial_energy_mj, lo, hi, program.delta, repaired)
    assert np.array_equal(case.simulate(more)[layout.PLAN_PB], repaired)


def test_held_out_generator_is_outside_the_tuning_set() -> None:
    deltas = set()
    for seed in range(12):
        program = held_out_program(np.random.default_rng(seed), feasible=None)
        deltas.add(program.delta)
        assert program.delta in (15.0, 20.0, 45.0, 90.0)
        assert 3.0 <= program.gas_turbine_power_bounds_mw[1] <= 5.0
        assert 34000.0 <= program.initial_mass_kg <= 48000.0
        assert 0.005 <= program.resistance_ohm <= 0.12
        assert 0.04 <= float(program.fuel_map.c1) <= 0.14
        battery_kg = program.energy_bounds_mj[1] / (0.85 * 0.875)
        assert 200.0 <= battery_kg <= 4000.0
    assert len(deltas) > 1
    # Reproducible for a seed; a rejecting check redraws until it gives up.
    again = held_out_program(np.random.default_rng(11), feasible=None)
    assert (again.architecture, again.delta, again.initial_mass_kg, again.resistance_ohm) == (
        program.architecture, program.delta, program.initial_mass_kg, program.resistance_ohm)
    with pytest.raises(ProgramError, match="no feasible draw in 3 tries"):
        held_out_program(np.random.default_rng(0), max_tries=3, feasible=lambda p: False)


@pytest.mark.parametrize("architecture", ARCHS)
def test_warm_starts_certified_without_iterating_are_within_the_gap(architecture: str) -> None:
    """The noisy closed loop of the bench: the steps ADMM certifies at its warm start, before
    any iteration (admm.warm.warm_certificate), have a bound below the tight optimum and a
    plan within the gap of it, like every certified solve."""
    from hybrid_em.mpc import ShrinkingHorizonMPC
    from hybrid_em.plant import MeasuredPlant, PredictionModelPlant, SensorNoise

    mission = Mission(load_scenario("paper", architecture=architecture,
                                    sample_interval_s=60.0))
    plant = MeasuredPlant(PredictionModelPlant(mission), SensorNoise(1.0, 0.5, 0))
    mpc = ShrinkingHorizonMPC(mission)
    state = plant.reset()
    at_start = warm = 0
    while not state.final and state.step < 40:
        decision = mpc.step(state.step, state.mass_kg, state.energy_mj)
        res = decision.primary
        warm += state.step > 0 and res.status == SolverStatus.OPTIMAL
        if res.status == SolverStatus.OPTIMAL and res.iterations == 0:
            at_start += state.step > 0
            # Step 0 is cold: the dual's search certifies it.
            assert ("warm start" if state.step else "by the dual") in res.message
            ref = solve_oracle(mission.program_at(state.step, state.mass_kg, state.energy_mj),
                               "CLARABEL", **TIGHT)
            assert ref.status == SolverStatus.OPTIMAL
            assert res.lower_bound_kg <= ref.fuel_kg * (1 + VALID_RTOL), state.step
            assert res.duality_gap_kg == pytest.approx(res.fuel_kg - res.lower_bound_kg)
            assert res.duality_gap_kg <= 1e-5 * res.lower_bound_kg
            assert res.fuel_kg == pytest.approx(ref.fuel_kg, rel=FUEL_RTOL), state.step
        state = plant.advance(decision.setpoint)
    # The point of it: warm starts need no iteration (all 39 non-trivial ones when written).
    assert at_start >= 0.9 * warm, (at_start, warm)


def test_respread_spends_the_surplus_on_free_steps() -> None:
    from hybrid_em.solvers.admm.warm import respread

    lo, up = np.zeros(4), np.full(4, 2.0)
    pb = np.array([0.0, 1.0, 1.0, 2.0])  # two free steps
    phi, phi_lo = np.full(4, 0.5), np.full(4, 0.1)
    out = np.empty(4)
    for aware in (True, False):
        # e0 = 10, delta = 1: the plan uses 4 and would end at 6; planned to end at 5.
        respread(pb, phi, lo, up, phi_lo, 10.0, 1.0, 5.0, aware, out)
        assert np.array_equal(out, [0.0, 1.5, 1.5, 2.0])
        respread(pb, phi, lo, up, phi_lo, 10.0, 1.0, 9.0, aware, out)  # a deficit of 3
        assert np.array_equal(out, [0.0, 0.0, 0.0, 2.0])
    # Step 2's fuel rate at its floor: more battery power saves no fuel there.
    phi[2] = phi_lo[2]
    respread(pb, phi, lo, up, phi_lo, 10.0, 1.0, 5.0, True, out)
    assert np.array_equal(out, [0.0, 2.0, 1.0, 2.0])
    respread(pb, phi, lo, up, phi_lo, 10.0, 1.0, 5.0, False, out)
    assert np.array_equal(out, [0.0, 1.5, 1.5, 2.0])
