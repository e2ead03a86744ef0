"""The disturbed-flights study: the closed loop on a point-mass plant that differs from the MPC's
model, against the best plan for that plant.

Each flight draws a plant: drag and fuel-map errors uniform in +-DISTURBANCE, a power-demand
disturbance (Ornstein-Uhlenbeck, POWER_DISTURBANCE_STD relative, POWER_DISTURBANCE_TIME_S
correlation time) and sensor noise on the measured mass and battery energy and on the reported
fuel flow, shaft powers and battery power. The controller is the shrinking-horizon MPC with the
state estimator (:mod:`hybrid_em.estimation`: a Kalman filter on E and m, the drag and fuel-map
factors adapted online, the drag factor planned with DRAG_FACTOR_OFFSET below its estimate,
the energy reserve RESERVE_SIGMAS sigma_E of the filter at the last decision that can spend
energy, the plan's later steps' battery bound BOUND_SLACK_MW below the propulsor's so that
energy the estimate reveals in the descent is still spent) and the propulsor bound taken over
each step (``mpc.motor_bound_within_step``: the drive power's minimum over the step at a
reachable mass).

The measure of a flight is its **regret**: its fuel against ``clairvoyant_fuel_kg``, the best
closed-loop flight of the same plant (the same drag and fuel-map errors, the same power-demand
disturbance, the same seed) by the same MPC given perfect knowledge: the true drag and fuel-map
factors (``mpc.model_factors``), the exact state (no sensor noise, no estimator), no energy
reserve, the same propulsor bound. It does not know the future disturbance (no controller
can). ``regret_pct`` = 100 (fuel / clairvoyant - 1); ``fuel_penalty_pct`` is the
fuel against the undisturbed flight (the plant's own physics, kept as a separate column).

Per flight also: ``idle_steps`` (steps on the safe default), ``unused_energy_mj`` (final true
E - E_low), ``violated`` (true E below E_low at some step), the final factor estimates and the
CPU time of the flight. The summary aggregates them and prints the campaign's time: the CPU of
a disturbed flight (the closed loop alone), the CPU of a flight with its clairvoyant flights
(what the campaign spends per flight) and the campaign's wall time.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .campaign import CampaignReport, Case, make_case
from .study import QUICK_DELTA_S, Rows, Study, StudyOptions

DISTURBANCE = 0.10
"""Largest fractional error of the plant's drag and fuel map, drawn uniformly per flight."""
MASS_NOISE_KG = 5.0
ENERGY_NOISE_MJ = 2.0
"""Sensor noise (standard deviations) on the measured mass and battery energy per system."""
FUEL_RATE_NOISE_KG_S = 0.002
DRIVE_POWER_NOISE_MW = 0.02
BATTERY_POWER_NOISE_MW = 0.01
"""Noise on what the plant reports of each step: fuel flow, shaft powers, battery power."""
POWER_DISTURBANCE_STD = 0.03
POWER_DISTURBANCE_TIME_S = 120.0
"""The power-demand disturbance: relative standard deviation and correlation time."""
RESERVE_SIGMAS = 3.5
"""The MPC keeps k sigma_E of the filter above E_low: the true energy at the last decision
that can spend it is below E_low with a chance of about 2e-4 per flight."""
BOUND_SLACK_MW = 0.003
"""The plan's later steps' battery bound held this much below the propulsor's (the room for
energy the estimate reveals in the descent)."""
COMMAND_ERROR_MW = 0.0
"""What the filter assumes of the battery's tracking of its command (the point-mass plant
applies it exactly, within its physical limits)."""
DRAG_FACTOR_OFFSET = 0.02
"""The MPC plans with the drag factor estimate less this: drag over-predicted plans battery
energy into the descent that the propulsor cannot use (left at landing or spent for nothing),
under-predicted costs little, and the power-demand disturbance biases the estimate over a
flight phase by about its own size (a few per cent over a cruise)."""


def _spec(opts: StudyOptions, label: dict[str, Any], **kw: Any) -> dict[str, Any]:
    spec: dict[str, Any] = {"params": opts.params, "architecture": opts.architecture,
                            "strategy": "admm", "mode": "closed_loop", "label": label}
    spec.update({k: v for k, v in kw.items() if v is not None})
    return spec


def draw(rng: np.random.Generator, study_seed: int, index: int) -> tuple[float, float, int]:
    """Flight ``index``'s drag error, fuel-map error and plant seed (of the sensor noise and
    the power disturbance), the next draws of the study's ``rng`` (default_rng(study_seed))."""
    drag, fuel = (float(v) for v in rng.uniform(-DISTURBANCE, DISTURBANCE, 2))
    return drag, fuel, int(study_seed * 1_000_003 + index)


def first_flight(study_seed: int) -> tuple[float, float, int]:
    """What :func:`draw` gives the first flight of a study seeded ``study_seed``."""
    return draw(np.random.default_rng(study_seed), study_seed, 0)


def plant_of(drag: float, fuel: float, seed: int, base: dict[str, Any],
             noisy: bool = True) -> dict[str, Any]:
    """The plant of a flight (PlantSettings fields); ``noisy=False``: the same physics and
    disturbance seen through exact sensors (the clairvoyant's)."""
    plant = dict(base, drag_error=float(drag), fuel_map_error=float(fuel), compiled=True,
                 power_disturbance_std=POWER_DISTURBANCE_STD,
                 power_disturbance_time_s=POWER_DISTURBANCE_TIME_S, seed=int(seed))
    if noisy:
        plant.update(mass_noise_std_kg=MASS_NOISE_KG, energy_noise_std_mj=ENERGY_NOISE_MJ,
                     fuel_rate_noise_std_kg_s=FUEL_RATE_NOISE_KG_S,
                     drive_power_noise_std_mw=DRIVE_POWER_NOISE_MW,
                     battery_power_noise_std_mw=BATTERY_POWER_NOISE_MW)
    return plant


def controller() -> dict[str, Any]:
    """The MPC settings of a disturbed flight (MpcSettings fields)."""
    return {"motor_bound_within_step": True, "estimator": {
        "enabled": True, "mass_noise_std_kg": MASS_NOISE_KG,
        "energy_noise_std_mj": ENERGY_NOISE_MJ, "fuel_rate_noise_std_kg_s": FUEL_RATE_NOISE_KG_S,
        "drive_power_noise_std_mw": DRIVE_POWER_NOISE_MW,
        "battery_power_noise_std_mw": BATTERY_POWER_NOISE_MW,
        "disturbance": POWER_DISTURBANCE_STD, "reserve_sigmas": RESERVE_SIGMAS,
        "drag_factor_offset": DRAG_FACTOR_OFFSET, "bound_slack_mw": BOUND_SLACK_MW,
        "command_error_std_mw": COMMAND_ERROR_MW}}


def disturbed_cases(opts: StudyOptions) -> list[Case]:
    """The undisturbed flight, then per flight the disturbed one and its clairvoyant runs."""
    n = opts.flights or (4 if opts.quick else 1000)
    rng = np.random.default_rng(opts.seed)
    base = {"physics": "point_mass", "compiled": True} if not opts.quick else \
        {"physics": "point_mass", "compiled": True, "integration_step_s": 5.0}
    delta = QUICK_DELTA_S if opts.quick else None
    out = [make_case(_spec(opts, {"flight": -1}, delta=delta, plant=base), "undisturbed")]
    for i in range(n):
        drag, fuel, seed = draw(rng, opts.seed, i)
        label = {"flight": i, "drag_error": drag, "fuel_map_error": fuel}
        plant = plant_of(drag, fuel, seed, base)
        out.append(make_case(_spec(opts, label, delta=delta, plant=plant, mpc=controller()),
                             f"flight-{i}"))
        out.append(make_case(_spec(
            opts, {**label, "clairvoyant": True}, delta=delta,
            plant=plant_of(drag, fuel, seed, base, noisy=False),
            mpc={"model_factors": [1.0 + drag, 1.0 + fuel], "motor_bound_within_step": True}),
            f"clairvoyant-{i}"))
    return out


def _mean(values: Sequence[float]) -> float | None:
    return float(np.mean(values)) if values else None


def _max(values: Sequence[float]) -> float | None:
    return float(np.max(values)) if values else None


def disturbed_assemble(cases: list[Case], report: CampaignReport, opts: StudyOptions
                       ) -> tuple[Rows, dict[str, Any], Any]:
    from . import figures

    ref = report.result(cases[0].key)
    ref_fuel = ref["fuel_kg"] if ref else None
    flights: dict[int, dict[str, Any]] = {}
    clairvoyant: dict[int, float] = {}
    cpu: list[float] = []
    cpu_all: dict[int, float] = {}
    for c in cases[1:]:
        res = report.result(c.key)
        if res is None:
            continue
        label = c.spec["label"]
        cpu_all[label["flight"]] = cpu_all.get(label["flight"], 0.0) + (
            res.get("cpu_time_s") or 0.0)
        if label.get("clairvoyant"):
            clairvoyant[label["flight"]] = res["fuel_kg"]
        else:
            flights[label["flight"]] = {"label": label, "res": res}
            if res.get("cpu_time_s") is not None:
                cpu.append(res["cpu_time_s"])
    rows: Rows = []
    for i, f in sorted(flights.items()):
        res = f["res"]
        best = clairvoyant.get(i)
        regret = 100.0 * (res["fuel_kg"] / best - 1.0) if best else None
        penalty = 100.0 * (res["fuel_kg"] / ref_fuel - 1.0) if ref_fuel else None
        est = res.get("estimate") or {}
        rows.append({**f["label"], "fuel_kg": res["fuel_kg"],
                     "clairvoyant_fuel_kg": best,
                     "regret_pct": regret, "fuel_penalty_pct": penalty,
                     "idle_steps": res["idle_steps"],
                     "unused_energy_mj": res["final_energy_mj"] - res["energy_bounds_mj"][0],
                     "min_energy_margin_mj": res["min_energy_margin_mj"],
                     "min_energy_above_low_mj": res["min_energy_above_low_mj"],
                     "final_soc": res["final_soc"], "fallbacks": res["fallbacks"],
                     "violated": res["min_energy_above_low_mj"] < -1e-9,
                     "drag_factor_estimate": est.get("drag_factor"),
                     "fuel_factor_estimate": est.get("fuel_factor"),
                     "cpu_time_s": res.get("cpu_time_s")})
    regrets = [r["regret_pct"] for r in rows if r["regret_pct"] is not None]
    penalties = [r["fuel_penalty_pct"] for r in rows if r["fuel_penalty_pct"] is not None]
    summary = {
        "flights": len(rows), "violations": sum(r["violated"] for r in rows),
        "idle_steps": sum(r["idle_steps"] for r in rows),
        "regret_pct_mean": _mean(regrets), "regret_pct_max": _max(regrets),
        "regret_pct_min": float(np.min(regrets)) if regrets else None,
        "unused_energy_mj_mean": _mean([r["unused_energy_mj"] for r in rows]),
        "worst_energy_margin_mj": min((r["min_energy_margin_mj"] for r in rows), default=None),
        "worst_energy_above_low_mj": min((r["min_energy_above_low_mj"] for r in rows),
                                         default=None),
        "fuel_penalty_pct_mean": _mean(penalties), "fuel_penalty_pct_max": _max(penalties),
        "undisturbed_fuel_kg": ref_fuel, "cpu_time_per_flight_s_mean": _mean(cpu),
        "cpu_time_per_flight_with_clairvoyant_s_mean": _mean(
            [cpu_all[i] for i in flights if i in cpu_all]),
        "disturbance": DISTURBANCE, "mass_noise_std_kg": MASS_NOISE_KG,
        "energy_noise_std_mj": ENERGY_NOISE_MJ, "fuel_rate_noise_std_kg_s": FUEL_RATE_NOISE_KG_S,
        "drive_power_noise_std_mw": DRIVE_POWER_NOISE_MW,
        "battery_power_noise_std_mw": BATTERY_POWER_NOISE_MW,
        "power_disturbance_std": POWER_DISTURBANCE_STD,
        "power_disturbance_time_s": POWER_DISTURBANCE_TIME_S, "reserve_sigmas": RESERVE_SIGMAS,
        "bound_slack_mw": BOUND_SLACK_MW, "command_error_std_mw": COMMAND_ERROR_MW,
        "drag_factor_offset": DRAG_FACTOR_OFFSET,
        "failures": [{"key": c.key, "label": c.spec.get("label"),
                      "error": report.records.get(c.key, {}).get("error", "not run")}
                     for c in cases if report.records.get(c.key, {}).get("status") != "ok"]}
    fig = figures.disturbed_flights(
        rows, f"Disturbed flights: point-mass plant, +-{DISTURBANCE:.0%} drag and fuel map,"
        f" {POWER_DISTURBANCE_STD:.0%} power disturbance, noisy sensors")
    return rows, summary, fig


def summary_line(summary: dict[str, Any]) -> str:
    """The study's figures on one line (what ``hybrid-em study disturbed-flights`` prints)."""
    def num(key: str, fmt: str) -> str:
        value = summary.get(key)
        return "n/a" if value is None else format(value, fmt)

    return (f"disturbed-flights: {summary.get('flights')} flights; regret vs clairvoyant mean "
            f"{num('regret_pct_mean', '+.3f')} %, max {num('regret_pct_max', '+.3f')} %, min "
            f"{num('regret_pct_min', '+.3f')} %; violations {summary.get('violations')}, idle "
            f"steps {summary.get('idle_steps')}, unused energy mean "
            f"{num('unused_energy_mj_mean', '.2f')} MJ; fuel vs undisturbed mean "
            f"{num('fuel_penalty_pct_mean', '+.2f')} %; CPU per flight "
            f"{num('cpu_time_per_flight_s_mean', '.3f')} s (with its clairvoyant flight "
            f"{num('cpu_time_per_flight_with_clairvoyant_s_mean', '.3f')} s); campaign "
            f"{num('wall_time_s', '.1f')} s wall")


STUDIES: tuple[Study, ...] = (
    Study("disturbed-flights", "Control under uncertainty: MPC flights on a mismatched, "
          "disturbed, noisy point-mass plant against their clairvoyant flights",
          disturbed_cases, disturbed_assemble),
)
