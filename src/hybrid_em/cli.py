"""The ``hybrid-em`` command line: solve problem-v1 instances and write them for the scenarios.

Exit status: 0 when the command did its work (for ``solve``: an optimal or trivial result), 1
when a solve ended without a usable plan (infeasible, iteration limit, solver error), 4 when it
ended with a feasible plan of unproven accuracy (inaccurate) — in both cases the result JSON is
still printed —, 2 for bad input or usage (malformed, non-physical or oversized problems
included), 3 for an internal error (2 and 3: one line on standard error, never a traceback).

``solve --solver nlp`` reads only the problem document, which holds the drive-power
coefficients of eq. (26) and no angle-of-attack data, so it solves the nonconvex program in the
(m, P) variables: the power balance as an equality and the battery nonlinearity in the energy
dynamics, without relaxation or change of variables, but with the drive power as (26) gives it.
The NLP with alpha as variables needs the mission
(``hybrid_em.solvers.nlp.solve_nlp(Mission(...))``).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, NoReturn

from .params import PARAMETER_SETS, ConfigError  # no numpy: see _single_threaded_blas

if TYPE_CHECKING:
    from pathlib import Path

    from .program import HorizonProgram
    from .result import SolveResult
    from .studies.campaign import CampaignReport, CampaignSettings

EXIT_OK = 0
EXIT_UNSOLVED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3
EXIT_INACCURATE = 4

SOLVERS = ("admm", "oracle", "nlp")


class CliError(Exception):
    """Bad input or usage: reported on one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    """argparse that reports usage errors on one line (and as CliError, for one exit path)."""

    def error(self, message: str) -> NoReturn:
        raise CliError(f"{message} (see '{self.prog} --help')")


def _single_threaded_blas() -> None:
    """One BLAS thread unless the environment says otherwise.

    The instances are small (hundreds of variables): a multi-threaded BLAS only adds overhead
    and, on a loaded machine, makes SLSQP's dense QP solves several times slower. This works
    only before numpy is first imported, which is why the module imports numpy lazily.
    """
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _load_solver(name: str) -> Callable[[HorizonProgram], SolveResult]:
    """The solver function, with everything it imports loaded and the ADMM kernel compiled."""
    if name == "oracle":
        import clarabel  # noqa: F401 - CVXPY imports its backend lazily: load it now
        import cvxpy  # noqa: F401

        from .solvers.oracle import solve_oracle
        return solve_oracle
    if name == "nlp":
        from .solvers.nlp import solve_nlp
        return solve_nlp
    try:
        from .solvers.admm import compile_kernel, solve_admm  # type: ignore[import-not-found, attr-defined]
    except ImportError as exc:
        raise CliError("solver 'admm' is not available: hybrid_em.solvers.admm cannot be "
                       f"imported "
                       f"({_one_line(str(exc))}); use --solver oracle or nlp") from None
    compile_kernel()
    return solve_admm  # type: ignore[no-any-return]


# --------------------------------------------------------------------------- subcommands


def _cmd_solve(args: argparse.Namespace) -> int:
    """Solve one problem; the solver's solve_time_s runs from the program in memory to the
    result. Reading the problem, the imports and the ADMM kernel's compilation come before it
    and are reported as load_time_s.
    """
    start = time.perf_counter()
    from .problem_format import dumps, load_problem, result_to_json
    from .result import SolverStatus

    program = load_problem(args.problem, max_horizon=args.max_horizon, max_bytes=args.max_bytes)
    if args.time_limit is not None and args.solver != "admm":
        raise CliError(f"--time-limit={args.time_limit}: only for --solver admm")
    solve = _load_solver(args.solver)
    if args.time_limit is not None:
        import functools

        from .solvers.admm import AdmmSettings
        solve = functools.partial(solve, settings=AdmmSettings(  # type: ignore[call-arg]
            time_limit_s=args.time_limit))
    loaded = time.perf_counter()
    result = solve(program)
    doc = result_to_json(result)
    doc["load_time_s"] = loaded - start
    sys.stdout.write(dumps(doc) + "\n")
    if result.status in (SolverStatus.OPTIMAL, SolverStatus.TRIVIAL):
        return EXIT_OK
    return EXIT_INACCURATE if result.success else EXIT_UNSOLVED


def _cmd_problem(args: argparse.Namespace) -> int:
    from .mission import Mission
    from .params import load_scenario
    from .problem_format import dumps, program_to_json
    from .program import ProgramError

    if args.params not in PARAMETER_SETS and not os.path.isfile(args.params):
        raise CliError(f"--params {args.params!r}: neither a parameter set "
                       f"({', '.join(PARAMETER_SETS)}) nor a YAML file")
    overrides: dict[str, object] = {"architecture": args.architecture}
    if args.delta is not None:
        overrides["sample_interval_s"] = args.delta
    mission = Mission(load_scenario(args.params, **overrides))
    program = mission.program
    if args.step or args.mass_kg is not None or args.energy_mj is not None:
        mass = program.initial_mass_kg if args.mass_kg is None else args.mass_kg
        energy = program.initial_energy_mj if args.energy_mj is None else args.energy_mj
        try:
            program = mission.program_at(args.step, mass, energy)
        except ProgramError:
            raise
        except ValueError as exc:
            raise CliError(f"--step: {exc}") from None
    text = dumps(program_to_json(program)) + "\n"
    if args.output:
        try:
            with open(args.output, "w", encoding="utf-8") as fh:
                fh.write(text)
        except OSError as exc:
            raise CliError(f"--output {args.output}: {exc.strerror}") from None
    else:
        sys.stdout.write(text)
    return EXIT_OK


def _cmd_table2(args: argparse.Namespace) -> int:
    """Table II: closed-loop fuel of CDCS, constant and variable mass, and conventional."""
    import json

    from .studies.table2 import format_table2, reproduce_table2

    table = reproduce_table2(args.params)
    print(format_table2(table))
    if args.json:
        _write_text(args.json, json.dumps(table, indent=1) + "\n")
        print(f"written {args.json}")
    return EXIT_OK


def _cmd_simulate(args: argparse.Namespace) -> int:
    """One closed-loop flight; the time series to CSV or JSON, the fuel burnt on stdout."""
    from .collector import collector_off
    from .params import load_scenario
    from .studies.closed_loop import fly

    overrides: dict[str, object] = {"architecture": args.architecture}
    if args.delta is not None:
        overrides["sample_interval_s"] = args.delta
    scenario = load_scenario(args.params, **overrides)
    amendments: tuple[Any, ...] = ()
    if args.amend:
        from .amendments import load_amendments

        amendments = load_amendments(args.amend)
    with collector_off():  # as in the bench's closed loops
        result = fly(scenario, args.strategy, amendments=amendments)
    if amendments:
        from .studies.regret import clairvoyant, revision_lines

        figures = clairvoyant(result) if result.scenario.flight_plan.revision else None
        result.extra.update(figures or {})
        print("\n".join(revision_lines(result, figures)))
    if args.output:
        if args.output.endswith(".json"):
            result.write_json(args.output)
        elif args.output.endswith(".csv"):
            result.write_csv(args.output)
        else:
            raise CliError(f"--output {args.output}: must end in .csv or .json")
    s = result.summary()
    print(f"fuel burnt: {s['fuel_burnt_kg']:.3f} kg ({scenario.name}, {scenario.architecture}, "
          f"{args.strategy}, delta = {scenario.sample_interval_s:g} s); final energy "
          f"{s['final_energy_mj']:.3f} MJ per system; smallest energy margin "
          f"{s['min_energy_margin_mj']:.3g} MJ; {s['fallbacks']} fallbacks; solver loaded in "
          f"{s['solver_load_s']:.3f} s before the first step")
    return EXIT_OK


def _cmd_bench(args: argparse.Namespace) -> int:
    """ADMM against Clarabel and ECOS (and the NLP) on the same instances (studies.bench)."""
    import json
    from pathlib import Path

    from .studies import bench

    given = {"sizes": tuple(args.sizes) if args.sizes else None, "repeat": args.repeat,
             "mpc_steps": args.mpc_steps}
    options = dict(bench.QUICK) if args.quick else {}
    options.update({k: v for k, v in given.items() if v is not None})
    if args.mpc_deltas is not None:
        options["mpc_deltas_s"] = tuple(args.mpc_deltas)
    try:
        config = bench.BenchConfig(params=args.params, architectures=tuple(args.arch),
                                   repeat_large=args.repeat_large, nlp=not args.no_nlp,
                                   seed=args.seed, mpc_interleaved=args.mpc_interleaved,
                                   **options)
        doc = bench.run_bench(config, progress=lambda line: print(
            f"hybrid-em bench: {line}", file=sys.stderr, flush=True))
    except bench.BenchError as exc:
        raise CliError(str(exc)) from None
    print(bench.format_table(doc))
    path = Path(args.json)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f"--json {path}: {exc.strerror}") from None
    _write_text(str(path), json.dumps(doc, indent=1, allow_nan=False) + "\n")
    print(f"written {path}")
    return EXIT_OK


def _campaign_settings(args: argparse.Namespace) -> CampaignSettings:
    from .studies.campaign import CampaignError, CampaignSettings

    scheduler = args.scheduler or "process"
    try:
        return CampaignSettings(scheduler=scheduler, workers=args.workers,
                                progress=not args.no_progress, retry_failed=args.retry_failed)
    except CampaignError as exc:
        raise CliError(f"--scheduler/--workers: {exc}") from None


def _unwritable(option: str, path: object, exc: OSError) -> str:
    where = f" ({exc.filename})" if exc.filename and str(exc.filename) != str(path) else ""
    return f"{option} {path}: cannot be written{where}: {exc.strerror or exc}"


def _campaign_line(name: str, r: CampaignReport, paths: dict[str, Path]) -> str:
    return (f"{name}: {len(r.records)} cases ({r.ran} run now, {r.skipped} already done, "
            f"{r.failed} failed) in {r.wall_time_s:.1f} s; written "
            + ", ".join(str(p) for p in paths.values()))


def _cmd_study(args: argparse.Namespace) -> int:
    """One study of Section VI: its cases as a campaign, then NAME.csv/.json/.png in --out."""
    from .studies.campaign import CampaignError
    from .studies.cases import CaseError
    from .studies.registry import run_study
    from .studies.study import StudyOptions

    if args.params not in PARAMETER_SETS and not os.path.isfile(args.params):
        raise CliError(f"--params {args.params!r}: neither a parameter set "
                       f"({', '.join(PARAMETER_SETS)}) nor a YAML file")
    options = StudyOptions(params=args.params, architecture=args.architecture,
                           quick=args.quick, closed_loop=args.closed_loop,
                           instances=args.instances, seed=args.seed, flights=args.flights,
                           windmilling_efficiency=args.windmilling_efficiency)
    try:
        out = run_study(args.name, args.out, options, _campaign_settings(args))
    except (CampaignError, CaseError) as exc:
        raise CliError(str(exc)) from None
    except OSError as exc:
        raise CliError(_unwritable("--out", args.out, exc)) from None
    print(_campaign_line(args.name, out.report, dict(out.paths)))
    if args.name == "disturbed-flights":
        from .studies.disturbed_flights import summary_line
        print(summary_line(out.summary))
    return EXIT_UNSOLVED if out.report.failed else EXIT_OK


def _cmd_campaign(args: argparse.Namespace) -> int:
    """A user grid: every combination as a case; table.csv, NAME.png and cases/ in --out."""
    from pathlib import Path  # noqa: F811 - the TYPE_CHECKING import is not there at run time

    from .studies import figures
    from .studies.campaign import WARN_CASES, CampaignError, grid_table, load_grid, run_campaign
    from .studies.study import write_csv

    try:
        name, cases = load_grid(args.grid, args.max_cases)
        if len(cases) > WARN_CASES:
            print(f"hybrid-em: warning: {len(cases)} cases (one JSON record each in "
                  f"{args.out}/cases); --max-cases {args.max_cases}", file=sys.stderr)
        report = run_campaign(cases, args.out, _campaign_settings(args), desc=name)
    except CampaignError as exc:
        raise CliError(f"{args.grid}: {exc}") from None
    except OSError as exc:
        raise CliError(_unwritable("--out", args.out, exc)) from None
    rows = grid_table(cases, report)
    out = Path(args.out)
    paths = {"table": out / "table.csv", "figure": out / f"{name}.png"}
    try:
        write_csv(paths["table"], rows)
        x = next(iter(cases[0].spec.get("label") or {}), "delta") if cases else "delta"
        figures.save(figures.grid_figure(rows, x, f"campaign {name}"), paths["figure"])
    except OSError as exc:
        raise CliError(_unwritable("--out", args.out, exc)) from None
    print(_campaign_line(name, report, paths))
    return EXIT_UNSOLVED if report.failed else EXIT_OK


def _cmd_report(args: argparse.Namespace) -> int:
    """The figures and pages of recorded or offline flights (studies.report)."""
    from .studies.report import ReportError, format_report, make_report

    try:
        report = make_report(args.runs, args.out, params=args.params,
                             architecture=args.architecture)
    except ReportError as exc:
        raise CliError(str(exc)) from None
    print(format_report(report))
    return EXIT_OK


def _write_text(path: str, text: str) -> None:
    try:
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(text)
    except OSError as exc:
        raise CliError(f"{path}: {exc.strerror}") from None


# --------------------------------------------------------------------------- parser


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number > 0")
    return value


def _int_at_least(low: int) -> Callable[[str], int]:
    """An argparse type: an integer >= low."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"{text!r} must be >= {low}")
        return value

    return parse


_positive_int = _int_at_least(1)
_nonnegative_int = _int_at_least(0)


def build_parser() -> argparse.ArgumentParser:
    from .problem_format import MAX_HORIZON, MAX_PROBLEM_BYTES  # after _single_threaded_blas

    parser = _Parser(prog="hybrid-em", description=(
        "Predictive energy management of hybrid-electric aircraft: solve instances of the "
        "convex program (30) and write them for the reference scenarios."))
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    solve = sub.add_parser("solve", help="solve a problem-v1 JSON; result-v1 JSON on stdout",
                           description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    solve.add_argument("--solver", choices=SOLVERS, default="admm",
                       help="admm (default), oracle (CVXPY + Clarabel) or nlp (IPOPT on the "
                            "nonconvex (m, P) form)")
    solve.add_argument("problem", metavar="PROBLEM.json", help="problem file, '-' for stdin")
    solve.add_argument("--max-horizon", type=_positive_int, default=MAX_HORIZON, metavar="N",
                       help=f"refuse problems longer than N steps (default {MAX_HORIZON})")
    solve.add_argument("--max-bytes", type=_positive_int, default=MAX_PROBLEM_BYTES,
                       metavar="B", help=f"refuse problem text over B bytes (default "
                                         f"{MAX_PROBLEM_BYTES})")
    solve.add_argument("--time-limit", type=_positive_float, metavar="S",
                       help="admm only: stop after S s of solving with the best feasible plan "
                            "so far (status time_limit, exit 1, its gap in the JSON)")
    solve.set_defaults(func=_cmd_solve)

    prob = sub.add_parser("problem", help="write the problem-v1 JSON of a scenario to stdout")
    prob.add_argument("--params", default="paper",
                      help="parameter set: paper, authors-code, or a YAML path")
    prob.add_argument("--architecture", choices=("parallel", "series"), default="parallel")
    prob.add_argument("--delta", type=_positive_float, metavar="S",
                      help="sample interval in s (default: the set's)")
    prob.add_argument("--step", type=_nonnegative_int, default=0, metavar="K",
                      help="first step of the shrinking horizon (default 0)")
    prob.add_argument("--mass-kg", type=_positive_float,
                      help="aircraft mass at step K (default: the take-off mass)")
    prob.add_argument("--energy-mj", type=float,
                      help="battery energy per system at step K (default: the initial one)")
    prob.add_argument("--output", "-o", metavar="FILE", help="write to FILE, not stdout")
    prob.set_defaults(func=_cmd_problem)

    table2 = sub.add_parser("table2", help="Table II: closed-loop fuel of the six cases and "
                                           "the conventional aircraft, beside the paper's")
    table2.add_argument("--params", default="paper",
                        help="parameter set: paper (Table I), authors-code, or a YAML path")
    table2.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    table2.set_defaults(func=_cmd_table2)
    simulate = sub.add_parser("simulate", help="one closed-loop flight (offline)")
    simulate.add_argument("--params", default="paper",
                          help="parameter set: paper, authors-code, or a YAML path")
    simulate.add_argument("--architecture", choices=("parallel", "series"), default="parallel")
    simulate.add_argument("--strategy", "--solver", dest="strategy", default="admm",
                          choices=("admm", "oracle", "constant_mass", "cdcs", "conventional"),
                          help="planner at every step (default admm)")
    simulate.add_argument("--delta", type=_positive_float, metavar="S",
                          help="sample interval in s (default: the set's)")
    simulate.add_argument("--output", "-o", metavar="FILE",
                          help="time series to FILE (.csv or .json)")
    simulate.add_argument("--amend", metavar="FILE",
                          help="YAML list of flight-plan amendments flown in flight, e.g. "
                               "'- {at_s: 1800, hold_s: 600}' (also cruise_altitude_m, "
                               "cruise_airspeed_m_s, cut_s); the summary lists each revision "
                               "and the regret against the clairvoyant flight")
    simulate.set_defaults(func=_cmd_simulate)

    bench = sub.add_parser(
        "bench", help="ADMM vs Clarabel and ECOS (and the NLP on IPOPT): times, accuracy, "
                      "scaling and the warm MPC, on the same instances",
        description="Times (median, min, max over repeats; each interior-point solver by its "
                    "own solve time, ADMM against the faster), iterations, fuel error against a "
                    "tight Clarabel solve, duality gap, bound violations, fitted exponents, and "
                    "a noisy closed loop with warm-started ADMM against both step by step. "
                    "A table on stdout, the figures as JSON; no assertion on any timing.")
    bench.add_argument("--params", default="paper",
                       help="parameter set: paper, authors-code, or a YAML path")
    bench.add_argument("--sizes", type=_positive_int, nargs="+", metavar="N",
                       help="horizons N, delta = mission duration / N (default 60 360 3600)")
    bench.add_argument("--arch", nargs="+", choices=("parallel", "series"),
                       default=["parallel", "series"], help="architectures (default both)")
    bench.add_argument("--repeat", type=_positive_int, metavar="R",
                       help="repeats per instance (default 5)")
    bench.add_argument("--repeat-large", type=_positive_int, default=3, metavar="R",
                       help="at most R repeats at N >= 1000 (default 3)")
    bench.add_argument("--no-nlp", action="store_true", help="skip the NLP (run at N = 60 only)")
    bench.add_argument("--mpc-deltas", type=_positive_float, nargs="*", metavar="S",
                       help="sample intervals of the warm-MPC closed loops (default 60 10; "
                            "none: no closed loop)")
    bench.add_argument("--mpc-steps", type=_positive_int, metavar="K",
                       help="fly only the first K steps of each closed loop (default: all)")
    bench.add_argument("--mpc-interleaved", action="store_true",
                       help="solve Clarabel inside the closed loop right after each MPC "
                            "step (default: on the recorded step programs after the flight; "
                            "the controller flies alone, as deployed)")
    bench.add_argument("--seed", type=_nonnegative_int, default=0,
                       help="seed of the closed loop's sensor noise (default 0)")
    bench.add_argument("--quick", action="store_true",
                       help="smoke run: sizes 60, one repeat, 5 closed-loop steps (explicit "
                            "options win)")
    bench.add_argument("--json", default=os.path.join("runs", "bench.json"), metavar="PATH",
                       help="write the figures to PATH (default runs/bench.json)")
    bench.set_defaults(func=_cmd_bench)

    report = sub.add_parser(
        "report", help="figures (PNG) and a page (report.md, report.html) of flights: power "
                       "split, battery and fuel, solver per step, margins; several runs: the "
                       "strategy comparison",
        description="RUN: a 'make flight' run directory (runs/NAME, runs/latest), a rosbag2 "
                    "bag of the hybrid-em topics, or the .csv/.json of 'hybrid-em simulate -o'. "
                    "Nothing is opened: the pages are files (the HTML one with the figures "
                    "inlined).")
    report.add_argument("runs", nargs="+", metavar="RUN_OR_BAG")
    report.add_argument("--out", metavar="DIR",
                        help="output directory (default: the first run's report/: "
                             "runs/NAME/report, or beside the bag or the CSV)")
    report.add_argument("--params",
                        help="parameter set or YAML of runs without summary.json (bags, CSVs; "
                             "default paper)")
    report.add_argument("--architecture", choices=("parallel", "series"),
                        help="architecture, for data that does not say (default: the data's)")
    report.set_defaults(func=_cmd_report)

    from .studies.registry import STUDIES

    def executor_options(p: argparse.ArgumentParser) -> None:
        p.add_argument("--out", required=True, metavar="DIR",
                       help="output directory (a rerun skips the cases already in DIR/cases)")
        p.add_argument("--scheduler", metavar="WHERE",
                       help="'local': a Dask LocalCluster on 127.0.0.1; 'tcp://HOST:PORT': a "
                            "running Dask scheduler; 'serial': in this process (default: a "
                            "local process pool)")
        p.add_argument("--workers", type=_positive_int, default=2, metavar="N",
                       help="worker processes of the pool or LocalCluster (default 2)")
        p.add_argument("--retry-failed", action="store_true",
                       help="run again the cases recorded as failed")
        p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")

    study = sub.add_parser(
        "study", help="one study of Section VI: a table (CSV, JSON) and a figure (PNG)",
        description="Studies: " + "; ".join(f"{k}: {v.title}" for k, v in STUDIES.items()))
    study.add_argument("name", choices=list(STUDIES), metavar="NAME",
                       help=", ".join(STUDIES))
    executor_options(study)
    study.add_argument("--params", default="paper",
                       help="parameter set: paper, authors-code, or a YAML path")
    study.add_argument("--architecture", choices=("parallel", "series"), default="parallel",
                       help="architecture (battery-sizing flies both)")
    study.add_argument("--quick", action="store_true",
                       help="reduced size: fewer values, delta = 300 s where the paper has 10 s")
    study.add_argument("--closed-loop", action="store_true",
                       help="fly the MPC closed loop (beta0, beta1, resistance, "
                            "saturation-windmilling, battery-sizing)")
    study.add_argument("--instances", type=_positive_int, metavar="K",
                       help="monte-carlo instances (default 100, --quick 3)")
    study.add_argument("--flights", type=_positive_int, metavar="N",
                       help="disturbed-flights flights (default 1000, --quick 4)")
    study.add_argument("--seed", type=_nonnegative_int, default=0,
                       help="seed of monte-carlo and disturbed-flights (default 0)")
    study.add_argument("--windmilling-efficiency", type=float, default=0.5, metavar="ETA",
                       help="eta_w of saturation-windmilling (default 0.5, the authors' code)")
    study.set_defaults(func=_cmd_study)

    campaign = sub.add_parser(
        "campaign", help="a user grid (YAML) of parameters, strategies and deltas",
        description="GRID.yaml keys: name, params, architecture, strategy, delta, mode "
                    "(open_loop, closed_loop), battery_moves_aircraft, admm, oracle, and grid: "
                    "dotted scenario keys (battery.mass_kg, powertrain.fuel_beta1_kg_mj, ...) "
                    "mapped to lists of values. architecture, strategy, delta and mode may be "
                    "lists too; the cases are the product of all lists.")
    campaign.add_argument("grid", metavar="GRID.yaml")
    campaign.add_argument("--max-cases", type=_positive_int, default=10_000, metavar="N",
                          help="refuse a grid of more than N cases (default 10000)")
    executor_options(campaign)
    campaign.set_defaults(func=_cmd_campaign)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``hybrid-em``; returns the exit status."""
    _single_threaded_blas()
    from .program import ProgramError

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return int(args.func(args))
    except (CliError, ProgramError, ConfigError) as exc:
        print(f"hybrid-em: {_one_line(str(exc))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("hybrid-em: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return EXIT_OK
    except Exception as exc:  # noqa: BLE001 - the promise is one line, never a traceback
        print(f"hybrid-em: internal error: {type(exc).__name__}: {_one_line(str(exc))}",
              file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
