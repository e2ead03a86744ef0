"""Table II of the paper: closed-loop fuel of CDCS, constant mass and variable mass (ADMM), in
both architectures, plus the conventional gas-turbine-only aircraft."""

from __future__ import annotations

from typing import Any

from ..mpc import MpcSettings
from ..params import Scenario, load_scenario
from .closed_loop import ClosedLoopResult, fly

PAPER_TABLE2_KG: dict[str, Any] = {
    "parallel": {"cdcs": 2152.0, "constant_mass": 2123.0, "variable_mass": 2115.0},
    "series": {"cdcs": 2231.0, "constant_mass": 2192.0, "variable_mass": 2188.0},
    "conventional": 2403.0,
}
CASES = (("cdcs", "cdcs"), ("constant_mass", "constant_mass"), ("variable_mass", "admm"))


def reproduce_table2(params: str | Scenario = "paper",
                     settings: MpcSettings | None = None) -> dict[str, Any]:
    """Fly the six closed-loop cases and the conventional aircraft; fuel in kg (whole aircraft).

    Besides the figures the JSON asks for, each case carries its savings against CDCS and its
    flight summary (constraint margins, solver iterations and times).
    """
    base = load_scenario(params) if isinstance(params, str) else params
    out: dict[str, Any] = {"params": base.name, "sample_interval_s": base.sample_interval_s}
    details: dict[str, Any] = {}
    for arch in ("parallel", "series"):
        sc = base.replace(architecture=arch)
        fuels: dict[str, float] = {}
        for label, strategy in CASES:
            res: ClosedLoopResult = fly(sc, strategy, settings)
            fuels[label] = res.fuel_kg
            details[f"{arch}/{label}"] = res.summary()
        out[arch] = fuels
        out[f"{arch}_savings_percent"] = {
            k: 100.0 * (fuels["cdcs"] - v) / fuels["cdcs"] for k, v in fuels.items()
            if k != "cdcs"}
    conv = fly(base.replace(architecture="parallel"), "conventional")
    out["conventional"] = conv.fuel_kg
    details["conventional"] = conv.summary()
    out["orderings_hold"] = orderings_hold(out)
    out["details"] = details
    return out


def orderings_hold(table: dict[str, Any]) -> dict[str, bool]:
    """variable < constant < CDCS < conventional in each architecture; series above parallel."""
    checks = {}
    for arch in ("parallel", "series"):
        f = table[arch]
        checks[arch] = bool(f["variable_mass"] < f["constant_mass"] < f["cdcs"]
                            < table["conventional"])
    checks["series_above_parallel"] = all(
        table["series"][k] > table["parallel"][k] for k in table["parallel"])
    return checks


def format_table2(table: dict[str, Any]) -> str:
    """Ours beside the paper's, with the savings against CDCS."""
    paper = PAPER_TABLE2_KG
    lines = [f"Table II reproduction, parameter set '{table['params']}', delta = "
             f"{table['sample_interval_s']:g} s (fuel in kg, whole aircraft)",
             f"{'method':<22}{'parallel':>10}{'saving':>8}{'paper':>8}{'saving':>8}"
             f"{'series':>10}{'saving':>8}{'paper':>8}{'saving':>8}"]
    names = {"cdcs": "CDCS", "constant_mass": "constant mass", "variable_mass": "variable mass"}
    for key, label in names.items():
        row = f"{label:<22}"
        for arch in ("parallel", "series"):
            ours = table[arch][key]
            ours_cdcs = table[arch]["cdcs"]
            theirs = paper[arch][key]
            theirs_cdcs = paper[arch]["cdcs"]
            save = "–" if key == "cdcs" else f"{100 * (ours_cdcs - ours) / ours_cdcs:.1f}%"
            psave = "–" if key == "cdcs" else f"{100 * (theirs_cdcs - theirs) / theirs_cdcs:.1f}%"
            row += f"{ours:>10.1f}{save:>8}{theirs:>8.0f}{psave:>8}"
        lines.append(row)
    lines.append(f"{'conventional (GT only)':<22}{table['conventional']:>10.1f}{'':>8}"
                 f"{paper['conventional']:>8.0f}")
    checks = table.get("orderings_hold") or orderings_hold(table)
    lines.append("orderings: " + ", ".join(f"{k}: {'yes' if v else 'NO'}"
                                           for k, v in checks.items()))
    return "\n".join(lines)
