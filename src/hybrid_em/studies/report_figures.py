"""The figures of a flight report, drawn from :class:`hybrid_em.studies.run_data.RunData`.

Each function returns a Figure on matplotlib's Agg canvas (:func:`figures.new_figure`). What a
step holds (a power applied over it, its bounds) is drawn with ``stairs`` — values and step
edges exactly as in the run, no resampling —, what a state holds (energy, fuel burnt) as a line
through the states. Every artist drawn from data carries a ``gid`` naming what it is
(``applied:P_gt``, ``setpoint:P_gt``, ``energy``, ``iterations``, ``run:<label>:soc``, ...), so
a test reads the data back from the figure. The revisions of an amended flight plan are marked
on every time axis (:func:`mark_revisions`: a labelled vertical line, ``revision:<r>``), and the
power split is drawn above the flown profile (altitude and airspeed, ``profile:altitude``,
``profile:airspeed``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from .figures import new_figure
from .run_data import RunData

#: The power terms of eqs. (13) and (14) drawn per architecture (Fig. 6).
POWER_TERMS = {"parallel": ("P_drv", "P_em", "P_gt"), "series": ("P_el", "P_c", "P_gen")}

#: How each power term is drawn: label (mathtext) and colour.
TERMS = {
    "P_drv": (r"$P_\mathrm{drv}$", "tab:blue"), "P_em": (r"$P_\mathrm{em}$", "tab:green"),
    "P_gt": (r"$P_\mathrm{gt}$", "tab:red"), "P_el": (r"$P_\mathrm{el}$", "tab:blue"),
    "P_c": (r"$P_\mathrm{c}$", "tab:green"), "P_gen": (r"$P_\mathrm{gen}$", "tab:red"),
    "P_b": (r"$P_\mathrm{b}$", "tab:purple"),
}


def _title(run: RunData, what: str) -> str:
    return f"{what}: {run.label} ({run.architecture}, {run.strategy})"


def _finish(*axes: Any) -> None:
    for ax in axes:
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, ncol=2)


def mark_revisions(ax: Any, run: RunData, by_step: bool = False,
                   labelled: bool = True) -> list[tuple[int, float, str]]:
    """A vertical line at each revision of the flight plan after the first (where the states
    first carry it; at its step with ``by_step``), labelled with its amendment; returns the
    marks drawn (revision, x, label)."""
    marks = []
    for m in run.revisions:
        x = float(m.step) if by_step else m.time_s
        ax.axvline(x, color="tab:gray", lw=1.0, ls="-.", gid=f"revision:{m.revision}")
        if labelled:
            ax.annotate(m.label, (x, 1.0), xycoords=("data", "axes fraction"),
                        xytext=(2, -2), textcoords="offset points", rotation=90, va="top",
                        fontsize=6, color="tab:gray", gid=f"revision_label:{m.revision}")
        marks.append((m.revision, x, m.label))
    return marks


def _profile(ax: Any, run: RunData) -> None:
    """The flown profile: altitude (left axis) and airspeed (right axis) per state."""
    if run.altitude_m is None or run.airspeed_m_s is None:
        return
    ax.plot(run.time_s, run.altitude_m / 1e3, color="tab:brown", lw=1.4, label="altitude",
            gid="profile:altitude")
    ax.set(xlabel="time (s)", ylabel="altitude (km)")
    right = ax.twinx()
    right.plot(run.time_s, run.airspeed_m_s, color="tab:cyan", lw=1.2, label="airspeed",
               gid="profile:airspeed")
    right.set_ylabel("true airspeed (m/s)")
    handles = [*ax.get_legend_handles_labels()[0], *right.get_legend_handles_labels()[0]]
    ax.legend(handles, [str(h.get_label()) for h in handles], fontsize=7, loc="lower center")
    ax.grid(alpha=0.3)


def power_split(run: RunData) -> Figure:
    """The power terms of eq. (13) (parallel: P_drv, P_em, P_gt) or (14) (series: P_el, P_c,
    P_gen) per system over time (Fig. 6): applied solid, setpoints dashed; below them the
    flown profile (altitude and airspeed); the plan's revisions marked on both."""
    has_profile = run.altitude_m is not None and run.airspeed_m_s is not None
    fig, axes = new_figure(2 if has_profile else 1, 1, height=4.0 if not has_profile else 3.0)
    ax = axes[0]
    a = run.applied
    for key in POWER_TERMS[run.architecture]:
        label, colour = TERMS[key]
        ax.stairs(a.values[key], a.edges_s, color=colour, lw=1.6, baseline=None,
                  label=f"{label} applied", gid=f"applied:{key}")
        sp = run.setpoints
        if sp is not None and key in sp.values and np.isfinite(sp.values[key]).any():
            ax.stairs(sp.values[key], sp.edges_s, color=colour, lw=1.0, ls="--", baseline=None,
                      label=f"{label} setpoint", gid=f"setpoint:{key}")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set(xlabel="time (s)", ylabel="power per system (MW)",
           title=_title(run, "Power split"))
    mark_revisions(ax, run)
    _finish(ax)
    if has_profile:
        axes[1].sharex(ax)
        _profile(axes[1], run)
        mark_revisions(axes[1], run, labelled=False)
    return fig


def energy_fuel(run: RunData) -> Figure:
    """Battery energy with its bounds and SOC on the right axis (top), fuel burnt (bottom)
    (Fig. 9)."""
    fig, (top, bottom) = new_figure(2, 1, height=2.8)
    cap = run.scenario.battery.capacity_mj
    lo, up = run.scenario.battery.energy_bounds_mj
    top.plot(run.time_s, run.energy_mj, color="tab:green", marker=".", ms=3, label="E",
             gid="energy")
    top.axhline(lo, color="k", ls=":", lw=0.8, label=r"$\underline{E}$, $\overline{E}$")
    top.axhline(up, color="k", ls=":", lw=0.8)
    def to_soc(e: Any) -> Any:
        return e / cap

    def to_energy(s: Any) -> Any:
        return s * cap

    top.secondary_yaxis("right", functions=(to_soc, to_energy)).set_ylabel("state of charge")
    top.set(ylabel="battery energy per system (MJ)", title=_title(run, "Battery and fuel"))
    bottom.plot(run.time_s, run.fuel_burnt_kg, color="tab:red", marker=".", ms=3,
                label="fuel burnt", gid="fuel")
    bottom.set(xlabel="time (s)", ylabel="fuel burnt, aircraft (kg)")
    mark_revisions(top, run)
    mark_revisions(bottom, run, labelled=False)
    _finish(top, bottom)
    return fig


def estimation(run: RunData) -> Figure:
    """The energy manager's state estimate (a run with the estimator): the battery energy
    estimated, with its k = 1 band, against the true (where the bag has the plant's true
    state) and the measured energy (top); with the truth, the estimate's and the
    measurement's errors against it (middle); the drag and fuel-map factors estimated, with
    their bands (bottom)."""
    e = run.estimates
    if e is None:
        raise ValueError(f"run {run.label!r}: no state estimates recorded")
    has_truth = bool(np.isfinite(e.true_energy_mj).any())
    fig, axes = new_figure(3 if has_truth else 2, 1, height=2.6)
    top, bottom = axes[0], axes[-1]
    t = e.time_s
    top.plot(run.time_s, run.energy_mj, ls="none", marker=".", ms=3, color="tab:gray",
             label="measured", gid="energy:measured")
    top.fill_between(t, e.energy_mj - e.energy_std_mj, e.energy_mj + e.energy_std_mj,
                     color="tab:blue", alpha=0.2, lw=0, gid="energy:estimated:band")
    top.plot(t, e.energy_mj, color="tab:blue", lw=1.2, label=r"estimated ($\pm\sigma$)",
             gid="energy:estimated")
    if np.isfinite(e.true_energy_mj).any():
        top.plot(t, e.true_energy_mj, color="k", lw=1.0, ls="--", label="true",
                 gid="energy:true")
    top.set(ylabel="battery energy per system (MJ)", title=_title(run, "State estimate"))
    if has_truth:  # the errors against the truth, at the estimated steps
        err = axes[1]
        by_step = dict(zip(run.steps.tolist(), run.energy_mj.tolist(), strict=True))
        measured = np.array([by_step.get(int(k), np.nan) for k in e.step])
        err.fill_between(t, e.energy_mj - e.true_energy_mj - e.energy_std_mj,
                         e.energy_mj - e.true_energy_mj + e.energy_std_mj, color="tab:blue",
                         alpha=0.2, lw=0, gid="energy_error:estimated:band")
        err.plot(t, e.energy_mj - e.true_energy_mj, color="tab:blue", lw=1.2, marker=".",
                 ms=3, label=r"estimated $-$ true ($\pm\sigma$)", gid="energy_error:estimated")
        err.plot(t, measured - e.true_energy_mj, ls="none", marker=".", ms=3,
                 color="tab:gray", label=r"measured $-$ true", gid="energy_error:measured")
        err.axhline(0.0, color="k", lw=0.6)
        err.set(ylabel="energy error (MJ)")
    for values, std, true, colour, name, label in (
            (e.drag_factor, e.drag_factor_std, e.true_drag_factor, "tab:red", "drag",
             "drag factor"),
            (e.fuel_factor, e.fuel_factor_std, e.true_fuel_factor, "tab:green", "fuel_map",
             "fuel-map factor")):
        bottom.fill_between(t, values - std, values + std, color=colour, alpha=0.2, lw=0,
                            gid=f"factor:{name}:band")
        bottom.plot(t, values, color=colour, lw=1.2, label=label, gid=f"factor:{name}")
        if true is not None:
            bottom.axhline(true, color=colour, lw=0.9, ls="--", label=f"{label}, true",
                           gid=f"factor:{name}:true")
    bottom.axhline(1.0, color="k", lw=0.6, ls=":")
    bottom.set(xlabel="time (s)", ylabel="estimated factor (1)")
    _finish(*axes)
    return fig


def _categories(ax: Any, steps: np.ndarray, labels: list[str], gid: str,
                fallback: np.ndarray) -> None:
    """Per step, one marker at the row of its label (rows: the labels present)."""
    rows = sorted(set(labels))
    idx = np.array([rows.index(v) for v in labels], dtype=float)
    ax.plot(steps, idx, ls="none", marker="o", ms=3, color="tab:blue", gid=gid)
    if fallback.any():
        ax.plot(steps[fallback], idx[fallback], ls="none", marker="x", ms=7, color="tab:red",
                label=f"fallback ({int(fallback.sum())})", gid=f"{gid}:fallback")
    ax.set_yticks(range(len(rows)), rows)
    ax.set_ylim(-0.5, len(rows) - 0.5)


def solver_steps(run: RunData) -> Figure:
    """Per step: iterations, solve time, the solve's status and where the applied plan came
    from (SolverDiagnostics), fallbacks crossed in red."""
    fig, axes = new_figure(4, 1, height=1.7)
    s = run.solver
    iters, stat, src = axes[0], axes[2], axes[3]
    t_ax = axes[1]
    iters.plot(s.step, s.iterations, marker=".", ms=3, gid="iterations", label="iterations")
    iters.set(ylabel="iterations", title=_title(run, "Solver per step"))
    ms = 1e3 * s.solve_time_s
    t_ax.plot(s.step, ms, marker=".", ms=3, color="tab:orange", gid="solve_time",
              label="solve time")
    if (ms > 0).all() and ms.size:
        t_ax.set_yscale("log")
    t_ax.set(ylabel="solve (ms)")
    _categories(stat, s.step, s.status, "status", s.fallback)
    stat.set(ylabel="status")
    _categories(src, s.step, s.source, "source", s.fallback)
    src.set(ylabel="plan source", xlabel="step")
    for i, ax in enumerate(axes):
        mark_revisions(ax, run, by_step=True, labelled=i == 0)
    for ax in axes[1:]:
        ax.sharex(axes[0])
    _finish(*axes)
    return fig


def margins(run: RunData) -> Figure:
    """Energy margin to [E_low, E_up] per state (top), P_b with its step's bounds (middle) and
    the power margin per step (bottom); below zero is a violated bound."""
    fig, (e_ax, p_ax, m_ax) = new_figure(3, 1, height=2.3)
    e_margin = run.energy_margin_mj
    e_ax.plot(run.time_s, e_margin, marker=".", ms=3, color="tab:green",
              label=f"min {np.nanmin(e_margin):.3g} MJ", gid="energy_margin")
    e_ax.set(ylabel="E margin (MJ)", title=_title(run, "Margins to the bounds"))
    edges = run.applied.edges_s
    lo, up = run.power_bounds_mw
    p_ax.stairs(run.applied.values["P_b"], edges, color=TERMS["P_b"][1], baseline=None,
                label=r"$P_\mathrm{b}$ applied", gid="applied:P_b")
    p_ax.stairs(lo, edges, color="k", ls=":", baseline=None, label="bounds", gid="bound:low")
    p_ax.stairs(up, edges, color="k", ls=":", baseline=None, gid="bound:up")
    p_ax.set(ylabel="battery power (MW)")
    p_margin = run.power_margin_mw
    finite = p_margin[np.isfinite(p_margin)]
    m_ax.stairs(p_margin, edges, color=TERMS["P_b"][1], baseline=None,
                label=f"min {finite.min():.3g} MW" if finite.size else None, gid="power_margin")
    m_ax.set(ylabel=r"$P_\mathrm{b}$ margin (MW)", xlabel="time (s)")
    for ax in (e_ax, m_ax):
        ax.axhline(0.0, color="tab:red", lw=0.8)
    for i, ax in enumerate((e_ax, p_ax, m_ax)):
        mark_revisions(ax, run, labelled=i == 0)
    _finish(e_ax, p_ax, m_ax)
    return fig


def comparison(runs: Sequence[RunData]) -> Figure:
    """Several runs on shared axes (Fig. 10): battery output power P_c, SOC and fuel burnt,
    one line per run."""
    fig, (p_ax, s_ax, f_ax) = new_figure(3, 1, height=2.4)
    for run in runs:
        line = p_ax.stairs(run.applied.values["P_c"], run.applied.edges_s, baseline=None,
                           gid=f"run:{run.label}:P_c")
        colour = line.get_edgecolor()
        s_ax.plot(run.time_s, run.soc, color=colour, gid=f"run:{run.label}:soc")
        f_ax.plot(run.time_s, run.fuel_burnt_kg, color=colour, gid=f"run:{run.label}:fuel",
                  label=f"{run.label} ({run.architecture}, {run.strategy}): "
                        f"{run.fuel_burnt_kg[-1]:.1f} kg")
    p_ax.set(ylabel=r"$P_\mathrm{c}$ per system (MW)", title="Strategy comparison")
    s_ax.set(ylabel="state of charge")
    f_ax.set(ylabel="fuel burnt, aircraft (kg)", xlabel="time (s)")
    _finish(p_ax, s_ax)
    f_ax.grid(alpha=0.3)
    # One legend for the three panels, under them: the runs' lines share their colours.
    fig.legend(*f_ax.get_legend_handles_labels(), loc="outside lower center", ncol=1,
               fontsize=7)
    return fig
