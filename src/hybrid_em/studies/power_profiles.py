"""Section VI-B's power profiles: the electrical power over the flight against beta0, beta1
(Fig. 7 and beside it), the battery resistance R (Fig. 8), and the gas turbine at 3 MW with and
without windmilling (Fig. 11).

The solves are whole-flight open-loop ones; ``closed_loop`` flies the shrinking-horizon MPC on
the prediction-model plant instead, which applies the same plan up to the solver's tolerance.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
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
    loop_mode,
    series_rows,
)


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
        return [make_case(case_spec(opts, "admm", {name: v}, set={key: v}, delta=delta,
                                    mode=loop_mode(opts)), f"{name}={v:g}") for v in vals]
    return cases


def _profile_assemble(name: str, unit: str, title: str
                      ) -> Callable[[list[Case], CampaignReport, StudyOptions],
                                    tuple[Rows, dict[str, Any], Any]]:
    def assemble(cases: list[Case], report: CampaignReport, opts: StudyOptions
                 ) -> tuple[Rows, dict[str, Any], Any]:
        from . import figures

        rows = series_rows(cases, report, lambda c: {name: c.spec["label"][name]})
        per: list[dict[str, Any]] = []
        for c in cases:
            res = case_result(report, c)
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
        return rows, {"cases": per, "failures": case_failures(cases, report)}, fig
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
        spec = case_spec(opts, "admm", {"case": name}, set=changes, delta=delta,
                         mode=loop_mode(opts))
        out.append(make_case(spec, name))
    return out


def _sw_assemble(cases: list[Case], report: CampaignReport, opts: StudyOptions
                 ) -> tuple[Rows, dict[str, Any], Any]:
    from . import figures

    rows = series_rows(cases, report, lambda c: {"case": c.spec["label"]["case"]})
    per = []
    for c in cases:
        res = case_result(report, c)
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
                  "failures": case_failures(cases, report)}, fig




STUDIES: tuple[Study, ...] = (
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
)
