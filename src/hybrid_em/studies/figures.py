"""The studies' figures, drawn from their tables (matplotlib's Agg canvas: no display needed).

Every function takes the rows a study writes to its CSV and returns the Figure; the lines are
the rows' numbers, in row order, so a test can read them back from the figure object.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

Rows = Sequence[dict[str, Any]]
SOLVER_STYLE = {"admm": "-", "oracle": "--", "nlp": ":"}


def new_figure(rows: int = 1, cols: int = 1, width: float = 7.0,
               height: float = 3.6) -> tuple[Figure, list[Axes]]:
    fig = Figure(figsize=(width, height * rows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False).ravel().tolist()
    return fig, axes


def save(fig: Figure, path: str | Path) -> None:
    fig.savefig(path, dpi=110)


def groups(rows: Rows, *keys: str) -> dict[tuple[Any, ...], list[dict[str, Any]]]:
    """Rows grouped by the values of ``keys``, groups and rows in first-seen order."""
    out: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for row in rows:
        out.setdefault(tuple(row.get(k) for k in keys), []).append(row)
    return out


def _floats(rows: Rows, key: str) -> list[float]:
    return [float("nan") if r.get(key) is None else float(r[key]) for r in rows]


def profiles(rows: Rows, group: str, y: str, ylabel: str, title: str,
             legend: str = "{}") -> Figure:
    """One line of ``y`` against time per value of ``group`` (Figs. 7, 8)."""
    fig, (ax,) = new_figure()
    for (value,), part in groups(rows, group).items():
        ax.plot(_floats(part, "time_s"), _floats(part, y), label=legend.format(value))
    ax.set(xlabel="time (s)", ylabel=ylabel, title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def saturation_windmilling(rows: Rows, title: str) -> Figure:
    """Per case: gas turbine and motor power (top), state of charge (bottom) (Fig. 11)."""
    fig, (top, bottom) = new_figure(2, 1)
    for (case,), part in groups(rows, "case").items():
        t = _floats(part, "time_s")
        line, = top.plot(t, _floats(part, "gas_turbine_power_mw"), label=f"P_gt, {case}")
        top.plot(t, _floats(part, "motor_power_mw"), ls="--", color=line.get_color(),
                 label=f"P_em, {case}")
        bottom.plot(t, _floats(part, "soc"), color=line.get_color(), label=case)
    top.set(ylabel="power per system (MW)", title=title)
    bottom.set(xlabel="time (s)", ylabel="state of charge")
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    return fig


def convergence(rows: Rows, x: str, xlabel: str, title: str, reference: Rows = ()) -> Figure:
    """Accuracy, iterations and time against ``x``, one line per solver (Figs. 12-14).

    ``reference`` rows (one per solver) are drawn as flat lines across the x range: a solver
    that does not depend on ``x`` (the oracle against F_sigma).
    """
    fig, axes = new_figure(3, 1, height=2.6)
    panels = (("rel_error", "|fuel - optimum| / optimum"), ("iterations", "iterations"),
              ("solve_time_s", "solve time (s)"))
    xs_all = [v for v in _floats(rows, x) if v == v]
    for ax, (key, label) in zip(axes, panels, strict=True):
        for (solver,), part in groups(rows, "solver").items():
            ax.plot(_floats(part, x), _floats(part, key), marker="o",
                    ls=SOLVER_STYLE.get(solver, "-"), label=solver)
        for ref in reference:
            if xs_all:
                ax.plot([min(xs_all), max(xs_all)], [float(ref[key] or 0.0)] * 2, ls="--",
                        label=f"{ref['solver']} (independent of {x})")
        ax.set(xscale="log", yscale="log", ylabel=label)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    axes[0].set_title(title)
    axes[-1].set_xlabel(xlabel)
    return fig


def admm_vs_oracle(rows: Rows, group: str, legend: str, title: str) -> Figure:
    """Battery power against time per value of ``group``: ADMM solid, oracle dashed
    (Figs. 15-17)."""
    fig, (ax,) = new_figure(height=4.0)
    colours: dict[Any, Any] = {}
    for (value, solver), part in groups(rows, group, "solver").items():
        kw: dict[str, Any] = {"ls": SOLVER_STYLE.get(solver, "-"),
                              "label": f"{solver}, {legend.format(value)}"}
        if value in colours:
            kw["color"] = colours[value]
        line, = ax.plot(_floats(part, "time_s"), _floats(part, "battery_power_mw"), **kw)
        colours.setdefault(value, line.get_color())
    ax.set(xlabel="time (s)", ylabel="battery power P_b per system (MW)", title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    return fig


def monte_carlo(rows: Rows, title: str) -> Figure:
    """Per instance: mean |P_b(NLP) - P_b(ADMM)| (top) and fuel difference (bottom)."""
    fig, (top, bottom) = new_figure(2, 1, height=2.8)
    mass = _floats(rows, "battery_mass_kg")
    top.plot(mass, _floats(rows, "mae_mw"), ls="none", marker="o", label="instances")
    top.set(ylabel="mean |ΔP_b| (MW)", title=title, yscale="log")
    bottom.plot(mass, _floats(rows, "fuel_difference_kg"), ls="none", marker="o",
                label="NLP - ADMM")
    bottom.set(xlabel="battery mass per system (kg)", ylabel="fuel difference (kg)")
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return fig


def battery_sizing(rows: Rows, conventional_kg: float | None, break_even: dict[str, Any],
                   title: str) -> Figure:
    """Fuel (top) and final state of charge (bottom) against battery mass, per architecture."""
    fig, (top, bottom) = new_figure(2, 1, height=3.0)
    masses = _floats(rows, "battery_mass_kg")
    colours = {}
    for (arch,), part in groups(rows, "architecture").items():
        m = _floats(part, "battery_mass_kg")
        line, = top.plot(m, _floats(part, "fuel_kg"), label=arch)
        bottom.plot(m, _floats(part, "final_soc"), label=arch, color=line.get_color())
        colours[arch] = line.get_color()
    if conventional_kg is not None and masses:
        top.plot([min(masses), max(masses)], [conventional_kg] * 2, ls="--", color="k",
                 label="conventional (no battery)")
    for arch, mass_be in break_even.items():
        if mass_be is not None:
            top.axvline(mass_be, ls=":", color=colours.get(arch, "k"),
                        label=f"break-even {arch}: {mass_be:.0f} kg")
    top.set(ylabel="fuel burnt (kg)", title=title)
    bottom.set(xlabel="battery mass per system (kg; take-off mass follows)",
               ylabel="final state of charge", ylim=(0.0, 1.0))
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return fig


def grid_figure(rows: Rows, x: str, title: str) -> Figure:
    """A user grid: fuel against its first parameter, one line per combination of the rest."""
    fig, (ax,) = new_figure()
    others = [k for k in ("architecture", "strategy", "delta", "mode") if
              len({r.get(k) for r in rows}) > 1]
    extra = [k for k in (rows[0] if rows else {}) if k not in (
        "key", "architecture", "strategy", "delta", "mode", x) and k not in _OUTCOME_KEYS]
    by = [*others, *extra]
    for combo, part in groups(rows, *by).items():
        label = ", ".join(f"{k}={v}" for k, v in zip(by, combo, strict=True)) or "fuel"
        ax.plot(_floats(part, x), _floats(part, "fuel_kg"), marker="o", label=label)
    ax.set(xlabel=x, ylabel="fuel burnt (kg)", title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return fig


_OUTCOME_KEYS = ("status", "outcome", "solver_status", "fuel_kg", "final_energy_mj",
                 "final_soc", "iterations", "solve_time_s", "initial_mass_kg",
                 "battery_mass_kg", "error")


def disturbed_flights(rows: Rows, title: str) -> Figure:
    """Regret against the clairvoyant flight against the drag error (one point per flight, the
    fuel-map error as colour), and each flight's smallest true energy margin in flight order."""
    fig, (ax1, ax2) = new_figure(1, 2, width=10.0)
    points = ax1.scatter(_floats(rows, "drag_error"), _floats(rows, "regret_pct"),
                         c=_floats(rows, "fuel_map_error"), cmap="coolwarm", s=12)
    fig.colorbar(points, ax=ax1, label="fuel-map error (1)")
    ax1.set_xlabel("drag error (1)")
    ax1.set_ylabel("fuel vs clairvoyant flight (%)")
    ax2.plot([r["flight"] for r in rows], _floats(rows, "min_energy_above_low_mj"), ".",
             label="lowest true energy above E_low")
    ax2.axhline(0.0, color="k", lw=0.8)
    ax2.set_xlabel("flight")
    ax2.set_ylabel("MJ per system")
    ax2.legend(fontsize=8)
    fig.suptitle(title)
    return fig
