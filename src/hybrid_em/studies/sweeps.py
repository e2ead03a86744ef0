"""The studies of Section VI (Figs. 7-17, the Monte Carlo of VI-C) and a battery-sizing study.

Each study is a list of cases (:mod:`hybrid_em.studies.cases`), run as a campaign, and an
assembly of their records into a table (``NAME.csv``), a summary (``NAME.json``) and a figure
(``NAME.png``, drawn from the table's rows). Defaults are the paper's settings; ``quick`` runs
a reduced version (fewer values, a coarser grid) for tests and smoke runs.

Solves are whole-flight open-loop ones (what Section VI-C and its figures show); the profile
studies of Section VI-B (beta0, resistance, saturation-windmilling) and battery-sizing can fly
the shrinking-horizon closed loop instead (``closed_loop``), which on the prediction-model plant
applies the same plan up to the solver's tolerance.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .campaign import (
    CampaignReport,
    CampaignSettings,
    Case,
    make_case,
    run_campaign,
    write_json,
)

Rows = list[dict[str, Any]]

PAPER_CONVERGENCE = {"eps_abs": 0.0, "eps_rel": 5e-5, "penalty_update_interval": 50,
                     "eps_gap": 0.0, "stall_window": 0, "max_iterations": 100000}
"""Section VI-C's ADMM settings (eps_abs = 0, eps_rel = 5e-5, F_sigma = 50, at most 1e5
iterations), with our certificate and stall stop off so that the residual rule decides."""
TIGHT_ORACLE = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}
FINE_DELTA_S = 10.0
QUICK_DELTA_S = 300.0
PAPER_MC_VARIANCE_MW2 = 9.3e-5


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
    name: str
    rows: Rows
    summary: dict[str, Any]
    figure: Any
    report: CampaignReport
    paths: dict[str, Path] = field(default_factory=dict)


@dataclass(frozen=True)
class Study:
    name: str
    title: str
    cases: Callable[[StudyOptions], list[Case]]
    assemble: Callable[[list[Case], CampaignReport, StudyOptions],
                       tuple[Rows, dict[str, Any], Any]]


def _spec(opts: StudyOptions, strategy: str, label: dict[str, Any], **kw: Any) -> dict[str, Any]:
    spec: dict[str, Any] = {"params": opts.params,
                            "architecture": kw.pop("architecture", opts.architecture),
                            "strategy": strategy, "label": label}
    for key, value in kw.items():
        if value is not None:
            spec[key] = value
    return spec


def _mode(opts: StudyOptions) -> str:
    return "closed_loop" if opts.closed_loop else "open_loop"


def _result(report: CampaignReport, case: Case) -> dict[str, Any] | None:
    return report.result(case.key)


def _failures(cases: Sequence[Case], report: CampaignReport) -> list[dict[str, Any]]:
    out = []
    for c in cases:
        rec = report.records.get(c.key, {})
        if rec.get("status") != "ok":
            out.append({"key": c.key, "label": c.spec.get("label"),
                        "error": rec.get("error", "not run")})
    return out


SERIES_FIELDS = ("time_s", "battery_power_mw", "battery_output_power_mw", "motor_power_mw",
                 "gas_turbine_power_mw", "generator_power_mw", "drive_power_mw", "energy_mj",
                 "mass_kg", "fuel_rate_kg_s")


def _series_rows(cases: Sequence[Case], report: CampaignReport,
                 tags: Callable[[Case], dict[str, Any]]) -> Rows:
    """Long format: one row per (case, step) with the case's tags and its time series."""
    rows: Rows = []
    for case in cases:
        res = _result(report, case)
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


def _fit_slope(x: Sequence[float], y: Sequence[float]) -> float | None:
    """Least-squares slope of log y on log x (None with fewer than two usable points)."""
    pts = [(math.log(a), math.log(b)) for a, b in zip(x, y, strict=True)
           if a is not None and b is not None and a > 0 and b > 0]
    if len({p[0] for p in pts}) < 2:
        return None
    lx, ly = np.array(pts).T
    return float(np.polyfit(lx, ly, 1)[0])


def _late_minus_early(rows: Rows, key: str) -> float | None:
    """Mean of ``key`` over the second half of the flight minus the first half's."""
    t = np.array([r["time_s"] for r in rows], dtype=float)
    y = np.array([r[key] for r in rows], dtype=float)
    if t.size < 2:
        return None
    mid = 0.5 * (t[0] + t[-1])
    return float(y[t >= mid].mean() - y[t < mid].mean())


def _mean_time(rows: Rows) -> float | None:
    """Energy-weighted mean time of the electrical power P_c (late plans: large)."""
    t = np.array([r["time_s"] for r in rows], dtype=float)
    p = np.array([r["battery_output_power_mw"] for r in rows], dtype=float)
    return float((t * p).sum() / p.sum()) if p.sum() > 0 else None


# --------------------------------------------------------------------- Figs. 7 and 8


def _profile_cases(key: str, values: Sequence[float], name: str
                   ) -> Callable[[StudyOptions], list[Case]]:
    def cases(opts: StudyOptions) -> list[Case]:
        vals = (values[1], values[-1]) if opts.quick else values
        delta = QUICK_DELTA_S if opts.quick else None
        return [make_case(_spec(opts, "admm", {name: v}, set={key: v}, delta=delta,
                                mode=_mode(opts)), f"{name}={v:g}") for v in vals]
    return cases


def _profile_assemble(name: str, unit: str, title: str
                      ) -> Callable[[list[Case], CampaignReport, StudyOptions],
                                    tuple[Rows, dict[str, Any], Any]]:
    def assemble(cases: list[Case], report: CampaignReport, opts: StudyOptions
                 ) -> tuple[Rows, dict[str, Any], Any]:
        from . import figures

        rows = _series_rows(cases, report, lambda c: {name: c.spec["label"][name]})
        per: list[dict[str, Any]] = []
        for c in cases:
            res = _result(report, c)
            if res is None:
                continue
            part = [r for r in rows if r[name] == c.spec["label"][name]]
            pc = np.array([r["battery_output_power_mw"] for r in part], dtype=float)
            per.append({name: c.spec["label"][name], "fuel_kg": res["fuel_kg"],
                        "final_soc": res["final_soc"], "outcome": res["outcome"],
                        "electric_late_minus_early_mw": _late_minus_early(
                            part, "battery_output_power_mw"),
                        "electric_power_std_mw": float(pc.std()) if pc.size else None,
                        "electric_energy_mean_time_s": _mean_time(part),
                        "electric_power_max_mw": float(pc.max()) if pc.size else None})
        fig = figures.profiles(rows, name, "battery_output_power_mw",
                               "electrical power P_c per system (MW)", title,
                               legend=f"{name} = {{:g}} {unit}")
        return rows, {"cases": per, "failures": _failures(cases, report)}, fig
    return assemble


# --------------------------------------------------------------------- Fig. 11

GT_3MW = {"powertrain.gas_turbine_power_bounds_mw": [0.0, 3.0]}
SW_CASES: dict[str, dict[str, Any]] = {
    "nominal": {}, "gt_3mw": GT_3MW, "windmilling": {"options.windmilling": True},
    "gt_3mw+windmilling": {**GT_3MW, "options.windmilling": True}}


def _sw_cases(opts: StudyOptions) -> list[Case]:
    out = []
    for name, base in SW_CASES.items():
        changes: dict[str, Any] = dict(base)
        if "options.windmilling" in changes:
            changes["options.windmilling_efficiency"] = opts.windmilling_efficiency
        delta = QUICK_DELTA_S if opts.quick else None
        out.append(make_case(_spec(opts, "admm", {"case": name}, set=changes, delta=delta,
                                   mode=_mode(opts)), name))
    return out


def _sw_assemble(cases: list[Case], report: CampaignReport, opts: StudyOptions
                 ) -> tuple[Rows, dict[str, Any], Any]:
    from . import figures

    rows = _series_rows(cases, report, lambda c: {"case": c.spec["label"]["case"]})
    per = []
    for c in cases:
        res = _result(report, c)
        if res is None:
            continue
        name = c.spec["label"]["case"]
        part = [r for r in rows if r["case"] == name]
        gt_up = 3.0 if "gt_3mw" in name else None
        at_limit = [] if gt_up is None else [r for r in part
                                             if r["gas_turbine_power_mw"] >= gt_up - 1e-3]
        soc = np.array([r["soc"] for r in part] + [res["final_soc"]], dtype=float)
        descent = np.array([r["drive_power_mw"] < 0 for r in part] + [False])
        # SOC gained over the steps with negative drive power (windmilling recharges there)
        rise = float(np.sum(np.clip(np.diff(soc)[descent[:-1]], 0, None))) if soc.size > 1 \
            else 0.0
        per.append({"case": name, "fuel_kg": res["fuel_kg"], "final_soc": res["final_soc"],
                    "min_soc": float(np.nanmin(soc)), "soc_gain_in_descent": rise,
                    "steps_negative_drive": int(descent.sum()),
                    "gas_turbine_max_mw": max(r["gas_turbine_power_mw"] for r in part),
                    "steps_at_gas_turbine_limit": None if gt_up is None else len(at_limit),
                    "motor_power_at_limit_mw": float(np.mean([r["motor_power_mw"]
                                                              for r in at_limit]))
                    if at_limit else None})
    fig = figures.saturation_windmilling(
        rows, f"Gas turbine limit 3 MW and windmilling (eta_w = {opts.windmilling_efficiency:g})")
    return rows, {"cases": per, "windmilling_efficiency": opts.windmilling_efficiency,
                  "failures": _failures(cases, report)}, fig


# --------------------------------------------------------------------- Figs. 12-14


def _fine_delta(opts: StudyOptions) -> float:
    return QUICK_DELTA_S if opts.quick else FINE_DELTA_S


def _tolerance_cases(opts: StudyOptions) -> list[Case]:
    eps = (1e-2, 1e-4) if opts.quick else (1e-2, 1e-3, 1e-4, 5e-5, 1e-5, 1e-6)
    delta = _fine_delta(opts)
    out = [make_case(_spec(opts, "oracle", {"solver": "reference"}, delta=delta,
                           oracle=TIGHT_ORACLE), "reference")]
    for e in eps:
        admm = dict(PAPER_CONVERGENCE, eps_rel=e, penalty_update_interval=100000)
        out.append(make_case(_spec(opts, "admm", {"solver": "admm", "eps_rel": e}, delta=delta,
                                   admm=admm), f"admm_eps={e:g}"))
        tol = {"tol_gap_abs": e, "tol_gap_rel": e, "tol_feas": e}
        out.append(make_case(_spec(opts, "oracle", {"solver": "oracle", "eps_rel": e},
                                   delta=delta, oracle=tol), f"oracle_eps={e:g}"))
    return out


def _scalar_rows(cases: Sequence[Case], report: CampaignReport, reference: dict[Any, float],
                 ref_key: Callable[[Case], Any]) -> Rows:
    rows = []
    for c in cases:
        res = _result(report, c)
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
    ref = _result(report, cases[0])
    reference = {None: ref["fuel_kg"]} if ref else {}
    return _scalar_rows(cases, report, reference, lambda c: None), reference


def _tolerance_assemble(cases: list[Case], report: CampaignReport, opts: StudyOptions
                        ) -> tuple[Rows, dict[str, Any], Any]:
    from . import figures

    rows, reference = _against_first(cases, report)
    summary = {"delta_s": _fine_delta(opts), "reference_fuel_kg": reference.get(None),
               "exponents_vs_eps_rel": _slopes(rows, "eps_rel",
                                               ("rel_error", "iterations", "solve_time_s")),
               "failures": _failures(cases, report)}
    fig = figures.convergence(rows, "eps_rel", "relative tolerance eps_rel",
                              "Relative tolerance (eps_abs = 0, F_sigma = 1e5)")
    return rows, summary, fig


def _penalty_cases(opts: StudyOptions) -> list[Case]:
    fs = (50, 100000) if opts.quick else (10, 20, 50, 100, 200, 500, 1000, 10000, 100000)
    delta = _fine_delta(opts)
    out = [make_case(_spec(opts, "oracle", {"solver": "reference"}, delta=delta,
                           oracle=TIGHT_ORACLE), "reference"),
           make_case(_spec(opts, "oracle", {"solver": "oracle"}, delta=delta), "oracle")]
    for f in fs:
        admm = dict(PAPER_CONVERGENCE, penalty_update_interval=f)
        out.append(make_case(_spec(opts, "admm", {"solver": "admm", "penalty_update_interval": f,
                                                  "update_frequency": 1.0 / f},
                                   delta=delta, admm=admm), f"admm_F={f}"))
    return out


def _penalty_assemble(cases: list[Case], report: CampaignReport, opts: StudyOptions
                      ) -> tuple[Rows, dict[str, Any], Any]:
    from . import figures

    rows, reference = _against_first(cases, report)
    admm = [r for r in rows if r["solver"] == "admm"]
    oracle = [r for r in rows if r["solver"] == "oracle"]
    summary = {"delta_s": _fine_delta(opts), "reference_fuel_kg": reference.get(None),
               "exponents_vs_update_frequency": _slopes(
                   admm, "update_frequency", ("rel_error", "iterations", "solve_time_s")),
               "oracle": oracle[0] if oracle else None,
               "failures": _failures(cases, report)}
    fig = figures.convergence(admm, "update_frequency", "update frequency 1/F_sigma",
                              "Penalty update interval (eps_rel = 5e-5)", reference=oracle)
    return rows, summary, fig


def _horizon_cases(opts: StudyOptions) -> list[Case]:
    ns = (12, 30) if opts.quick else (30, 60, 120, 240, 360, 720, 1800, 3600)
    out = []
    for n in ns:
        delta = 3600.0 / n
        out.append(make_case(_spec(opts, "admm", {"solver": "admm", "N": n}, delta=delta,
                                   admm=PAPER_CONVERGENCE), f"admm_N={n}"))
        out.append(make_case(_spec(opts, "oracle", {"solver": "oracle", "N": n}, delta=delta),
                             f"oracle_N={n}"))
        out.append(make_case(_spec(opts, "oracle", {"solver": "reference", "N": n}, delta=delta,
                                   oracle=TIGHT_ORACLE), f"reference_N={n}"))
    return out


def _horizon_assemble(cases: list[Case], report: CampaignReport, opts: StudyOptions
                      ) -> tuple[Rows, dict[str, Any], Any]:
    from . import figures

    reference = {}
    for c in cases:
        res = _result(report, c)
        if res is not None and c.spec["label"]["solver"] == "reference":
            reference[c.spec["label"]["N"]] = res["fuel_kg"]
    rows = _scalar_rows(cases, report, reference, lambda c: c.spec["label"]["N"])
    oracle = [r for r in rows if r["solver"] == "oracle"]
    summary = {"exponents_vs_N": _slopes(rows, "N", ("iterations", "solve_time_s")),
               "oracle_backend_exponent": _fit_slope([r["N"] for r in oracle],
                                                     [r["backend_time_s"] for r in oracle]),
               "paper_exponents": {"admm": 0.5, "cvx": 2.0},
               "failures": _failures(cases, report)}
    fig = figures.convergence([r for r in rows if r["solver"] == "admm"] + oracle, "N",
                              "horizon N = T / delta",
                              "Problem dimension (eps_rel = 5e-5, F_sigma = 50)")
    return rows, summary, fig


# --------------------------------------------------------------------- Figs. 15-17


def _robust_cases(key: str, values: Sequence[float], quick: Sequence[float], name: str
                  ) -> Callable[[StudyOptions], list[Case]]:
    def cases(opts: StudyOptions) -> list[Case]:
        out = []
        for v in (quick if opts.quick else values):
            delta = _fine_delta(opts)
            out.append(make_case(_spec(opts, "admm", {"solver": "admm", name: v},
                                       set={key: v}, delta=delta, admm=PAPER_CONVERGENCE),
                                 f"admm_{name}={v:g}"))
            out.append(make_case(_spec(opts, "oracle", {"solver": "oracle", name: v},
                                       set={key: v}, delta=delta), f"oracle_{name}={v:g}"))
        return out
    return cases


def _robust_assemble(name: str, legend: str, title: str
                     ) -> Callable[[list[Case], CampaignReport, StudyOptions],
                                   tuple[Rows, dict[str, Any], Any]]:
    def assemble(cases: list[Case], report: CampaignReport, opts: StudyOptions
                 ) -> tuple[Rows, dict[str, Any], Any]:
        from . import figures

        rows = _series_rows(cases, report, lambda c: dict(c.spec["label"]))
        per = []
        for a, o in zip(cases[::2], cases[1::2], strict=True):
            ra, ro = _result(report, a), _result(report, o)
            if ra is None or ro is None:
                continue
            pa = np.array(ra["series"]["battery_power_mw"], dtype=float)
            po = np.array(ro["series"]["battery_power_mw"], dtype=float)
            per.append({name: a.spec["label"][name], "fuel_admm_kg": ra["fuel_kg"],
                        "fuel_oracle_kg": ro["fuel_kg"],
                        "fuel_rel_error": abs(ra["fuel_kg"] - ro["fuel_kg"]) / ro["fuel_kg"],
                        "max_abs_battery_power_difference_mw": float(np.max(np.abs(pa - po))),
                        "admm_iterations": ra["iterations"],
                        "admm_solve_time_s": ra["solve_time_s"],
                        "oracle_solve_time_s": ro["solve_time_s"]})
        fig = figures.admm_vs_oracle(rows, name, legend, title)
        return rows, {"delta_s": _fine_delta(opts), "cases": per,
                      "failures": _failures(cases, report)}, fig
    return assemble


# --------------------------------------------------------------------- Monte Carlo (VI-C)


def monte_carlo_masses(opts: StudyOptions) -> np.ndarray:
    """The battery masses of the instances: the draws of nlp.monte_carlo_battery_sizes."""
    n = opts.instances or (3 if opts.quick else 100)
    return np.random.default_rng(opts.seed).uniform(1000.0, 3000.0, size=n)


def _mc_cases(opts: StudyOptions) -> list[Case]:
    out = []
    delta = QUICK_DELTA_S if opts.quick else None
    for i, mass in enumerate(monte_carlo_masses(opts)):
        for solver in ("nlp", "admm"):
            label = {"solver": solver, "instance": i, "battery_mass_kg": float(mass)}
            out.append(make_case(_spec(opts, solver, label, set={"battery.mass_kg": float(mass)},
                                       delta=delta), f"{solver}_{i:03d}"))
    return out


def _mc_assemble(cases: list[Case], report: CampaignReport, opts: StudyOptions
                 ) -> tuple[Rows, dict[str, Any], Any]:
    from . import figures

    rows: Rows = []
    pointwise: list[float] = []
    for nlp, admm in zip(cases[::2], cases[1::2], strict=True):
        rn, ra = _result(report, nlp), _result(report, admm)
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
               "failures": _failures(cases, report)}
    fig = figures.monte_carlo(rows, f"NLP (SLSQP) against ADMM, {len(rows)} battery sizes")
    return rows, summary, fig


# --------------------------------------------------------------------- battery sizing

SIZING_RANGE_KG = (100.0, 5000.0)


def sizing_masses(opts: StudyOptions) -> np.ndarray:
    return np.linspace(*SIZING_RANGE_KG, 5 if opts.quick else 100)


def _sizing_cases(opts: StudyOptions) -> list[Case]:
    from .cases import scenario_of

    base = scenario_of({"params": opts.params})
    without = base.aircraft.initial_mass_kg - base.aircraft.n_systems * base.battery.mass_kg
    out = [make_case({"params": opts.params, "architecture": "parallel",
                      "strategy": "conventional", "mode": _mode(opts),
                      "set": {"aircraft.initial_mass_kg": without},
                      "label": {"architecture": "conventional", "battery_mass_kg": 0.0}},
                     "conventional")]
    for arch in ("parallel", "series"):
        for mass in sizing_masses(opts):
            m = round(float(mass), 6)
            out.append(make_case(_spec(opts, "admm", {"architecture": arch, "battery_mass_kg": m},
                                       architecture=arch, set={"battery.mass_kg": m},
                                       battery_moves_aircraft=True, mode=_mode(opts)),
                                 f"{arch}_mb={m:g}"))
    return out


def break_even_mass(masses: Sequence[float], fuel: Sequence[float],
                    conventional_kg: float) -> float | None:
    """The battery mass beyond which the hybrid burns more than the conventional aircraft
    (linear interpolation at the last crossing from below); None if it never crosses."""
    m = np.asarray(masses, dtype=float)
    f = np.asarray(fuel, dtype=float) - conventional_kg
    for i in range(len(m) - 1, 0, -1):
        if f[i - 1] <= 0 < f[i]:
            return float(m[i - 1] + (m[i] - m[i - 1]) * (-f[i - 1]) / (f[i] - f[i - 1]))
    return None


def _sizing_assemble(cases: list[Case], report: CampaignReport, opts: StudyOptions
                     ) -> tuple[Rows, dict[str, Any], Any]:
    from . import figures

    conv = _result(report, cases[0])
    conv_kg = conv["fuel_kg"] if conv else None
    rows = []
    for c in cases[1:]:
        res = _result(report, c)
        if res is None:
            continue
        rows.append({"architecture": c.spec["label"]["architecture"],
                     "battery_mass_kg": c.spec["label"]["battery_mass_kg"],
                     "initial_mass_kg": res["initial_mass_kg"], "fuel_kg": res["fuel_kg"],
                     "final_soc": res["final_soc"], "solver_status": res["solver_status"],
                     "saving_vs_conventional_kg": None if conv_kg is None
                     else conv_kg - res["fuel_kg"]})
    per: dict[str, Any] = {}
    breaks: dict[str, float | None] = {}
    for arch in ("parallel", "series"):
        part = [r for r in rows if r["architecture"] == arch]
        if not part:
            continue
        fuel = [r["fuel_kg"] for r in part]
        best = int(np.argmin(fuel))
        be = None if conv_kg is None else break_even_mass(
            [r["battery_mass_kg"] for r in part], fuel, conv_kg)
        breaks[arch] = be
        per[arch] = {"min_fuel_kg": fuel[best],
                     "min_fuel_battery_mass_kg": part[best]["battery_mass_kg"],
                     "break_even_battery_mass_kg": be,
                     "pays_somewhere_in_range": conv_kg is not None and any(
                         f < conv_kg for f in fuel),
                     "pays_over_whole_range": conv_kg is not None and all(
                         f < conv_kg for f in fuel)}
    summary = {"conventional_fuel_kg": conv_kg, "architectures": per,
               "battery_mass_range_kg": list(SIZING_RANGE_KG),
               "failures": _failures(cases, report)}
    fig = figures.battery_sizing(rows, conv_kg, breaks,
                                 "Battery sizing: take-off mass grows with the battery")
    return rows, summary, fig


# --------------------------------------------------------------- disturbed flights

DISTURBANCE = 0.10
"""Largest fractional error of the plant's drag and fuel map, drawn uniformly per flight."""
MASS_NOISE_KG = 5.0
ENERGY_NOISE_MJ = 2.0
"""Sensor noise (standard deviations) on the measured mass and battery energy per system."""
ENERGY_RESERVE_MJ = 3.0 * ENERGY_NOISE_MJ
"""The MPC plans against E_low + this: the energy the plant holds stays above E_low unless the
measurement is off by more than three standard deviations at the step that matters."""


def _disturbed_cases(opts: StudyOptions) -> list[Case]:
    n = opts.flights or (4 if opts.quick else 1000)
    rng = np.random.default_rng(opts.seed)
    base = {"physics": "point_mass"} if not opts.quick else \
        {"physics": "point_mass", "integration_step_s": 5.0}
    delta = QUICK_DELTA_S if opts.quick else None
    out = [make_case(_spec(opts, "admm", {"flight": -1}, delta=delta, mode="closed_loop",
                           plant=base), "undisturbed")]
    for i in range(n):
        drag, fuel = rng.uniform(-DISTURBANCE, DISTURBANCE, 2)
        plant = dict(base, drag_error=float(drag), fuel_map_error=float(fuel),
                     mass_noise_std_kg=MASS_NOISE_KG, energy_noise_std_mj=ENERGY_NOISE_MJ,
                     seed=int(opts.seed * 1_000_003 + i))
        out.append(make_case(_spec(opts, "admm", {"flight": i, "drag_error": float(drag),
                                                  "fuel_map_error": float(fuel)},
                                   delta=delta, mode="closed_loop", plant=plant,
                                   mpc={"energy_reserve_mj": ENERGY_RESERVE_MJ}),
                             f"flight-{i}"))
    return out


def _disturbed_assemble(cases: list[Case], report: CampaignReport, opts: StudyOptions
                        ) -> tuple[Rows, dict[str, Any], Any]:
    from . import figures

    ref = _result(report, cases[0])
    ref_fuel = ref["fuel_kg"] if ref else None
    rows: list[dict[str, Any]] = []
    for c in cases[1:]:
        res = _result(report, c)
        if res is None:
            continue
        penalty = 100.0 * (res["fuel_kg"] / ref_fuel - 1.0) if ref_fuel else None
        rows.append({**c.spec["label"], "fuel_kg": res["fuel_kg"], "fuel_penalty_pct": penalty,
                     "min_energy_margin_mj": res["min_energy_margin_mj"],
                     "min_energy_above_low_mj": res["min_energy_above_low_mj"],
                     "final_soc": res["final_soc"], "fallbacks": res["fallbacks"],
                     "violated": res["min_energy_margin_mj"] < -1e-9})
    margins = [r["min_energy_margin_mj"] for r in rows]
    penalties = [r["fuel_penalty_pct"] for r in rows if r["fuel_penalty_pct"] is not None]
    summary = {
        "flights": len(rows), "violations": sum(r["violated"] for r in rows),
        "worst_energy_margin_mj": min(margins) if margins else None,
        "worst_energy_above_low_mj": min(r["min_energy_above_low_mj"] for r in rows)
        if rows else None,
        "fuel_penalty_pct_mean": float(np.mean(penalties)) if penalties else None,
        "fuel_penalty_pct_max": float(np.max(penalties)) if penalties else None,
        "undisturbed_fuel_kg": ref_fuel, "disturbance": DISTURBANCE,
        "mass_noise_std_kg": MASS_NOISE_KG, "energy_noise_std_mj": ENERGY_NOISE_MJ,
        "energy_reserve_mj": ENERGY_RESERVE_MJ, "failures": _failures(cases, report)}
    fig = figures.disturbed_flights(rows, ENERGY_RESERVE_MJ, "Disturbed flights: point-mass "
                                    f"plant, +-{DISTURBANCE:.0%} drag and fuel map, noisy m, E")
    return rows, summary, fig


# --------------------------------------------------------------------- registry

STUDIES: dict[str, Study] = {s.name: s for s in (
    Study("beta0", "Fig. 7: fuel map offset beta0",
          _profile_cases("powertrain.fuel_beta0_kg_s", (0.0, 0.0327, 0.1, 0.2), "beta0"),
          _profile_assemble("beta0", "kg/s", "Electrical power for several beta0 (Fig. 7)")),
    Study("beta1", "Beside Fig. 7: fuel map slope beta1 (fuel per MJ of turbine work)",
          _profile_cases("powertrain.fuel_beta1_kg_mj", (0.04, 0.0821, 0.16), "beta1"),
          _profile_assemble("beta1", "kg/MJ", "Electrical power for several beta1")),
    Study("resistance", "Fig. 8: battery resistance R",
          _profile_cases("battery.resistance_ohm", (0.01, 0.035, 0.1, 0.2), "resistance_ohm"),
          _profile_assemble("resistance_ohm", "ohm",
                            "Electrical power for several R (Fig. 8)")),
    Study("saturation-windmilling", "Fig. 11: gas turbine at 3 MW and windmilling",
          _sw_cases, _sw_assemble),
    Study("tolerance", "Fig. 12: relative tolerance", _tolerance_cases, _tolerance_assemble),
    Study("penalty-interval", "Fig. 13: penalty update interval F_sigma", _penalty_cases,
          _penalty_assemble),
    Study("horizon", "Fig. 14: problem dimension N", _horizon_cases, _horizon_assemble),
    Study("battery-mass", "Fig. 15: battery mass, ADMM and the oracle",
          _robust_cases("battery.mass_kg", (500.0, 1000.0, 2000.0, 3000.0), (1000.0, 3000.0),
                        "battery_mass_kg"),
          _robust_assemble("battery_mass_kg", "{:g} kg", "Battery masses (Fig. 15)")),
    Study("altitude", "Fig. 16: maximum altitude, ADMM and the oracle",
          _robust_cases("flight_plan.max_altitude_m", (8000.0, 10000.0, 12750.0),
                        (8000.0, 12750.0), "max_altitude_m"),
          _robust_assemble("max_altitude_m", "{:g} m", "Maximum altitude (Fig. 16)")),
    Study("airspeed", "Fig. 17: maximum airspeed, ADMM and the oracle",
          _robust_cases("flight_plan.max_airspeed_m_s", (170.0, 190.0, 210.0), (170.0, 210.0),
                        "max_airspeed_m_s"),
          _robust_assemble("max_airspeed_m_s", "{:g} m/s", "Maximum airspeed (Fig. 17)")),
    Study("monte-carlo", "Section VI-C: NLP against ADMM over random battery sizes",
          _mc_cases, _mc_assemble),
    Study("battery-sizing", "Beyond the paper: fuel and final SOC against battery mass",
          _sizing_cases, _sizing_assemble),
    Study("disturbed-flights", "Reliability: MPC flights on a mismatched, noisy point-mass "
          "plant", _disturbed_cases, _disturbed_assemble),
)}


def write_csv(path: Path, rows: Rows) -> None:
    names: list[str] = []
    for row in rows:
        names.extend(k for k in row if k not in names)
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=names)
        writer.writeheader()
        writer.writerows(rows)


def run_study(name: str, out_dir: str | Path, options: StudyOptions | None = None,
              settings: CampaignSettings | None = None) -> StudyOutput:
    """Run a study's campaign under ``out_dir`` and write NAME.csv, NAME.json and NAME.png."""
    from . import figures

    options = options or StudyOptions()
    study = STUDIES.get(name)
    if study is None:
        raise KeyError(f"study={name!r}: must be one of {list(STUDIES)}")
    out = Path(out_dir)
    cases = study.cases(options)
    report = run_campaign(cases, out, settings, desc=name)
    rows, summary, fig = study.assemble(cases, report, options)
    summary = {"study": name, "title": study.title, "options": vars(options).copy(),
               "cases": len(cases), "ran": report.ran, "skipped": report.skipped,
               "failed": report.failed, "wall_time_s": report.wall_time_s, **summary}
    paths = {"table": out / f"{name}.csv", "summary": out / f"{name}.json",
             "figure": out / f"{name}.png"}
    write_csv(paths["table"], rows)
    write_json(paths["summary"], summary)
    figures.save(fig, paths["figure"])
    return StudyOutput(name, rows, summary, fig, report, paths)
