"""Section VI-C's robustness studies: ADMM's battery power beside the oracle's for several
battery masses (Fig. 15), maximum altitudes (Fig. 16) and maximum airspeeds (Fig. 17).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .campaign import CampaignReport, Case, make_case
from .study import (
    PAPER_CONVERGENCE,
    Rows,
    Study,
    StudyOptions,
    case_failures,
    case_result,
    case_spec,
    fine_delta,
    series_rows,
)


def _robust_cases(key: str, values: Sequence[float], quick: Sequence[float], name: str
                  ) -> Callable[[StudyOptions], list[Case]]:
    def cases(opts: StudyOptions) -> list[Case]:
        out = []
        for v in (quick if opts.quick else values):
            delta = fine_delta(opts)
            out.append(make_case(case_spec(opts, "admm", {"solver": "admm", name: v},
                                           set={key: v}, delta=delta, admm=PAPER_CONVERGENCE),
                                 f"admm_{name}={v:g}"))
            out.append(make_case(case_spec(opts, "oracle", {"solver": "oracle", name: v},
                                           set={key: v}, delta=delta), f"oracle_{name}={v:g}"))
        return out
    return cases


def _robust_assemble(name: str, legend: str, title: str
                     ) -> Callable[[list[Case], CampaignReport, StudyOptions],
                                   tuple[Rows, dict[str, Any], Any]]:
    def assemble(cases: list[Case], report: CampaignReport, opts: StudyOptions
                 ) -> tuple[Rows, dict[str, Any], Any]:
        from . import figures

        rows = series_rows(cases, report, lambda c: dict(c.spec["label"]))
        per = []
        for a, o in zip(cases[::2], cases[1::2], strict=True):
            ra, ro = case_result(report, a), case_result(report, o)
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
        return rows, {"delta_s": fine_delta(opts), "cases": per,
                      "failures": case_failures(cases, report)}, fig
    return assemble



STUDIES: tuple[Study, ...] = (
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
)
