"""Section VI-C's Monte Carlo: the nonconvex NLP (IPOPT) against ADMM on instances whose battery
mass per system is uniform in 1000-3000 kg; the variance of the mean |P_b(NLP) - P_b(ADMM)| is
the figure the paper gives (9.3e-5 MW^2).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .campaign import CampaignReport, Case, make_case
from .study import (
    QUICK_DELTA_S,
    Rows,
    Study,
    StudyOptions,
    case_failures,
    case_result,
    case_spec,
)

PAPER_MC_VARIANCE_MW2 = 9.3e-5
"""The variance of the per-instance mean |P_b(NLP) - P_b(ADMM)| Section VI-C reports."""


def monte_carlo_masses(opts: StudyOptions) -> np.ndarray:
    """The battery masses of the instances: the draws of
    nlp_monte_carlo.monte_carlo_battery_sizes."""
    n = opts.instances or (3 if opts.quick else 100)
    return np.random.default_rng(opts.seed).uniform(1000.0, 3000.0, size=n)


def _mc_cases(opts: StudyOptions) -> list[Case]:
    out = []
    delta = QUICK_DELTA_S if opts.quick else None
    for i, mass in enumerate(monte_carlo_masses(opts)):
        for solver in ("nlp", "admm"):
            label = {"solver": solver, "instance": i, "battery_mass_kg": float(mass)}
            spec = case_spec(opts, solver, label, set={"battery.mass_kg": float(mass)},
                             delta=delta)
            out.append(make_case(spec, f"{solver}_{i:03d}"))
    return out


def _mc_assemble(cases: list[Case], report: CampaignReport, opts: StudyOptions
                 ) -> tuple[Rows, dict[str, Any], Any]:
    from . import figures

    rows: Rows = []
    pointwise: list[float] = []
    for nlp, admm in zip(cases[::2], cases[1::2], strict=True):
        rn, ra = case_result(report, nlp), case_result(report, admm)
        if rn is None or ra is None:
            continue
        diff = (np.array(rn["series"]["battery_power_mw"], dtype=float)
                - np.array(ra["series"]["battery_power_mw"], dtype=float))
        pointwise.extend(diff.tolist())
        rows.append({"instance": nlp.spec["label"]["instance"],
                     "battery_mass_kg": nlp.spec["label"]["battery_mass_kg"],
                     "mae_mw": float(np.mean(np.abs(diff))),
                     "fuel_nlp_kg": rn["fuel_kg"], "fuel_admm_kg": ra["fuel_kg"],
                     "fuel_difference_kg": rn["fuel_kg"] - ra["fuel_kg"],
                     "nlp_time_s": rn["solve_time_s"], "admm_time_s": ra["solve_time_s"],
                     "nlp_status": rn["solver_status"], "admm_status": ra["solver_status"]})
    mae = np.array([r["mae_mw"] for r in rows])
    summary = {"instances": len(rows),
               "error_variance_mw2": float(np.var(mae)) if mae.size else None,
               "pointwise_error_variance_mw2": float(np.var(pointwise)) if pointwise else None,
               "paper_error_variance_mw2": PAPER_MC_VARIANCE_MW2,
               "mean_mae_mw": float(mae.mean()) if mae.size else None,
               "nlp_optimal": sum(r["nlp_status"] == "optimal" for r in rows),
               "nlp_mean_time_s": float(np.mean([r["nlp_time_s"] for r in rows])) if rows
               else None,
               "admm_mean_time_s": float(np.mean([r["admm_time_s"] for r in rows])) if rows
               else None,
               "failures": case_failures(cases, report)}
    fig = figures.monte_carlo(rows, f"NLP (IPOPT) against ADMM, {len(rows)} battery sizes")
    return rows, summary, fig



STUDIES: tuple[Study, ...] = (
    Study("monte-carlo", "Section VI-C: NLP against ADMM over random battery sizes",
          _mc_cases, _mc_assemble),
)
