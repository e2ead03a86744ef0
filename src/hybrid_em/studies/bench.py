"""``hybrid-em bench``: ADMM and two interior-point solvers timed on the same instances, one run.

Instances: the reference mission on N steps (delta = mission duration / N: N = 60, 360, 3600 is
delta = 60, 10, 1 s), in each architecture. Per instance, R repeats (at most ``repeat_large`` at
N >= LARGE_N), the solvers interleaved within each repeat so that a change of load on the
machine hits all of them alike:

- ADMM from its cold start (``solve_admm``): the dual's search first, its passes when it
  certifies, the iterations otherwise; the relative duality gap ``duality_gap_kg / fuel_kg``
  (null while the solver reports no bound); beside it the iterations alone
  (``AdmmSettings(dual_passes=0)``, ``iterations_alone``): their count, time per iteration
  and per horizon step and iteration;
- the oracle (``solve_oracle``, CVXPY + Clarabel): Clarabel's own time (``backend_time_s``) and
  the whole call (CVXPY's model build and compilation included, as an MPC step pays them);
- ECOS through the same CVXPY program (``solve_oracle(program, "ECOS")``), timed alike;
  ``peer`` names the faster of Clarabel and ECOS (median of their own times) and ADMM's
  speed-up over it;
- the NLP (``solve_nlp`` on the program, IPOPT through CasADi, its whole call: building the
  expressions and IPOPT's set-up included) at N <= NLP_MAX_N only.

Every time is a result's ``solve_time_s`` (from the program in memory to the plan, before the
common re-simulation) or, for Clarabel's and ECOS's own, ``backend_time_s``; the ADMM kernel is
loaded (``compile_time_s``; ``kernel``: compiled ahead of time or through numba's jit), CVXPY
with both backends and CasADi's IPOPT warmed up before any of them. Accuracy: each solver's
fuel relative to a tight oracle solve (Clarabel tolerances TIGHT; the default solve when the
tight one does not end optimal), and the worst bound violation of its plan re-simulated through
the program. Scaling: least-squares slopes of log(median time) on log(N), per architecture.

Warm MPC: the shrinking-horizon closed loop (``ShrinkingHorizonMPC``: ADMM warm-started from the
previous step's shifted state) flown on the prediction-model plant seen through seeded Gaussian
sensor noise on mass and energy (``plant.MeasuredPlant``), so that the shifted plan is not already
optimal. The controller flies the loop alone, as deployed; Clarabel then solves every step's
program, the same measured state, and so does ECOS (interleaved in the loop, CVXPY's model build
between two MPC steps left the caches cold for ADMM's next solve, ~1.4x its step time). The first
(cold) step is reported apart; the warm statistics use the later steps where both returned a usable
plan and the controller had a state to start from (a failed ADMM solve leaves none: the step after
it is a cold restart, reported apart too; a trivial one leaves its plan). Late in a flight that
ends at E_low the noise puts the measured energy below it now and then: no plan can keep E_1 above
E_low from there, both solvers say so, and the controller idles the battery (counted as
``skipped_below_floor``). ADMM's time is its ``solve_time_s``, Clarabel's and ECOS's their own
(``admm_over_peer_mean``: ADMM's mean over the smaller of theirs); beside them the whole MPC step
(``MpcDecision.wall_time_s``: program, solve, output guard and setpoint); ``all_steps``: the
same figures over every step both solved, the first (cold) step and any restart included. The
process's heap as it stands before a flight is frozen out of the garbage collector and the
collector is off for the flight (:func:`hybrid_em.collector.collector_off`, as a real-time
process runs its loop once set up): no collection lands inside a step.

Figures to compare, never assertions.
"""

from __future__ import annotations

import math
import os
import platform
import statistics
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..collector import collector_off
from ..mission import Mission
from ..mpc import ShrinkingHorizonMPC
from ..params import load_scenario
from ..plant import MeasuredPlant, PredictionModelPlant, SensorNoise
from ..problem_format import finite_or_none
from ..program import HorizonProgram
from ..result import SolveResult, SolverStatus
from ..solvers.admm import AdmmSettings, dual_passes_of, solve_admm
from ..solvers.admm.model import linear_maps
from ..solvers.nlp import load_nlp, solve_nlp
from ..solvers.oracle import solve_oracle
from .closed_loop import load_solver

BENCH_FORMAT = "hybrid-em/bench-v1"
SIZES = (60, 360, 3600)
ARCHITECTURES = ("parallel", "series")
MPC_DELTAS_S = (60.0, 10.0)
LARGE_N = 1000
NLP_MAX_N = 60
TIGHT = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}
"""Clarabel settings of the reference solve (its defaults are 1e-8)."""
QUICK: dict[str, Any] = {"sizes": (60,), "repeat": 1, "mpc_steps": 5}
"""What ``--quick`` sets unless given explicitly: a smoke run of a few seconds."""

Solver = Callable[[HorizonProgram], SolveResult]


def solve_ecos(program: HorizonProgram) -> SolveResult:
    """The oracle's CVXPY program solved by ECOS at its default tolerances."""
    return solve_oracle(program, "ECOS")


SOLVERS: dict[str, Solver] = {"admm": solve_admm, "oracle": solve_oracle, "ecos": solve_ecos,
                              "nlp": solve_nlp}
ITERATIONS_ALONE = AdmmSettings(dual_passes=0)
"""ADMM without the dual's search: the iterations' own figures."""
PEERS = {"oracle": "clarabel", "ecos": "ecos"}
"""The interior-point solvers ADMM is compared with: result key -> name in the tables."""


class BenchError(ValueError):
    """A configuration the bench cannot run (the CLI reports it as a usage error)."""


@dataclass(frozen=True)
class BenchConfig:
    params: str = "paper"
    sizes: tuple[int, ...] = SIZES
    architectures: tuple[str, ...] = ARCHITECTURES
    repeat: int = 5
    repeat_large: int = 3
    """Repeats at N >= LARGE_N (the smaller of this and ``repeat``)."""
    nlp: bool = True
    mpc_deltas_s: tuple[float, ...] = MPC_DELTAS_S
    """Sample intervals of the warm-MPC closed loops (empty: none)."""
    mpc_steps: int | None = None
    """Steps flown per closed loop (None: the whole mission)."""
    mpc_interleaved: bool = False
    """Solve Clarabel inside the closed loop, right after each MPC step, rather than on the
    recorded programs after the flight: CVXPY's work then lies between every two ADMM solves
    (colder caches), a pessimistic setting for ADMM."""
    mass_noise_kg: float = 1.0
    energy_noise_mj: float = 0.5
    seed: int = 0

    def __post_init__(self) -> None:
        if not self.sizes or min(self.sizes) < 1:
            raise BenchError(f"sizes {list(self.sizes)}: need at least one horizon, each >= 1")
        bad = sorted(set(self.architectures) - set(ARCHITECTURES))
        if bad or not self.architectures:
            raise BenchError(f"architectures {bad or '[]'}: must be among {list(ARCHITECTURES)}")
        if self.repeat < 1 or self.repeat_large < 1:
            raise BenchError("repeat and repeat_large must be >= 1")
        if self.mpc_steps is not None and self.mpc_steps < 1:
            raise BenchError(f"mpc_steps {self.mpc_steps}: must be >= 1")

    def repeats(self, n: int) -> int:
        return min(self.repeat, self.repeat_large) if n >= LARGE_N else self.repeat


# --------------------------------------------------------------------------- helpers


def _ratio(x: float, y: float) -> float | None:
    return finite_or_none(x / y) if y else None


def _rel(x: float, ref: float) -> float | None:
    return _ratio(x - ref, ref)


def _spread(values: Sequence[float]) -> dict[str, float | None]:
    v = [float(x) for x in values if math.isfinite(x)]
    if not v:
        return {"median": None, "min": None, "max": None}
    return {"median": statistics.median(v), "min": min(v), "max": max(v)}


def _moments(values: Sequence[float]) -> dict[str, float | None]:
    v = [float(x) for x in values if math.isfinite(x)]
    if not v:
        return {"mean": None, "median": None, "max": None}
    return {"mean": statistics.fmean(v), "median": statistics.median(v), "max": max(v)}


def _violation(program: HorizonProgram, result: SolveResult) -> float | None:
    """Largest energy-bound violation (MJ) of the plan re-simulated through the program (None:
    no plan); the other bounds are in other units (Trajectory.violations has them)."""
    if result.horizon != program.horizon:
        return None
    return float(program.simulate(result.battery_power_mw).violations.energy_mj)


def _slope(ns: Sequence[int], times: Sequence[float | None]) -> float | None:
    """Least-squares slope of log(time) on log(N): the empirical exponent."""
    pts = [(math.log(n), math.log(t)) for n, t in zip(ns, times, strict=True)
           if t is not None and t > 0]
    if len({x for x, _ in pts}) < 2:
        return None
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def _duration_s(params: str) -> float:
    mission = Mission(load_scenario(params))
    return mission.n_steps * mission.delta


def _program(params: str, architecture: str, n: int, duration_s: float) -> HorizonProgram:
    delta = duration_s / n
    mission = Mission(load_scenario(params, architecture=architecture, sample_interval_s=delta))
    if mission.n_steps != n:
        raise BenchError(f"size {n}: delta = {delta:g} s gives {mission.n_steps} steps, not {n} "
                         f"(the mission lasts {duration_s:g} s)")
    return mission.program


def _reference(program: HorizonProgram) -> tuple[SolveResult, str]:
    """The tight oracle solve, or the default one when the tight one does not end optimal."""
    try:
        tight: SolveResult | None = solve_oracle(program, "CLARABEL", **TIGHT)
    except Exception:  # noqa: BLE001 - whatever fails (a setting, the solver): fall back
        tight = None
    if tight is not None and tight.status == SolverStatus.OPTIMAL:
        return tight, "tight"
    return solve_oracle(program), "default"


# --------------------------------------------------------------------------- one instance


def _solver_entry(program: HorizonProgram, runs: list[SolveResult],
                  ref_fuel: float) -> dict[str, Any]:
    last = runs[-1]
    return {"status": last.status.label, "time_s": _spread([r.solve_time_s for r in runs]),
            "iterations": int(last.iterations), "fuel_kg": finite_or_none(last.fuel_kg),
            "fuel_rel_error": _rel(last.fuel_kg, ref_fuel),
            "max_violation": _violation(program, last)}


def bench_instance(program: HorizonProgram, repeats: int, nlp: bool) -> dict[str, Any]:
    """Every solver on one program, ``repeats`` times, against the tight reference."""
    ref, kind = _reference(program)
    names = ["admm", "oracle", "ecos"] + (["nlp"] if nlp else [])
    runs: dict[str, list[SolveResult]] = {name: [] for name in names}
    alone: list[SolveResult] = []
    for _ in range(repeats):
        for name in names:
            runs[name].append(SOLVERS[name](program))
        alone.append(solve_admm(program, ITERATIONS_ALONE))
    solvers = {name: _solver_entry(program, runs[name], ref.fuel_kg) for name in names}
    admm = runs["admm"]
    solvers["admm"].update(
        **_per_iteration(program, admm), dual_passes=dual_passes_of(admm[-1]),
        iterations_alone={**_solver_entry(program, alone, ref.fuel_kg),
                          **_per_iteration(program, alone)},
        linear_maps=linear_maps(program),
        lower_bound_kg=finite_or_none(admm[-1].lower_bound_kg),
        duality_gap_rel=_ratio(admm[-1].duality_gap_kg, admm[-1].fuel_kg))
    for key in PEERS:
        solvers[key]["backend_time_s"] = _spread([r.backend_time_s for r in runs[key]])
    return {"architecture": program.architecture, "n": program.horizon,
            "delta_s": program.sample_interval_s, "repeats": repeats,
            "reference": {"kind": kind, "status": ref.status.label,
                          "fuel_kg": finite_or_none(ref.fuel_kg),
                          "settings": TIGHT if kind == "tight" else {}},
            "solvers": solvers, "peer": _peer(solvers)}


def _per_iteration(program: HorizonProgram, runs: list[SolveResult]) -> dict[str, Any]:
    """Time per iteration and per horizon step and iteration (the cost of the kernel's loop,
    the linear-map path on the Table I instances, its checks and set-up included) of the runs
    that iterated."""
    it = [r for r in runs if r.iterations]
    return {"time_per_iteration_s": _spread([r.solve_time_s / r.iterations for r in it]),
            "time_per_step_iteration_s": _spread([r.solve_time_s / r.iterations
                                                  / program.horizon for r in it])}


def _peer(solvers: dict[str, Any]) -> dict[str, Any]:
    """The faster interior-point solver (median of its own times) and ADMM's speed-up."""
    times = {key: solvers[key]["backend_time_s"]["median"] for key in PEERS}
    known = {k: t for k, t in times.items() if t is not None}
    if not known:
        return {"name": None, "time_s": None, "admm_speedup": None}
    key = min(known, key=known.__getitem__)
    admm = solvers["admm"]["time_s"]["median"]
    return {"name": PEERS[key], "time_s": known[key],
            "admm_speedup": _ratio(known[key], admm) if admm else None}


EXPONENTS = {"admm_time_per_iteration": ("admm", "iterations_alone", "time_per_iteration_s"),
             "admm_time": ("admm", "time_s"),
             "admm_iterations_alone_time": ("admm", "iterations_alone", "time_s"),
             "clarabel_time": ("oracle", "backend_time_s"),
             "cvxpy_clarabel_time": ("oracle", "time_s"), "ecos_time": ("ecos", "backend_time_s")}
"""Each timing's path in an instance's ``solvers`` entry."""


def exponents(instances: Sequence[dict[str, Any]]) -> dict[str, dict[str, float | None]]:
    """Per architecture, the slope of log(median time) on log(N) of each timing."""
    out: dict[str, dict[str, float | None]] = {}
    for arch in dict.fromkeys(d["architecture"] for d in instances):
        rows = [d for d in instances if d["architecture"] == arch]
        out[arch] = {key: _slope([d["n"] for d in rows],
                                 [_at(d["solvers"], path)["median"] for d in rows])
                     for key, path in EXPONENTS.items()}
    return out


def _at(entry: dict[str, Any], path: Sequence[str]) -> Any:
    for key in path:
        entry = entry[key]
    return entry


# --------------------------------------------------------------------------- warm MPC


def _compare(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Mean, median and max of each step time over ``rows``, and the ratio of the means."""
    def col(key: str) -> list[float]:
        return [math.nan if s[key] is None else float(s[key]) for s in rows]

    admm, clarabel = _moments(col("admm_time_s")), _moments(col("clarabel_time_s"))
    ecos = _moments(col("ecos_time_s"))

    def over(peer: dict[str, float | None]) -> float | None:
        return admm["mean"] / peer["mean"] if admm["mean"] is not None and peer["mean"] \
            else None

    peers = [t["mean"] for t in (clarabel, ecos) if t["mean"]]
    return {"steps": len(rows), "trivial": sum(s["admm_status"] == "trivial" for s in rows),
            "certified_at_start": sum(s["admm_status"] == "optimal"
                                      and s["admm_iterations"] == 0 for s in rows),
            "admm_time_s": admm, "admm_iterations": _moments(col("admm_iterations")),
            "mpc_step_time_s": _moments(col("mpc_step_time_s")),
            "clarabel_time_s": clarabel,
            "cvxpy_clarabel_time_s": _moments(col("cvxpy_clarabel_time_s")),
            "ecos_time_s": ecos,
            "admm_over_clarabel_mean": over(clarabel), "admm_over_ecos_mean": over(ecos),
            "admm_over_peer_mean": over({"mean": min(peers)}) if peers else None}


def _peers_on(program: HorizonProgram) -> tuple[SolveResult, SolveResult]:
    return solve_oracle(program), solve_ecos(program)


def bench_mpc(config: BenchConfig, architecture: str, delta_s: float) -> dict[str, Any]:
    """A noisy closed loop; per step the warm ADMM solve and Clarabel on the same program."""
    mission = Mission(load_scenario(config.params, architecture=architecture,
                                    sample_interval_s=delta_s))
    noise = SensorNoise(config.mass_noise_kg, config.energy_noise_mj, config.seed)
    plant = MeasuredPlant(PredictionModelPlant(mission), noise)
    mpc = ShrinkingHorizonMPC(mission)
    state = plant.reset()
    e_low = mission.program.energy_bounds_mj[0]
    # The heap built so far (the kernel, CVXPY, the instances' programs and results) out of
    # the collector and the collector off for the flight (collector_off; a collection that
    # also scanned the earlier solves' objects took 0.2-4 ms).
    # The controller flies alone, as deployed; Clarabel solves each step's program after the
    # flight. Inside the loop, CVXPY's model build between two MPC steps leaves the caches
    # cold for the next ADMM solve (its step times ~1.4x their values in a loop without it).
    # (``mpc_interleaved``: Clarabel inside the loop, right after each step.)
    # Each step keeps its figures, not its decision: a deployed controller (and hybrid-em
    # simulate) lets a step's plans go once the next is made. Kept, they grew the heap a
    # block a step, whose first touch faulted inside the next solve (at delta = 10 s ~4600
    # page faults a flight against ~90, and a warm mean ~1.5x as long).
    flown: list[tuple[int, float, float, float, bool, dict[str, Any], Any]] = []
    with collector_off(collect_first=True):
        while not state.final and (config.mpc_steps is None or len(flown) < config.mpc_steps):
            # The controller warm-starts from its last ADMM state; a failed solve
            # leaves none, so the next step starts cold (a restart).
            warm_started = mpc.has_warm_state
            decision = mpc.step(state.step, state.mass_kg, state.energy_mj)
            inside = _peers_on(mission.program_at(state.step, state.mass_kg, state.energy_mj)) \
                if config.mpc_interleaved else None
            admm = decision.primary
            flown.append((state.step, state.mass_kg, state.energy_mj, admm.fuel_kg, admm.success,
                          {"warm_started": warm_started, "admm_status": admm.status.label,
                           "admm_time_s": admm.solve_time_s,
                           "mpc_step_time_s": decision.wall_time_s,
                           "admm_iterations": int(admm.iterations)}, inside))
            state = plant.advance(decision.setpoint)
    steps: list[dict[str, Any]] = []
    for k, mass_kg, energy_mj, fuel_kg, success, mine, inside in flown:
        oracle, ecos = inside or _peers_on(mission.program_at(k, mass_kg, energy_mj))
        steps.append({"step": k, "horizon": mission.n_steps - k, **mine,
                      "measured_below_floor": bool(energy_mj < e_low),
                      "oracle_status": oracle.status.label,
                      "clarabel_time_s": finite_or_none(oracle.backend_time_s),
                      "cvxpy_clarabel_time_s": oracle.solve_time_s,
                      "ecos_status": ecos.status.label,
                      "ecos_time_s": finite_or_none(ecos.backend_time_s),
                      "fuel_rel_diff": _rel(fuel_kg, oracle.fuel_kg),
                      "compared": success and oracle.success})
    later = [s for s in steps[1:] if s["compared"]]
    warm = [s for s in later if s["warm_started"]]
    solved = [s for s in warm if s["admm_status"] != "trivial"]
    diffs = [abs(s["fuel_rel_diff"]) for s in warm if s["fuel_rel_diff"] is not None]
    first = steps[0] if steps else {}
    return {
        "architecture": architecture, "delta_s": delta_s, "n_steps": mission.n_steps,
        "interleaved": config.mpc_interleaved,
        "steps_flown": len(steps), "fuel_kg": mission.scenario.aircraft.initial_mass_kg
        - plant.true_state.mass_kg,
        "noise": {"mass_std_kg": config.mass_noise_kg, "energy_std_mj": config.energy_noise_mj,
                  "seed": config.seed},
        "first_step": {k: first.get(k) for k in ("admm_status", "admm_time_s",
                                                 "admm_iterations", "clarabel_time_s",
                                                 "cvxpy_clarabel_time_s", "ecos_time_s")},
        "warm": {**_compare(warm), "skipped": max(len(steps) - 1 - len(later), 0),
                 # A measured energy below E_low (the noise, near the floor) leaves no
                 # feasible program: both solvers refuse it and the MPC idles the battery.
                 "skipped_below_floor": sum(not s["compared"] and s["measured_below_floor"]
                                            for s in steps[1:]),
                 "max_abs_fuel_rel_diff": max(diffs) if diffs else None},
        "warm_nontrivial": _compare(solved),
        # Every step both solved, the first (cold) one and any restart included.
        "all_steps": _compare([s for s in steps if s["compared"]]),
        "restarts": _compare([s for s in later if not s["warm_started"]]),
        "steps": steps,
    }


# --------------------------------------------------------------------------- the run


def _platform() -> dict[str, Any]:
    import casadi
    import clarabel
    import cvxpy
    import ecos
    import numba

    return {"python": platform.python_version(), "system": platform.platform(),
            "cpus": os.cpu_count(), "numpy": np.__version__,
            "cvxpy": getattr(cvxpy, "__version__", None),
            "clarabel": getattr(clarabel, "__version__", None),
            "ecos": getattr(ecos, "__version__", None),
            "casadi": getattr(casadi, "__version__", None),
            "numba": getattr(numba, "__version__", None),
            "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS")}


def run_bench(config: BenchConfig,
              progress: Callable[[str], None] = lambda _: None) -> dict[str, Any]:
    """The whole benchmark as a JSON-ready document (see the module docstring)."""
    duration = _duration_s(config.params)
    programs = [_program(config.params, arch, n, duration)
                for arch in config.architectures for n in config.sizes]
    # The kernel and the MPC step's paths (warm start, certificate) loaded before any clock.
    compile_s = load_solver("admm")
    small = Mission(load_scenario(config.params, sample_interval_s=600.0)).program
    solve_oracle(small)
    solve_ecos(small)
    if config.nlp:
        load_nlp()
    instances = []
    for program in programs:
        n = program.horizon
        progress(f"{program.architecture} N={n}: {config.repeats(n)} repeat(s)")
        instances.append(bench_instance(program, config.repeats(n),
                                        config.nlp and n <= NLP_MAX_N))
    mpc = []
    for arch in config.architectures:
        for delta in config.mpc_deltas_s:
            progress(f"{arch} warm MPC, delta = {delta:g} s")
            mpc.append(bench_mpc(config, arch, delta))
    from ..aot import loaded

    return {"format": BENCH_FORMAT, "config": asdict(config), "platform": _platform(),
            "compile_time_s": compile_s,
            "kernel": "compiled ahead of time" if loaded() is not None else "numba's jit",
            "instances": instances,
            "exponents": exponents(instances), "mpc": mpc}


# --------------------------------------------------------------------------- the table


def _ms(x: float | None) -> str:
    if x is None:
        return "-"
    ms = 1e3 * x
    return f"{ms:.0f}" if ms >= 100 else f"{ms:.1f}" if ms >= 10 else f"{ms:.2f}"


def _ms_spread(s: dict[str, float | None] | None) -> str:
    if s is None or s["median"] is None:
        return "-"
    if s["min"] == s["max"]:
        return _ms(s["median"])
    return f"{_ms(s['median'])} ({_ms(s['min'])}-{_ms(s['max'])})"


def _trio(t: dict[str, float | None]) -> str:
    return " / ".join(_ms(t[k]) for k in ("mean", "median", "max"))


def _speedup(ratio: float | None) -> str:
    return "-" if not ratio else f"{1.0 / ratio:.0f}x"


def _vs_peer(peer: dict[str, Any] | None) -> str:
    if not peer or peer.get("admm_speedup") is None:
        return "-"
    return f"{peer['admm_speedup']:.1f}x {peer['name']}"


def _e(x: float | None, fmt: str = ".1e") -> str:
    return "-" if x is None else format(x, fmt)


def format_table(doc: dict[str, Any]) -> str:
    """The benchmark document as text tables."""
    lines = [f"solve times in ms, median (min-max) over the repeats; ADMM kernel "
             f"({doc.get('kernel', 'numba jit')}) loaded in {doc['compile_time_s']:.2f} s before "
             "any timing",
             "Clarabel and ECOS: their own solve times; vs peer: the faster one's median over "
             "ADMM's; NLP: IPOPT through CasADi, the whole call",
             "ADMM: the dual's search, its passes (0: it did not certify) and the iterations "
             "after it; alone: ADMM's iterations without the search, ms (iterations), and "
             "their cost per iteration and per horizon step and iteration",
             f"{'arch':<9}{'N':>5}  {'ADMM':<20}{'pass':>5}{'iters':>6}  "
             f"{'alone':<16}{'us/iter':>8}{'ns/step':>8}  "
             f"{'Clarabel':<20}{'ECOS':<20}{'vs peer':<15}{'CVXPY+Clarabel':<20}{'NLP':<18}"
             f"{'reps':>4}"]
    for d in doc["instances"]:
        s = d["solvers"]
        a, o = s["admm"], s["oracle"]
        alone = a.get("iterations_alone") or {"time_s": None, "iterations": 0,
                                              "time_per_iteration_s": {"median": None}}
        per = alone["time_per_iteration_s"]["median"]
        per_step = "-" if per is None else f"{1e9 * per / d['n']:.0f}"
        own = f"{_ms(alone['time_s']['median'] if alone['time_s'] else None)} " \
              f"({alone['iterations']})"
        lines.append(
            f"{d['architecture']:<9}{d['n']:>5}  {_ms_spread(a['time_s']):<20}"
            f"{a.get('dual_passes', 0):>5}{a['iterations']:>6}  {own:<16}"
            f"{'-' if per is None else f'{1e6 * per:.1f}':>8}{per_step:>8}  "
            f"{_ms_spread(o['backend_time_s']):<20}"
            f"{_ms_spread(s['ecos']['backend_time_s']) if 'ecos' in s else '-':<20}"
            f"{_vs_peer(d.get('peer')):<15}{_ms_spread(o['time_s']):<20}"
            f"{_ms_spread(s['nlp']['time_s']) if 'nlp' in s else '-':<18}{d['repeats']:>4}")
    lines += ["", "fuel error relative to the reference solve, ADMM's relative duality gap, "
                  "energy-bound violation after re-simulation (MJ)",
              f"{'arch':<9}{'N':>5}  {'ref':<8}{'fuel kg':>10}  {'err ADMM':>9}{'Clarabel':>9}"
              f"{'ECOS':>9}{'NLP':>9}  {'gap ADMM':>9}  {'viol ADMM':>9}{'Clarabel':>9}"
              f"{'ECOS':>9}{'NLP':>9}"]
    for d in doc["instances"]:
        s = d["solvers"]
        nlp, ecos = s.get("nlp", {}), s.get("ecos", {})
        ref = d["reference"]["fuel_kg"]
        lines.append(
            f"{d['architecture']:<9}{d['n']:>5}  {d['reference']['kind']:<8}"
            f"{_e(ref, '.3f'):>10}  {_e(s['admm']['fuel_rel_error'], '+.1e'):>9}"
            f"{_e(s['oracle']['fuel_rel_error'], '+.1e'):>9}"
            f"{_e(ecos.get('fuel_rel_error'), '+.1e'):>9}"
            f"{_e(nlp.get('fuel_rel_error'), '+.1e'):>9}  "
            f"{_e(s['admm']['duality_gap_rel']):>9}  {_e(s['admm']['max_violation']):>9}"
            f"{_e(s['oracle']['max_violation']):>9}{_e(ecos.get('max_violation')):>9}"
            f"{_e(nlp.get('max_violation')):>9}")
    lines += ["", "fitted exponents: slope of log(median time) on log(N)",
              f"{'arch':<9}{'ADMM/iter':>10}{'ADMM':>8}{'alone':>8}{'Clarabel':>10}"
              f"{'CVXPY+Clarabel':>16}{'ECOS':>8}"]
    for arch, ex in doc["exponents"].items():
        lines.append(f"{arch:<9}{_e(ex['admm_time_per_iteration'], '.2f'):>10}"
                     f"{_e(ex['admm_time'], '.2f'):>8}"
                     f"{_e(ex.get('admm_iterations_alone_time'), '.2f'):>8}"
                     f"{_e(ex['clarabel_time'], '.2f'):>10}"
                     f"{_e(ex['cvxpy_clarabel_time'], '.2f'):>16}"
                     f"{_e(ex.get('ecos_time'), '.2f'):>8}")
    if doc["mpc"]:
        noise = doc["mpc"][0]["noise"]
        lines += ["", f"warm MPC closed loop (sensor noise {noise['mass_std_kg']:g} kg, "
                      f"{noise['energy_std_mj']:g} MJ, seed {noise['seed']}; Clarabel "
                      + ("inside the loop" if doc["mpc"][0].get("interleaved") else
                         "on the recorded programs after the flight")
                      + "): ms per step, mean / median / max over the warm-started steps;",
                  "triv: of them, ADMM's trivial shortcut; cold: later steps without a state "
                  "to start from; ratio: of the means (ADMM / Clarabel), also without triv",
                  "at 0: certified before any iteration (at the warm start or by the dual); "
                  "speed-up: the "
                  "faster peer's mean (Clarabel or ECOS) over ADMM's; first in: the same over "
                  "every step both solved, the first (cold) one included; all-in: the whole "
                  "MPC step (program, solve, guard, setpoint), mean",
                  f"{'arch':<9}{'delta':>6}{'warm':>5}{'triv':>5}{'at 0':>5}{'cold':>5}  "
                  f"{'ADMM warm':<20}{'iters':>6}  {'Clarabel':<20}{'ECOS':<20}{'ratio':>6}"
                  f"{'w/o triv':>9}{'speed-up':>9}{'first in':>9}{'all-in':>8}  "
                  "first step ADMM / Clarabel / ECOS"]
        for m in doc["mpc"]:
            w, f = m["warm"], m["first_step"]
            iters = w["admm_iterations"]["mean"]
            skipped = (f"  ({w['skipped']} steps skipped: no usable plan; "
                       f"{w['skipped_below_floor']} measured below E_low)") if w["skipped"] else ""
            lines.append(
                f"{m['architecture']:<9}{m['delta_s']:>6g}{w['steps']:>5}{w['trivial']:>5}"
                f"{w['certified_at_start']:>5}{m['restarts']['steps']:>5}  "
                f"{_trio(w['admm_time_s']):<20}{'-' if iters is None else f'{iters:.0f}':>6}  "
                f"{_trio(w['clarabel_time_s']):<20}{_trio(w['ecos_time_s']):<20}"
                f"{_e(w['admm_over_clarabel_mean'], '.2f'):>6}"
                f"{_e(m['warm_nontrivial']['admm_over_clarabel_mean'], '.2f'):>9}"
                f"{_speedup(w['admm_over_peer_mean']):>9}"
                f"{_speedup(m['all_steps']['admm_over_peer_mean']):>9}"
                f"{_ms(w['mpc_step_time_s']['mean']):>8}  "
                f"{_ms(f.get('admm_time_s'))} / {_ms(f.get('clarabel_time_s'))} / "
                f"{_ms(f.get('ecos_time_s'))}{skipped}")
    return "\n".join(lines)
