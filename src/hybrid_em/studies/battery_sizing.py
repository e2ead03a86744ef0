"""Beyond the paper: fuel and final state of charge against the battery's mass per system, the
take-off mass growing with it, both architectures, against the conventional aircraft without
batteries (gas turbine only); where the hybrid stops paying (the break-even mass).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .campaign import CampaignReport, Case, make_case
from .study import Rows, Study, StudyOptions, case_failures, case_result, case_spec, loop_mode

SIZING_RANGE_KG = (100.0, 5000.0)


def sizing_masses(opts: StudyOptions) -> np.ndarray:
    """The battery masses of the cases: 100 evenly spaced over the range (quick: 5)."""
    return np.linspace(*SIZING_RANGE_KG, 5 if opts.quick else 100)


def _sizing_cases(opts: StudyOptions) -> list[Case]:
    from .cases import scenario_of

    base = scenario_of({"params": opts.params})
    without = base.aircraft.initial_mass_kg - base.aircraft.n_systems * base.battery.mass_kg
    out = [make_case({"params": opts.params, "architecture": "parallel",
                      "strategy": "conventional", "mode": loop_mode(opts),
                      "set": {"aircraft.initial_mass_kg": without},
                      "label": {"architecture": "conventional", "battery_mass_kg": 0.0}},
                     "conventional")]
    for arch in ("parallel", "series"):
        for mass in sizing_masses(opts):
            m = round(float(mass), 6)
            spec = case_spec(opts, "admm", {"architecture": arch, "battery_mass_kg": m},
                             architecture=arch, set={"battery.mass_kg": m},
                             battery_moves_aircraft=True, mode=loop_mode(opts))
            out.append(make_case(spec, f"{arch}_mb={m:g}"))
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

    conv = case_result(report, cases[0])
    conv_kg = conv["fuel_kg"] if conv else None
    rows = []
    for c in cases[1:]:
        res = case_result(report, c)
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
               "failures": case_failures(cases, report)}
    fig = figures.battery_sizing(rows, conv_kg, breaks,
                                 "Battery sizing: take-off mass grows with the battery")
    return rows, summary, fig



STUDIES: tuple[Study, ...] = (
    Study("battery-sizing", "Beyond the paper: fuel and final SOC against battery mass",
          _sizing_cases, _sizing_assemble),
)
