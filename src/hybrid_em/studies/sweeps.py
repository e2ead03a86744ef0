"""Beyond the paper (reliability): closed-loop MPC flights on the point-mass plant, each with its
own drag and fuel-map errors and noisy measurements of mass and battery energy, planned against
E_low plus an energy reserve; whether the plant's true energy stays within its bounds, and what
the errors cost in fuel against the undisturbed flight.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .campaign import CampaignReport, Case, make_case
from .study import QUICK_DELTA_S, Rows, Study, StudyOptions
from .study import case_failures as _failures
from .study import case_result as _result
from .study import case_spec as _spec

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



STUDIES: tuple[Study, ...] = (
    Study("disturbed-flights", "Reliability: MPC flights on a mismatched, noisy point-mass "
          "plant", _disturbed_cases, _disturbed_assemble),
)
