"""ADMM for the convex program (30), as Section V intends, with the corrections of its errata.

Splitting (31) with x = (chi, xi, zeta, E, phi), z = (m, P_b) and the constraints, each paired
with its own penalty sigma_n and scaled multiplier lambda_n:

1. chi - xi + f_phi(m, P_b) = 0      chi >= 0 (epigraph slack)
2. m - m0 + n*delta*L_strict*xi = 0   mass at the start of each step, driven by all n systems
3. E - E0 + delta*L*zeta = 0          energy after each step, E_1 ... E_N bounded
4. xi - phi = 0                        phi within its bounds
5. zeta - P_b = 0                      P_b within its bounds

The objective is n*delta*sum(xi). Updates run in the paper's Gauss-Seidel order chi, xi, zeta,
E, P_b, phi, m, then the multipliers. The xi and zeta systems have the structure
a*I + b*L^T L, which factors as L^T (a*D^T D + b*S) L with D = L^-1 bidiagonal: a tridiagonal
Cholesky factor, kept until a penalty changes, solves them in O(N). The scalar P_b and m
sub-problems are not convex when chi - xi + f_phi + lambda_1 < 0, so they take safeguarded
(Gauss-Newton) steps; with linear maps as branch-free loops over the horizon.

Penalties start scaled by the problem's magnitudes (the running-sum rows by sqrt(N) times one
step's); the adaptive rule (F_sigma, tau_max, mu) is bounded and rescales the scaled multipliers
by sigma_old/sigma_new. The solve stops on a certificate: the best feasible repaired plan's fuel
minus a Lagrangian lower bound within eps_gap of the bound (the residual rule, a stall and the
iteration cap are fall-backs). The plan returned is that best plan, re-simulated forward; the
reported fuel is that plan's, never the iterate's own objective.

Before any iteration, a cold solve (and a warm start its own certificate does not close) runs
the dual's search (warm.dual_search, ``AdmmSettings.dual_passes``): the certificate's weight
fits and level plan, flown and bounded pass after pass; it certifies the Table I instances in
3-4 passes, and when it does not certify the iterations start from its plan and bound. The
whole solve is two calls into the compiled kernels (:mod:`.warm` for the set-up and the
dual's search, :mod:`.iteration` for the iterations).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np

from ...program import HorizonProgram, Trajectory, summarise_violations
from ...result import USABLE, SolveResult, SolverStatus
from ..plan import FEASIBILITY_TOL_KG_S as FEASIBILITY_TOL_KG_S_PLAN
from ..plan import (
    FEASIBILITY_TOL_MJ,
    FEASIBILITY_TOL_MW,
    energy_check_message,
    failed_result,
    make_result,
    new_result,
    repair_battery_plan,
    result_template,
)
from .certificate import closing_bound
from .iteration import run as run_kernel
from .layout import (
    CERT_WEIGHTS,
    CHECK_ABOVE_UP,
    CHECK_BELOW_LOW,
    CHECK_OPEN,
    CHECK_TRIVIAL,
    CHI,
    ENERGY,
    F_ALPHA,
    F_ENTRIES,
    F_EPS_ABS,
    F_EPS_GAP,
    F_EPS_REL,
    F_FEAS_TOL,
    F_MU,
    F_STALL_TOL,
    F_TAU_MAX,
    I_CHECK,
    I_ENTRIES,
    I_GAP,
    I_MAX_ITER,
    I_NEWTON,
    I_PENALTY,
    I_RULE,
    I_STALL,
    I_USE_GAP,
    LAM1,
    LAM3,
    MASS,
    O_BEST_ITER,
    O_BOUND,
    O_CHANGES,
    O_FUEL,
    O_ITER,
    O_OBJECTIVE,
    O_R,
    O_S,
    P_DELTA,
    P_E0,
    P_E_LO,
    P_E_UP,
    P_STEP,
    PB,
    PHI,
    PLAN_ENERGY,
    PLAN_MASS,
    PLAN_PB,
    PLAN_PHI,
    PLAN_ROWS,
    PROBLEM_SCALARS,
    SCRATCH_ROWS,
    SIG_NOW,
    STATE_ROWS,
    STOP_GAP,
    STOP_NON_FINITE,
    STOP_PAUSED,
    STOP_RESIDUALS,
    STOP_STALL,
    XI,
    ZETA,
    fresh_info,
    fresh_penalties,
)
from .model import model_source
from .repair import (
    SPLIT_BATTERY_OUT,
    SPLIT_DRIVE,
    SPLIT_ELECTRICAL,
    SPLIT_GAS_TURBINE,
    SPLIT_GENERATOR,
    SPLIT_MOTOR,
    finish,
)
from .warm import (
    FIG_PROBLEM,
    FIGURES,
    OUT_BEST,
    OUT_ENERGY,
    OUT_MODEL,
    OUT_ROWS,
    OUT_SPLIT,
    OUT_STATE,
    OUT_WEIGHTS,
    begin,
    certified_state,
    dual_search,
)

NAME = "admm"
RULES = ("shared", "rows")
"""AdmmSettings.penalty_rule's values, in the order of layout's RULE_* codes."""
DUAL_CERTIFIED = "by the dual in {passes} passes"
"""How a result's message says that the dual's search certified it (see dual_passes_of)."""
FEASIBILITY_TOL_KG_S = 1e-12
"""A repaired plan whose fuel rate exceeds its upper bound by more is not a candidate."""


@dataclass(frozen=True)
class AdmmSettings:
    """Settings of the ADMM solver; validated on construction."""

    eps_abs: float = 0.0
    """Absolute tolerance (scaled by sqrt of the block size)."""
    eps_rel: float = 1e-6
    """Relative tolerance on the primal and dual residuals."""
    max_iterations: int = 20000
    check_interval: int = 10
    """Residuals and the stopping rule are evaluated every this many iterations."""
    penalty_update_interval: int = 10
    """F_sigma: iterations between adaptive penalty updates; 0 switches the rule off."""
    tau_max: float = 4.0
    """Largest factor of one penalty update."""
    mu: float = 3.0
    """A penalty changes when its row's primal and dual residuals differ by more than mu."""
    penalty_rule: str = "rows"
    """"rows": each row's primal residual balanced against the row's own dual residual (the
    change of its second block, f_phi, m, E, phi or P_b, over the last iteration), a row's
    largest factor halved (in log) whenever its direction reverses; "shared": every row's
    against the one dual residual of (m, P_b), Section V's rule (the authors' code: F_sigma
    20, tau_max 2, mu 5; over-relaxation 1.6 was tuned with it). The defaults were tuned
    together on the tuning set and checked on held-out instances (docs/performance.md,
    "series iterations")."""
    sigma_range: float = 1e3
    """Adapted penalties stay within [1/range, range] times their initial values."""
    penalty_weights: tuple[float, float, float, float, float] | None = None
    """Multipliers of the scaled penalties; None: DEFAULT_WEIGHTS of the architecture."""
    newton_steps: int = 2
    """Newton (Gauss-Newton) steps per z sub-problem and iteration; one stalls near 1e-4
    relative error (errata). Linear maps run their vectorised loops at 2 only, any other count
    the per-step path of the other maps."""
    over_relaxation: float = 1.8
    """alpha of over-relaxation (1 = none; tuned with the penalty rule above)."""
    stall_window: int = 2000
    """Stop as stalled when the repaired fuel has not improved by stall_tolerance over this
    many iterations (0 disables)."""
    stall_tolerance: float = 1e-9
    eps_gap: float = 1e-5
    """Certified stop: the best repaired plan's fuel minus the Lagrangian lower bound, relative
    to the bound (so the plan is within eps_gap of the optimum); 0 switches the certificate off
    (residual rule and limits only)."""
    time_limit_s: float = math.inf
    """Wall-clock limit per solve (s, from the problem in memory): when reached, the best
    feasible plan so far is returned as TIME_LIMIT with its gap; inf: none."""
    gap_interval: int = 40
    """Iterations between evaluations of the lower bound; it is also evaluated at the first
    check and at every check once the plan's fuel has settled."""
    dual_passes: int = 8
    """Passes of the dual's search (warm.dual_search: the certificate's weight fits and
    level plan) before any iteration, from the cold start or after a warm start's own
    certificate fails; the iterations start from its best plan and bound when it does not
    certify. 0: the iterations alone. Needs eps_gap > 0."""

    @cached_property
    def kernel_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """The settings as iteration.run takes them (layout's F_* and I_* entries); built
        once."""
        fset = np.empty(F_ENTRIES)
        for key, value in ((F_EPS_ABS, self.eps_abs), (F_EPS_REL, self.eps_rel),
                           (F_EPS_GAP, self.eps_gap), (F_ALPHA, self.over_relaxation),
                           (F_TAU_MAX, self.tau_max), (F_MU, self.mu),
                           (F_STALL_TOL, self.stall_tolerance),
                           (F_FEAS_TOL, FEASIBILITY_TOL_KG_S)):
            fset[key] = value
        iset = np.empty(I_ENTRIES, dtype=np.int64)
        for key, count in ((I_MAX_ITER, self.max_iterations), (I_CHECK, self.check_interval),
                           (I_GAP, self.gap_interval),
                           (I_PENALTY, self.penalty_update_interval),
                           (I_NEWTON, self.newton_steps), (I_STALL, self.stall_window),
                           (I_USE_GAP, int(self.eps_gap > 0)),
                           (I_RULE, RULES.index(self.penalty_rule))):
            iset[key] = count
        return fset, iset

    def __post_init__(self) -> None:
        def bad(key: str, value: object, rule: str) -> None:
            raise ValueError(f"admm.{key}={value!r}: {rule}")

        for key in ("eps_abs", "eps_rel"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v >= 0):
                bad(key, v, "must be a finite number >= 0")
        if self.eps_abs == 0 and self.eps_rel == 0:
            bad("eps_rel", self.eps_rel, "eps_abs and eps_rel cannot both be 0")
        if not (math.isfinite(self.eps_gap) and self.eps_gap >= 0):
            bad("eps_gap", self.eps_gap, "must be a finite number >= 0")
        for key in ("max_iterations", "check_interval", "newton_steps", "gap_interval"):
            if getattr(self, key) < 1:
                bad(key, getattr(self, key), "must be >= 1")
        for key in ("penalty_update_interval", "stall_window", "dual_passes"):
            if getattr(self, key) < 0:
                bad(key, getattr(self, key), "must be >= 0")
        if self.tau_max <= 1:
            bad("tau_max", self.tau_max, "must be > 1")
        if self.mu <= 1:
            bad("mu", self.mu, "must be > 1")
        if self.penalty_rule not in RULES:
            bad("penalty_rule", self.penalty_rule, f"must be one of {list(RULES)}")
        if self.sigma_range < 1:
            bad("sigma_range", self.sigma_range, "must be >= 1")
        if self.penalty_weights is not None and (len(self.penalty_weights) != 5 or not all(
                math.isfinite(w) and w > 0 for w in self.penalty_weights)):
            bad("penalty_weights", self.penalty_weights, "must be five numbers > 0")
        if not 0 < self.over_relaxation < 2:
            bad("over_relaxation", self.over_relaxation, "must be in (0, 2)")
        if not self.time_limit_s > 0:
            bad("time_limit_s", self.time_limit_s, "must be > 0 (inf: no limit)")
        if self.stall_tolerance < 0:
            bad("stall_tolerance", self.stall_tolerance, "must be >= 0")


DEFAULT_WEIGHTS = {"parallel": (10.0, 0.1, 0.03, 10.0, 0.1),
                   "series": (5.0, 0.15, 0.5, 5.0, 0.15)}
"""Penalty weights (rows 1-5) tuned on the reference missions at N = 60, 360 and 3600 and the
tuning set; the series missions want heavier energy and battery-power rows (E_up binds at
take-off there). Series' were halved with the row-by-row rule (fewer iterations on the tuning
set, at long horizons and on held-out instances); halving or doubling any of parallel's
brought no gain there."""


DEFAULT_SETTINGS = AdmmSettings()


def _row(i: int, doc: str) -> Any:
    """A property viewing row ``i`` of ``AdmmState.data``."""
    return property(lambda self: self.data[i], doc=doc)


@dataclass
class AdmmState:
    """Iterate of the solver: primal blocks, scaled multipliers and penalties (warm starts).

    One STATE_ROWS x N array (layout's rows) holds chi, xi, zeta, E, phi, m, P_b, the five
    scaled multipliers and the energy weights of the certificate that ended the solve
    (CERT_WEIGHTS; NaN after iterations); the attributes are views of its rows, so a shifted
    copy for the next MPC step is one copy. ``sigma`` (the five penalties) is never written
    in place: a solve's state and the states shifted from it may share it.
    """

    data: np.ndarray
    sigma: np.ndarray

    chi = _row(CHI, "chi, the epigraph slack of constraint 1")
    xi = _row(XI, "xi, the fuel rates of the objective and the mass recursion")
    zeta = _row(ZETA, "zeta, the battery powers of the energy recursion")
    energy = _row(ENERGY, "E_1 ... E_N (MJ)")
    phi = _row(PHI, "phi, the fuel rates within their bounds (kg/s)")
    mass = _row(MASS, "m, the masses at the start of each step (kg)")
    pb = _row(PB, "P_b, the battery powers within their bounds (MW)")
    cert_weights = _row(CERT_WEIGHTS, "the energy weights of the certificate that ended "
                                         "the last solve (NaN when it iterated)")

    @property
    def lam(self) -> list[np.ndarray]:
        """The scaled multipliers lambda_1 ... lambda_5."""
        return [self.data[LAM1 + k] for k in range(5)]

    def shifted(self, k: int = 1) -> AdmmState:
        """A copy with its first k steps dropped (the next shrinking-horizon problem), its
        penalties shared."""
        return AdmmState(np.ascontiguousarray(self.data[:, k:]), self.sigma)


@dataclass(frozen=True)
class AdmmOutcome:
    """The result with the final state, for warm-starting the next solve."""

    result: SolveResult
    state: AdmmState | None = field(default=None, compare=False)


# -------------------------------------------------------------------------------- solver


def _initial_penalties(program: HorizonProgram, settings: AdmmSettings, fuel_rate_kg_s: float,
                       power_mw: float) -> np.ndarray:
    """Each term of the augmented Lagrangian of the order of one step's fuel at the start.

    Residual scales: the fuel rate phi_s (rows 1 and 4) and battery power P_s (row 5) of the
    problem (repair.start_values); the mass and energy rows are running sums over the
    horizon, whose errors add up like a random walk, so their scales are sqrt(N) times one
    step's mass burnt n*delta*phi_s (row 2) and energy used delta*P_s (row 3). Each penalty is
    (step fuel)/(scale)^2 times its weight. Scaled by the step alone, sigma_2 and sigma_3 grew
    as 1/delta and iterations grew with N.
    """
    weights = settings.penalty_weights or DEFAULT_WEIGHTS[program.architecture]
    step = program.n_systems * program.delta
    root = math.sqrt(program.horizon)
    j = step * fuel_rate_kg_s
    s_m = root * step * fuel_rate_kg_s
    s_e = root * program.delta * power_mw
    w1, w2, w3, w4, w5 = weights
    return np.array((j / fuel_rate_kg_s**2 * w1, j / s_m**2 * w2, j / s_e**2 * w3,
                     j / fuel_rate_kg_s**2 * w4, j / power_mw**2 * w5))


def compile_kernel() -> float:
    """Compile (or load from numba's cache) the ADMM kernel now; returns the seconds it took.

    The first solve in a process otherwise pays it (several seconds on a fresh machine, then
    cached on disk): a node calls this at start-up, before the first state arrives.
    """
    from ...mission import Mission
    from ...params import Scenario

    t0 = time.perf_counter()
    program = Mission(Scenario(sample_interval_s=600.0)).program  # 6 steps, not trivial
    out = solve_admm_with_state(program, AdmmSettings(max_iterations=10, check_interval=10,
                                                      dual_passes=0))
    if out.result.iterations == 0 or out.state is None:  # pragma: no cover - it iterates
        raise RuntimeError(f"kernel warm-up did not iterate: {out.result.message}")
    # The dual's search, within one call and (a deadline) one pass per call.
    solve_admm_with_state(program)
    solve_admm_with_state(program, deadline=math.inf)
    # A warm start on a shrinking-horizon tail: the compiled tail and warm-start checks.
    solve_admm_with_state(program.tail(1, program.initial_mass_kg, program.initial_energy_mj),
                          warm_start=out.state.shifted(1))
    # The trivial path's compiled calls too (else the first trivial MPC step loads them).
    big = Scenario(sample_interval_s=600.0)
    big = dataclasses.replace(big, battery=dataclasses.replace(big.battery, mass_kg=20000.0))
    if solve_admm(Mission(big).program).status != SolverStatus.TRIVIAL:  # pragma: no cover
        raise RuntimeError("kernel warm-up: the trivial instance was not trivial")
    return time.perf_counter() - t0


def solve_admm(program: HorizonProgram, settings: AdmmSettings | None = None,
               warm_start: AdmmState | None = None) -> SolveResult:
    """Solve (30) by ADMM; see :func:`solve_admm_with_state` for warm starts."""
    return solve_admm_with_state(program, settings, warm_start).result


def solve_admm_with_state(program: HorizonProgram, settings: AdmmSettings | None = None,
                          warm_start: AdmmState | None = None,
                          deadline: float | None = None) -> AdmmOutcome:
    """Solve (30) by ADMM from the paper's start or a warm start; return the final state too.

    Set-up (with, from a warm start, the certificate of the shifted plan before any
    iteration: warm.begin), the iterations with the certificate, and the flown plan's
    figures are compiled calls: a warm-started step costs little more than its iterations.
    ``deadline`` (a ``time.perf_counter()`` value) and ``settings.time_limit_s``, whichever
    comes first, end the iterations with TIME_LIMIT (see :func:`_iterate_until`).
    """
    t0 = time.perf_counter()
    settings = settings or DEFAULT_SETTINGS
    if math.isfinite(settings.time_limit_s):
        own = t0 + settings.time_limit_s
        deadline = own if deadline is None else min(deadline, own)
    p = program
    table, first, scal = model_source(p)
    bnd = p.bounds_rows
    n = bnd.shape[1]
    e_lo, e_up = p.energy_bounds_mj
    warm = warm_start if warm_start is not None and warm_start.data.shape[1] == n else None
    out = np.empty((OUT_ROWS, n))
    figures = np.empty(FIGURES)
    # The problem's scalars as Python floats and ints: the compiled call's arguments.
    code, where, phi_s, p_s, done, fuel, bound, rates, objective, passes = begin(
        table, first, scal, _NO_STATE if warm is None else warm.data, bnd, out, figures,
        p.initial_mass_kg, p.initial_energy_mj, e_lo, e_up, p.n_systems * p.sample_interval_s,
        p.sample_interval_s, FEASIBILITY_TOL_MJ, settings.eps_gap, FEASIBILITY_TOL_KG_S,
        0.0 if warm is None else warm.sigma.item(2),
        # With a deadline one pass here, the others between clock readings.
        settings.dual_passes if deadline is None else min(settings.dual_passes, 1))
    data = out[OUT_STATE:OUT_STATE + STATE_ROWS]
    if code == CHECK_OPEN and not done and deadline is not None and passes > 0:
        model, prob = (out[OUT_MODEL:], scal), figures[FIG_PROBLEM:]
        best = out[OUT_BEST:OUT_BEST + PLAN_ROWS]
        done, fuel, bound, passes = _dual_until(model, data, best, out[OUT_WEIGHTS], bnd, prob,
                                                warm, settings, deadline, fuel, bound, passes)
        if done:
            rates = float(finish(model, best, bnd, prob, out[OUT_ENERGY],
                                 out[OUT_SPLIT:OUT_SPLIT + 6], figures[:FIG_PROBLEM]))
            objective = prob[P_STEP] * rates
    if done and code == CHECK_OPEN:
        # The shifted plan, re-flown from the measured state, or the dual's plan is certified.
        gap = fuel - bound
        setup = time.perf_counter() - t0
        # The gap is in the result's fields (duality_gap_kg, lower_bound_kg): formatting it
        # into the message too cost ~3 us of a ~20 us MPC step in flight.
        if passes == 0:
            message = "certified at the warm start"
        else:
            message = "certified " + DUAL_CERTIFIED.format(passes=passes) + (
                " from the warm start" if warm else "")
        # A warm start's penalties carry over (AdmmState.sigma is never written in place).
        sigma = warm.sigma if warm is not None else _initial_penalties(p, settings, phi_s,
                                                                       p_s)
        res = _built(p, SolverStatus.OPTIMAL, message, out, figures, rates, t0,
                     {"lower_bound_kg": bound, "duality_gap_kg": gap,
                      "objective_iterate_kg": objective, "setup_time_s": setup})
        return _outcome(res, AdmmState(data, sigma))
    if code == CHECK_TRIVIAL:
        # Section V's shortcut, optimal by construction (each step's fuel rate is least at
        # the largest P_b, which also leaves the lightest aircraft): ``begin`` flew it into
        # the best plan; the plan is its own certificate, and a state at it (multipliers 0)
        # lets the next MPC step start warm (its penalties the warm start's, else the
        # problem's initial ones).
        fuel = p.n_systems * p.sample_interval_s * rates
        sigma = warm.sigma if warm is not None else _initial_penalties(p, settings, phi_s,
                                                                       p_s)
        res = _built(p, SolverStatus.TRIVIAL,
                     "battery at its upper bound throughout (Section V shortcut)", out,
                     figures, rates, t0, {"primal_residual": 0.0, "dual_residual": 0.0,
                                 "lower_bound_kg": fuel, "duality_gap_kg": 0.0,
                                 "setup_time_s": time.perf_counter() - t0})
        return _outcome(res, AdmmState(data, sigma))
    if code in (CHECK_BELOW_LOW, CHECK_ABOVE_UP):
        return AdmmOutcome(failed_result(p, NAME, SolverStatus.INFEASIBLE,
                                         energy_check_message(p, code, where),
                                         solve_time_s=time.perf_counter() - t0))
    model, prob = (out[OUT_MODEL:], scal), figures[FIG_PROBLEM:]
    best = out[OUT_BEST:OUT_BEST + PLAN_ROWS]
    sigma0 = _initial_penalties(p, settings, phi_s, p_s)
    st = AdmmState(data, warm.sigma.copy() if warm is not None else sigma0.copy())
    penalties = fresh_penalties(st.sigma, sigma0, settings.sigma_range)
    fset, iset = settings.kernel_arrays
    info = fresh_info()
    if math.isfinite(fuel):  # the dual's best plan (in best) and bound: where ADMM starts
        info[O_FUEL] = fuel
    info[O_BOUND] = bound
    scratch = np.empty((SCRATCH_ROWS, n))
    setup = time.perf_counter() - t0

    def run(chunk_end: int) -> int:
        return int(run_kernel(model, data, penalties, bnd, prob, fset, iset, best, info, scratch,
                              chunk_end))

    if deadline is None:
        stop = run(settings.max_iterations)
    else:
        stop = _iterate_until(run, info, settings, deadline)
        if stop == STOP_PAUSED:
            closing_bound(model, penalties[SIG_NOW], data[LAM3], best, bnd, prob,
                          settings.eps_gap, info)
    st.sigma = penalties[SIG_NOW].copy()
    iteration = int(info[O_ITER])
    if stop == STOP_NON_FINITE:
        res = failed_result(p, NAME, SolverStatus.ERROR,
                            f"iterate became non-finite by iteration {iteration}",
                            iterations=iteration, solve_time_s=time.perf_counter() - t0,
                            setup_time_s=setup, penalty_updates=int(info[O_CHANGES]))
        return AdmmOutcome(res, None)
    fuel, bound = float(info[O_FUEL]), float(info[O_BOUND])
    gap = fuel - bound
    gap_text = f"gap {gap / abs(fuel):.1e}" if math.isfinite(gap) else "no bound"
    status, message = {
        STOP_PAUSED: (SolverStatus.TIME_LIMIT,
                        f"time limit reached after {iteration} iterations "
                        f"({time.perf_counter() - t0:.2g} s; {gap_text})"),
        STOP_GAP: (SolverStatus.OPTIMAL, f"certified in {iteration} iterations ({gap_text})"),
        STOP_RESIDUALS: (SolverStatus.OPTIMAL,
                           f"residuals converged in {iteration} iterations ({gap_text})"),
        STOP_STALL: (SolverStatus.INACCURATE,
                       f"stalled: best plan unchanged for {settings.stall_window} "
                       f"iterations ({gap_text})"),
    }.get(stop, (SolverStatus.MAX_ITERATIONS,
                 f"reached the iteration limit ({settings.max_iterations}; {gap_text})"))
    extra = dict(iterations=iteration, primal_residual=float(info[O_R]),
                 dual_residual=float(info[O_S]),
                 objective_iterate_kg=float(info[O_OBJECTIVE]), setup_time_s=setup,
                 penalty_updates=int(info[O_CHANGES]),
                 best_iteration=int(info[O_BEST_ITER]))
    if math.isfinite(fuel):  # the best feasible repaired plan seen
        res = _result(p, model, status, message, best, t0, lower_bound_kg=bound,
                      duality_gap_kg=gap, **extra)
    else:  # no feasible plan: report what the last iterate breaks
        res = make_result(p, NAME, status, message, repair_battery_plan(p, st.pb),
                          **extra, solve_time_s=time.perf_counter() - t0)  # type: ignore[arg-type]
    if res.status == SolverStatus.INFEASIBLE:
        res = replace(res, message=res.message + " (ADMM did not reach a feasible plan)")
    return AdmmOutcome(res, st)


def dual_passes_of(result: SolveResult) -> int:
    """The passes of the dual's search that certified ``result`` (0: it did not)."""
    head, _, tail = DUAL_CERTIFIED.partition("{passes}")
    at = result.message.find(head)
    if at < 0:
        return 0
    count = result.message[at + len(head):].partition(tail)[0]
    return int(count) if count.isdigit() else 0


def _dual_until(model: tuple[np.ndarray, np.ndarray], data: np.ndarray, best: np.ndarray,
                weights: np.ndarray, bnd: np.ndarray, prob: np.ndarray,
                warm: AdmmState | None, settings: AdmmSettings, deadline: float, fuel: float,
                bound: float, passes: int) -> tuple[bool, float, float, int]:
    """The dual's passes after begin's first, one per call, until it certifies, stops making
    progress, has made settings.dual_passes, or ``deadline`` passes: the passes, bound and
    plan of begin's uninterrupted search. On a certificate the state goes to its plan."""
    n = best.shape[1]
    final_energy = float(data[ENERGY, n - 1]) if warm is not None else float(prob[P_E_LO])
    done = False
    while passes < settings.dual_passes and time.perf_counter() < deadline:
        done, value, low, _ = dual_search(model, best[PLAN_PB].copy(), weights, bnd, prob,
                                          final_energy, best, 1, bound)
        passes += 1
        progress = value < fuel or low > bound
        fuel, bound = min(fuel, value), max(bound, low)
        if done or not progress:
            break
    if done:
        certified_state(model, best, weights, data)
        data[CERT_WEIGHTS] = weights
    return done, fuel, bound, passes


def _iterate_until(run: Any, info: np.ndarray, settings: AdmmSettings, deadline: float) -> int:
    """Iterate in chunks, each a whole number of check intervals so that the iterates are those
    of one uninterrupted call, until the solve stops or ``deadline`` passes (STOP_PAUSED).

    The first chunk is one check interval; later ones a quarter of the time left at the rate
    measured so far, so a deadline is overrun by about one chunk at most."""
    check = settings.check_interval
    start = time.perf_counter()
    chunk = check
    while True:
        stop = run(int(info[O_ITER]) + chunk)
        now = time.perf_counter()
        if stop != STOP_PAUSED or now >= deadline:
            return stop
        chunk = _next_chunk(check, now - start, int(info[O_ITER]), deadline - now)


def _next_chunk(check: int, elapsed_s: float, iterations: int, left_s: float) -> int:
    """Iterations of the next chunk: a quarter of the time left at the rate so far, in whole
    check intervals (at least one)."""
    per_iteration = elapsed_s / max(iterations, 1)
    return check * max(1, int(0.25 * left_s / max(per_iteration, 1e-12)) // check)


def _result(p: HorizonProgram, model: tuple[np.ndarray, np.ndarray], status: SolverStatus,
            message: str, flown: np.ndarray, t0: float, **extra: float) -> SolveResult:
    """The result of a plan flown by the kernel (PLAN_* rows), its figures compiled."""
    lo, up = p.energy_bounds_mj
    out = np.empty((OUT_ROWS, p.horizon))
    best = out[OUT_BEST:OUT_BEST + PLAN_ROWS]
    best[:] = flown
    viol = np.empty(5)
    prob = np.empty(PROBLEM_SCALARS)
    prob[P_E0], prob[P_E_LO], prob[P_E_UP] = p.initial_energy_mj, lo, up
    prob[P_DELTA] = p.delta
    rates = finish(model, best, p.bounds_rows, prob, out[OUT_ENERGY],
                   out[OUT_SPLIT:OUT_SPLIT + 6], viol)
    return _built(p, status, message, out, viol, rates, t0, extra)


def _built(p: HorizonProgram, status: SolverStatus, message: str, out: np.ndarray,
           viol: np.ndarray, rates: float, t0: float, extra: dict[str, Any]) -> SolveResult:
    """The result of a flown plan from warm.begin's output block (the plan in its OUT_BEST
    rows, repair.finish's energy and split in its OUT_ENERGY and OUT_SPLIT rows), the
    violations (the first five entries of ``viol``: warm.begin's figures, or repair.finish's
    own) and the sum of the fuel rates; the result's arrays are rows of ``out``, ``extra``
    its other figures (field names)."""
    v0, v1, v2, v3, v4 = viol[:5].tolist()
    step = p.n_systems * p.sample_interval_s
    if status in USABLE and not (v0 <= FEASIBILITY_TOL_MJ and v1 <= FEASIBILITY_TOL_MJ
                                 and v2 <= FEASIBILITY_TOL_MW and v3 <= FEASIBILITY_TOL_MW
                                 and v4 <= FEASIBILITY_TOL_KG_S_PLAN):
        # A bound broken after all: make_result reports it (INFEASIBLE, what is broken).
        pb, mass, phi, _, energy = out[OUT_BEST:OUT_SPLIT]
        split = out[OUT_SPLIT:OUT_SPLIT + 6]
        traj = Trajectory(pb, phi, mass, float(mass[-1] - step * phi[-1]), energy,
                          step * rates, summarise_violations((v0, v1, v2, v3, v4)))
        return make_result(p, NAME, status, message, pb, trajectory=traj,
                           split=dict(zip(SPLIT_NAMES, split, strict=True)), started=t0,
                           **extra)
    # What make_result builds from this plan, without its intermediate objects.
    values = _TEMPLATE.copy()
    values.update(extra)
    values["status"] = status
    values["message"] = message
    values["architecture"] = p.architecture
    values["fuel_kg"] = step * rates
    values["battery_power_mw"] = out[_ROW_PB]
    values["mass_kg"] = out[_ROW_MASS]
    values["fuel_rate_kg_s"] = out[_ROW_PHI]
    values["energy_mj"] = out[OUT_ENERGY]
    values["drive_power_mw"] = out[_ROW_DRIVE]
    values["battery_output_power_mw"] = out[_ROW_BATTERY_OUT]
    values["motor_power_mw"] = out[_ROW_MOTOR]
    values["gas_turbine_power_mw"] = out[_ROW_TURBINE]
    values["generator_power_mw"] = out[_ROW_GENERATOR]
    values["electrical_power_mw"] = out[_ROW_ELECTRICAL]
    return new_result(values, t0, complete=True)


def _outcome(result: SolveResult, state: AdmmState) -> AdmmOutcome:
    """``AdmmOutcome(result, state)`` without its frozen ``__init__``'s per-field
    ``object.__setattr__``."""
    outcome = object.__new__(AdmmOutcome)
    d = outcome.__dict__
    d["result"] = result
    d["state"] = state
    return outcome


_ROW_PB, _ROW_MASS, _ROW_PHI = OUT_BEST + PLAN_PB, OUT_BEST + PLAN_MASS, OUT_BEST + PLAN_PHI
_ROW_DRIVE, _ROW_BATTERY_OUT = OUT_SPLIT + SPLIT_DRIVE, OUT_SPLIT + SPLIT_BATTERY_OUT
_ROW_MOTOR, _ROW_TURBINE = OUT_SPLIT + SPLIT_MOTOR, OUT_SPLIT + SPLIT_GAS_TURBINE
_ROW_GENERATOR, _ROW_ELECTRICAL = OUT_SPLIT + SPLIT_GENERATOR, OUT_SPLIT + SPLIT_ELECTRICAL
"""The rows of the output block the result's arrays are."""


if (PLAN_PB, PLAN_MASS, PLAN_PHI, PLAN_ENERGY, OUT_ENERGY, OUT_WEIGHTS) != (
        0, 1, 2, 3, OUT_BEST + PLAN_ROWS, OUT_SPLIT + 6):  # pragma: no cover
    raise ImportError("layout.PLAN_*: _built unpacks the output block's rows in the order "
                      "PLAN_PB, PLAN_MASS, PLAN_PHI, PLAN_ENERGY, OUT_ENERGY, the split")


_TEMPLATE = result_template(NAME)
"""The fields of an ADMM result that _built does not set (SolveResult's defaults)."""

_NO_STATE = np.zeros((STATE_ROWS, 0))
"""The warm state ``prepare`` takes when there is none (it fits no horizon)."""

SPLIT_NAMES = ("drive_power_mw", "battery_output_power_mw", "motor_power_mw",
               "gas_turbine_power_mw", "generator_power_mw", "electrical_power_mw")
"""The rows of repair.finish's power split (SPLIT_*), as SolveResult names them."""
