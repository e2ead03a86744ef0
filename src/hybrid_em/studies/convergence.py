"""Section VI-C's convergence studies: ADMM's accuracy, iterations and time against the relative
tolerance (Fig. 12), the penalty update interval F_sigma (Fig. 13) and the horizon N (Fig. 14),
beside Clarabel, each against a tight Clarabel solve of the same instance.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .campaign import CampaignReport, Case, make_case
from .study import (
    PAPER_CONVERGENCE,
    TIGHT_ORACLE,
    Rows,
    Study,
    StudyOptions,
    case_failures,
    case_result,
    case_spec,
    fine_delta,
)


def _fit_slope(x: Sequence[float], y: Sequence[float]) -> float | None:
    """Least-squares slope of log y on log x (None with fewer than two usable points)."""
    pts = [(math.log(a), math.log(b)) for a, b in zip(x, y, strict=True)
           if a is not None and b is not None and a > 0 and b > 0]
    if len({p[0] for p in pts}) < 2:
        return None
    lx, ly = np.array(pts).T
    return float(np.polyfit(lx, ly, 1)[0])


def _tolerance_cases(opts: StudyOptions) -> list[Case]:
    eps = (1e-2, 1e-4) if opts.quick else (1e-2, 1e-3, 1e-4, 5e-5, 1e-5, 1e-6)
    delta = fine_delta(opts)
    out = [make_case(case_spec(opts, "oracle", {"solver": "reference"}, delta=delta,
                               oracle=TIGHT_ORACLE), "reference")]
    for e in eps:
        admm = dict(PAPER_CONVERGENCE, eps_rel=e, penalty_update_interval=100000)
        out.append(make_case(case_spec(opts, "admm", {"solver": "admm", "eps_rel": e},
                                       delta=delta, admm=admm), f"admm_eps={e:g}"))
        tol = {"tol_gap_abs": e, "tol_gap_rel": e, "tol_feas": e}
        out.append(make_case(case_spec(opts, "oracle", {"solver": "oracle", "eps_rel": e},
                                       delta=delta, oracle=tol), f"oracle_eps={e:g}"))
    return out


def _scalar_rows(cases: Sequence[Case], report: CampaignReport, reference: dict[Any, float],
                 ref_key: Callable[[Case], Any]) -> Rows:
    rows = []
    for c in cases:
        res = case_result(report, c)
        if res is None or c.spec["label"].get("solver") == "reference":
            continue
        ref = reference.get(ref_key(c))
        fuel = res["fuel_kg"]
        err = None if fuel is None or ref is None else abs(fuel - ref) / ref
        rows.append({**c.spec["label"], "fuel_kg": fuel, "reference_fuel_kg": ref,
                     "rel_error": err, "iterations": res["iterations"],
                     "solve_time_s": res["solve_time_s"],
                     "backend_time_s": res["backend_time_s"], "outcome": res["outcome"],
                     "solver_status": res["solver_status"]})
    return rows


def _slopes(rows: Rows, x: str, keys: Sequence[str]) -> dict[str, dict[str, float | None]]:
    out: dict[str, dict[str, float | None]] = {}
    for solver in dict.fromkeys(r["solver"] for r in rows):
        part = [r for r in rows if r["solver"] == solver]
        out[solver] = {k: _fit_slope([r[x] for r in part], [r[k] for r in part]) for k in keys}
    return out


def _against_first(cases: list[Case], report: CampaignReport
                   ) -> tuple[Rows, dict[Any, float]]:
    """The scalar rows of a convergence sweep, against the first case (the tight reference)."""
    ref = case_result(report, cases[0])
    reference = {None: ref["fuel_kg"]} if ref else {}
    return _scalar_rows(cases, report, reference, lambda c: None), reference


def _tolerance_assemble(cases: list[Case], report: CampaignReport, opts: StudyOptions
                        ) -> tuple[Rows, dict[str, Any], Any]:
    from . import figures

    rows, reference = _against_first(cases, report)
    summary = {"delta_s": fine_delta(opts), "reference_fuel_kg": reference.get(None),
               "exponents_vs_eps_rel": _slopes(rows, "eps_rel",
                                               ("rel_error", "iterations", "solve_time_s")),
               "failures": case_failures(cases, report)}
    fig = figures.convergence(rows, "eps_rel", "relative tolerance eps_rel",
                              "Relative tolerance (eps_abs = 0, F_sigma = 1e5)")
    return rows, summary, fig


def _penalty_cases(opts: StudyOptions) -> list[Case]:
    fs = (50, 100000) if opts.quick else (10, 20, 50, 100, 200, 500, 1000, 10000, 100000)
    delta = fine_delta(opts)
    out = [make_case(case_spec(opts, "oracle", {"solver": "reference"}, delta=delta,
                               oracle=TIGHT_ORACLE), "reference"),
           make_case(case_spec(opts, "oracle", {"solver": "oracle"}, delta=delta), "oracle")]
    for f in fs:
        admm = dict(PAPER_CONVERGENCE, penalty_update_interval=f)
        label = {"solver": "admm", "penalty_update_interval": f, "update_frequency": 1.0 / f}
        out.append(make_case(case_spec(opts, "admm", label, delta=delta, admm=admm),
                             f"admm_F={f}"))
    return out


def _penalty_assemble(cases: list[Case], report: CampaignReport, opts: StudyOptions
                      ) -> tuple[Rows, dict[str, Any], Any]:
    from . import figures

    rows, reference = _against_first(cases, report)
    admm = [r for r in rows if r["solver"] == "admm"]
    oracle = [r for r in rows if r["solver"] == "oracle"]
    summary = {"delta_s": fine_delta(opts), "reference_fuel_kg": reference.get(None),
               "exponents_vs_update_frequency": _slopes(
                   admm, "update_frequency", ("rel_error", "iterations", "solve_time_s")),
               "oracle": oracle[0] if oracle else None,
               "failures": case_failures(cases, report)}
    fig = figures.convergence(admm, "update_frequency", "update frequency 1/F_sigma",
                              "Penalty update interval (eps_rel = 5e-5)", reference=oracle)
    return rows, summary, fig


def _horizon_cases(opts: StudyOptions) -> list[Case]:
    ns = (12, 30) if opts.quick else (30, 60, 120, 240, 360, 720, 1800, 3600)
    out = []
    for n in ns:
        delta = 3600.0 / n
        out.append(make_case(case_spec(opts, "admm", {"solver": "admm", "N": n}, delta=delta,
                                       admm=PAPER_CONVERGENCE), f"admm_N={n}"))
        out.append(make_case(case_spec(opts, "oracle", {"solver": "oracle", "N": n},
                                       delta=delta), f"oracle_N={n}"))
        out.append(make_case(case_spec(opts, "oracle", {"solver": "reference", "N": n},
                                       delta=delta, oracle=TIGHT_ORACLE), f"reference_N={n}"))
    return out


def _horizon_assemble(cases: list[Case], report: CampaignReport, opts: StudyOptions
                      ) -> tuple[Rows, dict[str, Any], Any]:
    from . import figures

    reference = {}
    for c in cases:
        res = case_result(report, c)
        if res is not None and c.spec["label"]["solver"] == "reference":
            reference[c.spec["label"]["N"]] = res["fuel_kg"]
    rows = _scalar_rows(cases, report, reference, lambda c: c.spec["label"]["N"])
    oracle = [r for r in rows if r["solver"] == "oracle"]
    summary = {"exponents_vs_N": _slopes(rows, "N", ("iterations", "solve_time_s")),
               "oracle_backend_exponent": _fit_slope([r["N"] for r in oracle],
                                                     [r["backend_time_s"] for r in oracle]),
               "paper_exponents": {"admm": 0.5, "cvx": 2.0},
               "failures": case_failures(cases, report)}
    fig = figures.convergence([r for r in rows if r["solver"] == "admm"] + oracle, "N",
                              "horizon N = T / delta",
                              "Problem dimension (eps_rel = 5e-5, F_sigma = 50)")
    return rows, summary, fig



STUDIES: tuple[Study, ...] = (
    Study("tolerance", "Fig. 12: relative tolerance", _tolerance_cases, _tolerance_assemble),
    Study("penalty-interval", "Fig. 13: penalty update interval F_sigma", _penalty_cases,
          _penalty_assemble),
    Study("horizon", "Fig. 14: problem dimension N", _horizon_cases, _horizon_assemble),
)
