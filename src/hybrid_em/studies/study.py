"""What every study of ``hybrid-em study NAME`` is made of, and the helpers they share.

A study is a list of cases (:mod:`hybrid_em.studies.cases`), run as a campaign
(:mod:`hybrid_em.studies.campaign`), and an assembly of their records into a table (``NAME.csv``),
a summary (``NAME.json``) and a figure (``NAME.png``, drawn from the table's rows by
:mod:`hybrid_em.studies.figures`). Defaults are the paper's settings; ``quick`` runs a reduced
version (fewer values, a coarser grid) for tests and smoke runs. The studies themselves are in
one module per family (:mod:`hybrid_em.studies.registry` lists them).
"""

from __future__ import annotations

import csv
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .campaign import CampaignReport, Case

Rows = list[dict[str, Any]]

PAPER_CONVERGENCE = {"eps_abs": 0.0, "eps_rel": 5e-5, "penalty_update_interval": 50,
                     "eps_gap": 0.0, "stall_window": 0, "max_iterations": 100000,
                     "penalty_rule": "shared", "tau_max": 2.0, "mu": 5.0,
                     "over_relaxation": 1.6}
"""Section VI-C's ADMM settings (eps_abs = 0, eps_rel = 5e-5, F_sigma = 50, at most 1e5
iterations) and Section V's penalty rule (tau_max = 2, mu = 5, as in the authors' code), with
our certificate and stall stop off so that the residual rule decides."""
TIGHT_ORACLE = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}
FINE_DELTA_S = 10.0
"""The sample interval of Section VI-C's solves (Figs. 12-17)."""
QUICK_DELTA_S = 300.0
"""The sample interval of every quick study."""


@dataclass(frozen=True)
class StudyOptions:
    """What a study is run on."""

    params: str = "paper"
    """Parameter set name or YAML path."""
    architecture: str = "parallel"
    """Architecture of the single-architecture studies (battery-sizing flies both)."""
    quick: bool = False
    """Fewer values and a coarser grid (tests, smoke runs)."""
    closed_loop: bool = False
    """Fly the closed loop in the profile studies and battery-sizing."""
    instances: int | None = None
    """Monte Carlo instances (default 100, quick 3)."""
    seed: int = 0
    flights: int | None = None
    """Disturbed flights (default 1000, quick 4)."""
    windmilling_efficiency: float = 0.5
    """eta_w of saturation-windmilling (the authors' code; the paper calls 0.1-0.2 realistic)."""


@dataclass
class StudyOutput:
    """What :func:`hybrid_em.studies.registry.run_study` made: the table's rows, the summary,
    the figure, the campaign's report and the files written."""

    name: str
    rows: Rows
    summary: dict[str, Any]
    figure: Any
    report: CampaignReport
    paths: dict[str, Path] = field(default_factory=dict)


@dataclass(frozen=True)
class Study:
    """A study: its name (``hybrid-em study NAME``), its title, how to make its cases from the
    options, and how to assemble their records into (rows, summary, figure)."""

    name: str
    title: str
    cases: Callable[[StudyOptions], list[Case]]
    assemble: Callable[[list[Case], CampaignReport, StudyOptions],
                       tuple[Rows, dict[str, Any], Any]]


def case_spec(opts: StudyOptions, strategy: str, label: dict[str, Any],
              **kw: Any) -> dict[str, Any]:
    """A case's spec (:func:`hybrid_em.studies.cases.run_case`) on the options' parameter set and
    architecture; keyword arguments that are None are left out (the case's default)."""
    spec: dict[str, Any] = {"params": opts.params,
                            "architecture": kw.pop("architecture", opts.architecture),
                            "strategy": strategy, "label": label}
    for key, value in kw.items():
        if value is not None:
            spec[key] = value
    return spec


def loop_mode(opts: StudyOptions) -> str:
    """The case mode the options ask for: the closed loop or a whole-flight open-loop solve."""
    return "closed_loop" if opts.closed_loop else "open_loop"


def case_result(report: CampaignReport, case: Case) -> dict[str, Any] | None:
    """The case's result record, None if it failed or did not run."""
    return report.result(case.key)


def case_failures(cases: Sequence[Case], report: CampaignReport) -> list[dict[str, Any]]:
    """Key, label and error of every case that did not end ok (for the summary)."""
    out = []
    for c in cases:
        rec = report.records.get(c.key, {})
        if rec.get("status") != "ok":
            out.append({"key": c.key, "label": c.spec.get("label"),
                        "error": rec.get("error", "not run")})
    return out


#: The per-step series of a case's result that :func:`series_rows` writes to the table.
SERIES_FIELDS = ("time_s", "battery_power_mw", "battery_output_power_mw", "motor_power_mw",
                 "gas_turbine_power_mw", "generator_power_mw", "drive_power_mw", "energy_mj",
                 "mass_kg", "fuel_rate_kg_s")


def series_rows(cases: Sequence[Case], report: CampaignReport,
                tags: Callable[[Case], dict[str, Any]]) -> Rows:
    """Long format: one row per (case, step) with the case's tags and its time series."""
    rows: Rows = []
    for case in cases:
        res = case_result(report, case)
        if res is None:
            continue
        s = res["series"]
        cap = res["capacity_mj"]
        for i in range(res["horizon"]):
            row = dict(tags(case))
            row.update({k: s[k][i] for k in SERIES_FIELDS})
            e = s["energy_mj"][i]
            row["soc"] = None if e is None else e / cap
            rows.append(row)
    return rows


def fine_delta(opts: StudyOptions) -> float:
    """The sample interval of Figs. 12-17's solves (10 s; quick: 300 s)."""
    return QUICK_DELTA_S if opts.quick else FINE_DELTA_S


def write_csv(path: Path, rows: Rows) -> None:
    """Rows as CSV, the columns in first-seen order (a row without a column leaves it empty)."""
    names: list[str] = []
    for row in rows:
        names.extend(k for k in row if k not in names)
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=names)
        writer.writeheader()
        writer.writerows(rows)
