"""The report of one or several flights: the paper's figures from each run's own data.

:func:`make_report` loads each run (:func:`hybrid_em.studies.run_data.load_run`), and
:func:`build_report` draws its figures (:mod:`hybrid_em.studies.report_figures`: Figs. 6 and 9,
the solver per step, the margins; Fig. 10's comparison when there are several runs) and writes
them as PNGs with a Markdown page (``report.md``, relative links) and a one-file HTML page
(``report.html``, the PNGs inlined as base64) into the output directory, beside a fuel table of
the runs. Nothing opens a window or a browser.
"""

from __future__ import annotations

import base64
import html
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from . import figures as fig_io
from . import report_figures as rf
from .run_data import ReportError, RunData, load_run

FIGURE_NAMES = ("power_split", "energy_fuel", "solver", "margins")


@dataclass
class Report:
    """What :func:`build_report` made: the figures (by file name), the table and the files."""

    runs: list[RunData]
    figures: dict[str, Any]
    """File name -> matplotlib Figure."""
    table: list[dict[str, Any]]
    out_dir: Path
    markdown: Path
    html: Path


TABLE_COLUMNS = (
    ("run", "run"), ("source", "source"), ("architecture", "architecture"),
    ("strategy", "strategy"), ("steps", "steps"), ("fuel_burnt_kg", "fuel burnt (kg)"),
    ("fuel_vs_first_rel", "vs first"), ("final_energy_mj", "final E (MJ/system)"),
    ("final_soc", "final SOC"), ("min_energy_margin_mj", "min E margin (MJ)"),
    ("min_power_margin_mw", "min P_b margin (MW)"), ("solves", "solves"),
    ("iterations", "iterations"), ("fallbacks", "fallbacks"),
)


def fuel_table(runs: Sequence[RunData]) -> list[dict[str, Any]]:
    """One row per run: fuel, final energy, margins and solver effort (from each run's
    summary)."""
    rows = []
    first = runs[0].summary["fuel_burnt_kg"] if runs else math.nan
    for run in runs:
        s = run.summary
        rows.append({
            "run": run.label, "source": run.kind, "architecture": run.architecture,
            "strategy": run.strategy, "steps": int(s["steps_flown"]),
            "fuel_burnt_kg": float(s["fuel_burnt_kg"]),
            # An incomplete run's first row may have burnt nothing (no state recorded).
            "fuel_vs_first_rel": float(s["fuel_burnt_kg"]) / first - 1.0 if first else math.nan,
            "final_energy_mj": float(s["final_battery_energy_mj"]),
            "final_soc": float(s["final_battery_energy_mj"]) / run.scenario.battery.capacity_mj,
            "min_energy_margin_mj": (math.nan if s["min_energy_margin_mj"] is None
                                     else float(s["min_energy_margin_mj"])),
            "min_power_margin_mw": (math.nan if s["min_battery_power_margin_mw"] is None
                                    else float(s["min_battery_power_margin_mw"])),
            "solves": int(s["solves"]), "iterations": int(s["solver_iterations_total"]),
            "fallbacks": int(s["fallbacks"]),
        })
    return rows


def _cell(key: str, value: Any) -> str:
    if isinstance(value, float):
        if not math.isfinite(value):
            return "n/a"
        if key == "fuel_vs_first_rel":
            return f"{100 * value:+.3f} %"
        if key.startswith("min_") and abs(value) < 1e-9:
            return "0 (active)"
        return f"{value:.3f}"
    return str(value)


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "run"


def _unique_labels(runs: Sequence[RunData]) -> None:
    seen: dict[str, int] = {}
    for run in runs:
        n = seen.get(run.label, 0)
        seen[run.label] = n + 1
        if n:
            run.label = f"{run.label}-{n + 1}"


def figure_kinds(run: RunData) -> tuple[str, ...]:
    """The figures of a run: FIGURE_NAMES, and ``estimation`` when it recorded estimates."""
    return FIGURE_NAMES + (("estimation",) if run.estimates is not None else ())


def figure_names(runs: Sequence[RunData]) -> dict[str, dict[str, str]]:
    """Per run label, figure kind -> PNG file name (prefixed by the run when several)."""
    if len(runs) == 1:
        return {runs[0].label: {kind: f"{kind}.png" for kind in figure_kinds(runs[0])}}
    return {r.label: {kind: f"{_slug(r.label)}_{kind}.png" for kind in figure_kinds(r)}
            for r in runs}


def build_report(runs: Sequence[RunData], out_dir: str | Path) -> Report:
    """Draw every figure, write the PNGs, report.md and report.html into ``out_dir``."""
    if not runs:
        raise ReportError("no run to report")
    runs = list(runs)
    _unique_labels(runs)
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReportError(f"--out {out}: {exc.strerror}") from None
    figs: dict[str, Any] = {}
    names = figure_names(runs)
    for run in runs:
        n = names[run.label]
        figs[n["power_split"]] = rf.power_split(run)
        figs[n["energy_fuel"]] = rf.energy_fuel(run)
        figs[n["solver"]] = rf.solver_steps(run)
        figs[n["margins"]] = rf.margins(run)
        if "estimation" in n:
            figs[n["estimation"]] = rf.estimation(run)
    if len(runs) > 1:
        figs["comparison.png"] = rf.comparison(runs)
    for name, fig in figs.items():
        fig_io.save(fig, out / name)
    table = fuel_table(runs)
    md, page = out / "report.md", out / "report.html"
    md.write_text(markdown_page(runs, table, names), encoding="utf-8")
    page.write_text(html_page(runs, table, names, out), encoding="utf-8")
    return Report(runs, figs, table, out, md, page)


_CAPTIONS = {
    "power_split": "Power split per system (Fig. 6): applied (solid, from the states) and "
                   "commanded (dashed, the setpoints); below, the flown profile (altitude, "
                   "airspeed); revisions of the flight plan marked (dash-dot)",
    "energy_fuel": "Battery energy / SOC and fuel burnt (Fig. 9)",
    "solver": "Solver per step: iterations, solve time, status and plan source",
    "margins": "Margins to the bounds: energy to [E_low, E_up], battery power to its step's "
               "bounds",
    "estimation": "State estimate: battery energy estimated (band: one sigma) against the "
                  "true and the measured energy; the drag and fuel-map factors estimated",
}
_COMPARISON = "Strategy comparison (Fig. 10): battery output power, SOC and fuel burnt per run"


def _sections(runs: Sequence[RunData], names: dict[str, dict[str, str]]
              ) -> list[tuple[str, list[str], list[tuple[str, str]]]]:
    """(heading, notes, [(caption, png)]) per part of the page, in order."""
    parts: list[tuple[str, list[str], list[tuple[str, str]]]] = []
    if len(runs) > 1:
        parts.append(("Comparison", [], [(_COMPARISON, "comparison.png")]))
    for run in runs:
        notes = [f"source: {run.kind} {run.path}", *run.notes]
        captions = dict(_CAPTIONS)
        if run.setpoints is None:
            captions["power_split"] = ("Power split per system (Fig. 6): applied (an offline "
                                       "flight records no setpoints); below, the plan's "
                                       "profile (altitude, airspeed)")
        parts.append((run.label, notes,
                      [(captions[k], names[run.label][k]) for k in figure_kinds(run)]))
    return parts


def _columns(table: list[dict[str, Any]]) -> list[tuple[str, str]]:
    """The table's columns: the difference to the first run only when there are several."""
    return [c for c in TABLE_COLUMNS if c[0] != "fuel_vs_first_rel" or len(table) > 1]


def markdown_page(runs: Sequence[RunData], table: list[dict[str, Any]],
                  names: dict[str, dict[str, str]]) -> str:
    cols = _columns(table)
    lines = ["# Flight report", "", "## Fuel", "",
             "| " + " | ".join(h for _, h in cols) + " |",
             "|" + "|".join("---" for _ in cols) + "|"]
    lines += ["| " + " | ".join(_cell(k, row[k]) for k, _ in cols) + " |" for row in table]
    for heading, notes, figs in _sections(runs, names):
        lines += ["", f"## {heading}", ""]
        lines += [f"- {n}" for n in notes]
        for caption, png in figs:
            lines += ["", f"![{caption}]({png})", "", f"*{caption}.*"]
    return "\n".join(lines) + "\n"


def html_page(runs: Sequence[RunData], table: list[dict[str, Any]],
              names: dict[str, dict[str, str]], out: Path) -> str:
    """One file: the table and the PNGs of ``out`` inlined as base64 data URIs."""
    e = html.escape
    cols = _columns(table)
    head = "".join(f"<th>{e(h)}</th>" for _, h in cols)
    body = "".join("<tr>" + "".join(f"<td>{e(_cell(k, row[k]))}</td>" for k, _ in cols)
                   + "</tr>" for row in table)
    parts = ["<!DOCTYPE html>", "<html><head><meta charset='utf-8'><title>Flight report</title>",
             ("<style>body{font-family:sans-serif;max-width:60em;margin:auto}"
              "table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:2px 6px;"
              "text-align:right}img{max-width:100%}</style></head><body>"),
             "<h1>Flight report</h1><h2>Fuel</h2>",
             f"<table><tr>{head}</tr>{body}</table>"]
    for heading, notes, figs in _sections(runs, names):
        parts.append(f"<h2>{e(heading)}</h2>")
        if notes:
            parts.append("<ul>" + "".join(f"<li>{e(n)}</li>" for n in notes) + "</ul>")
        for caption, png in figs:
            data = base64.b64encode((out / png).read_bytes()).decode("ascii")
            parts.append(f"<figure><img alt='{e(caption)}' src='data:image/png;base64,{data}'>"
                         f"<figcaption>{e(caption)}</figcaption></figure>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def make_report(paths: Sequence[str | Path], out: str | Path | None = None, *,
                params: str | None = None, architecture: str | None = None) -> Report:
    """Load every run and build the report (default ``out``: the first run's report/)."""
    runs = [load_run(p, params=params, architecture=architecture) for p in paths]
    if not runs:
        raise ReportError("no run given")
    return build_report(runs, runs[0].default_out if out is None else out)


def format_report(report: Report) -> str:
    """What ``hybrid-em report`` prints: one line per run, the files written."""
    plural = "s" if len(report.runs) > 1 else ""
    lines = [f"report of {len(report.runs)} run{plural} -> {report.out_dir}"]
    for i, (run, row) in enumerate(zip(report.runs, report.table, strict=True)):
        versus = "" if len(report.runs) == 1 else " (reference)" if i == 0 else \
            f" ({100 * row['fuel_vs_first_rel']:+.3f} % vs first)"
        lines.append(
            f"  {run.label}: {run.kind}, {run.architecture}, {run.strategy}, {row['steps']} "
            f"steps; fuel {row['fuel_burnt_kg']:.3f} kg{versus}"
            + f", final SOC {row['final_soc']:.3f}, min margins E "
            f"{_cell('min_energy_margin_mj', row['min_energy_margin_mj'])} MJ, P_b "
            f"{_cell('min_power_margin_mw', row['min_power_margin_mw'])} MW; {row['solves']} "
            f"solves, {row['fallbacks']} fallbacks")
        lines += [f"    {note}" for note in run.notes]
    if len(report.runs) == 1:
        lines.append("  figures " + ", ".join(report.figures))
    else:
        lines.append(f"  figures {len(report.figures)} PNGs: comparison.png and per run "
                     "RUN_{" + ",".join(FIGURE_NAMES) + "}.png")
    size = report.html.stat().st_size / 1024
    lines.append(f"  pages   {report.markdown}, {report.html} ({size:.0f} KiB, figures inlined)")
    return "\n".join(lines)
