"""The studies of Section VI at reduced size: each writes its table, summary and figure; what the
figure shows is the table's data; the qualitative findings of the paper where they are cheap."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from hybrid_em.params import ConfigError
from hybrid_em.studies import figures
from hybrid_em.studies.battery_sizing import break_even_mass
from hybrid_em.studies.campaign import CampaignSettings
from hybrid_em.studies.cases import run_case, scenario_of
from hybrid_em.studies.registry import STUDIES, run_study
from hybrid_em.studies.study import StudyOptions

SERIAL = CampaignSettings(scheduler="serial", progress=False)
QUICK = StudyOptions(quick=True)


@pytest.fixture(scope="module")
def outputs(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """Every study, quick, run once for the module (about 20 s)."""
    root = tmp_path_factory.mktemp("studies")
    return {name: run_study(name, root / name, QUICK, SERIAL) for name in STUDIES}


def _column(rows: list[dict], key: str, **where: object) -> list[float]:
    return [float(r[key]) for r in rows if all(r.get(k) == v for k, v in where.items())]


def _lines(ax) -> list:  # noqa: ANN001 - a matplotlib Axes
    return list(ax.get_lines())


def test_every_study_writes_its_table_summary_and_figure(outputs: dict) -> None:
    assert set(outputs) == {"beta0", "beta1", "resistance", "saturation-windmilling", "tolerance",
                            "penalty-interval", "horizon", "battery-mass", "altitude",
                            "airspeed", "monte-carlo", "battery-sizing", "disturbed-flights"}
    for name, out in outputs.items():
        assert out.report.failed == 0, (name, out.summary.get("failures"))
        assert out.rows, name
        with out.paths["table"].open(encoding="utf-8") as fh:
            table = list(csv.DictReader(fh))
        assert len(table) == len(out.rows), name
        first = {k: ("" if v is None else str(v)) for k, v in out.rows[0].items()}
        assert {k: table[0][k] for k in first} == first, name
        assert all(table[0][k] == "" for k in set(table[0]) - set(first)), name
        summary = json.loads(out.paths["summary"].read_text(encoding="utf-8"))
        assert summary["study"] == name and summary["failed"] == 0
        png = out.paths["figure"].read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000, name


@pytest.mark.parametrize("name,key", [("beta0", "beta0"), ("beta1", "beta1"),
                                      ("resistance", "resistance_ohm")])
def test_profile_figures_plot_the_table(outputs: dict, name: str, key: str) -> None:
    out = outputs[name]
    (ax,) = out.figure.axes
    values = list(dict.fromkeys(r[key] for r in out.rows))
    lines = _lines(ax)
    assert len(lines) == len(values) >= 2
    for line, value in zip(lines, values, strict=True):
        np.testing.assert_array_equal(line.get_xdata(),
                                      _column(out.rows, "time_s", **{key: value}))
        np.testing.assert_array_equal(
            line.get_ydata(), _column(out.rows, "battery_output_power_mw", **{key: value}))


def test_fuel_map_slope_moves_the_electrical_power_later(outputs: dict) -> None:
    """Section VI-B: a dearer gas turbine (beta1) shifts the electrical energy later; the
    battery's resistance flattens the profile (Fig. 8)."""
    by_beta1 = {c["beta1"]: c for c in outputs["beta1"].summary["cases"]}
    assert by_beta1[0.16]["electric_energy_mean_time_s"] > (
        by_beta1[0.0821]["electric_energy_mean_time_s"] + 50.0)
    by_r = {c["resistance_ohm"]: c for c in outputs["resistance"].summary["cases"]}
    assert by_r[0.2]["electric_power_std_mw"] < 0.8 * by_r[0.035]["electric_power_std_mw"]


def test_saturation_windmilling_figure_and_findings(outputs: dict) -> None:
    out = outputs["saturation-windmilling"]
    top, bottom = out.figure.axes
    cases = list(dict.fromkeys(r["case"] for r in out.rows))
    assert cases == ["nominal", "gt_3mw", "windmilling", "gt_3mw+windmilling"]
    for i, case in enumerate(cases):
        np.testing.assert_array_equal(_lines(top)[2 * i].get_ydata(),
                                      _column(out.rows, "gas_turbine_power_mw", case=case))
        np.testing.assert_array_equal(_lines(top)[2 * i + 1].get_ydata(),
                                      _column(out.rows, "motor_power_mw", case=case))
        np.testing.assert_array_equal(_lines(bottom)[i].get_ydata(),
                                      _column(out.rows, "soc", case=case))
    per = {c["case"]: c for c in out.summary["cases"]}
    assert per["gt_3mw"]["gas_turbine_max_mw"] <= 3.0 + 1e-6 < per["nominal"]["gas_turbine_max_mw"]
    # windmilling recharges in the descent; without it nothing does
    assert per["windmilling"]["soc_gain_in_descent"] > 0
    assert per["windmilling"]["final_soc"] > per["windmilling"]["min_soc"] + 1e-3
    assert per["nominal"]["soc_gain_in_descent"] == 0


@pytest.mark.parametrize("name,x", [("tolerance", "eps_rel"), ("horizon", "N")])
def test_convergence_figures_plot_the_table(outputs: dict, name: str, x: str) -> None:
    out = outputs[name]
    accuracy, iterations, times = out.figure.axes
    solvers = list(dict.fromkeys(r["solver"] for r in out.rows))
    assert solvers == ["admm", "oracle"]
    for ax, key in ((accuracy, "rel_error"), (iterations, "iterations"),
                    (times, "solve_time_s")):
        for line, solver in zip(_lines(ax), solvers, strict=True):
            np.testing.assert_array_equal(line.get_xdata(), _column(out.rows, x, solver=solver))
            np.testing.assert_array_equal(line.get_ydata(), _column(out.rows, key, solver=solver))
    exps = out.summary["exponents_vs_eps_rel" if name == "tolerance" else "exponents_vs_N"]
    assert set(exps) == {"admm", "oracle"} and exps["admm"]["iterations"] is not None


def test_penalty_interval_draws_the_oracle_as_a_flat_reference(outputs: dict) -> None:
    out = outputs["penalty-interval"]
    admm = [r for r in out.rows if r["solver"] == "admm"]
    oracle = [r for r in out.rows if r["solver"] == "oracle"]
    assert len(oracle) == 1 and len(admm) == 2
    frequencies = [r["update_frequency"] for r in admm]
    for ax, key in zip(out.figure.axes, ("rel_error", "iterations", "solve_time_s"),
                       strict=True):
        admm_line, oracle_line = _lines(ax)
        np.testing.assert_array_equal(admm_line.get_xdata(), frequencies)
        np.testing.assert_array_equal(admm_line.get_ydata(), [r[key] for r in admm])
        np.testing.assert_array_equal(oracle_line.get_xdata(),
                                      [min(frequencies), max(frequencies)])
        np.testing.assert_array_equal(oracle_line.get_ydata(), [oracle[0][key]] * 2)


@pytest.mark.parametrize("name,key", [("battery-mass", "battery_mass_kg"),
                                      ("altitude", "max_altitude_m"),
                                      ("airspeed", "max_airspeed_m_s")])
def test_admm_matches_the_oracle_and_the_figure_plots_both(outputs: dict, name: str,
                                                           key: str) -> None:
    out = outputs[name]
    (ax,) = out.figure.axes
    pairs = list(dict.fromkeys((r[key], r["solver"]) for r in out.rows))
    assert len(_lines(ax)) == len(pairs) == 4
    for line, (value, solver) in zip(_lines(ax), pairs, strict=True):
        assert line.get_linestyle() == ("-" if solver == "admm" else "--")
        np.testing.assert_array_equal(
            line.get_ydata(), _column(out.rows, "battery_power_mw", **{key: value,
                                                                       "solver": solver}))
    for case in out.summary["cases"]:
        assert case["fuel_rel_error"] < 1e-4, case
        assert case["max_abs_battery_power_difference_mw"] < 0.05, case


def test_monte_carlo_equals_the_serial_library_loop(outputs: dict) -> None:
    from hybrid_em.solvers.admm import solve_admm
    from hybrid_em.studies.nlp_monte_carlo import monte_carlo_battery_sizes

    out = outputs["monte-carlo"]
    ref = monte_carlo_battery_sizes(3, 0, solver=solve_admm, sample_interval_s=300.0)
    np.testing.assert_allclose(_column(out.rows, "battery_mass_kg"), ref.battery_mass_kg)
    np.testing.assert_allclose(_column(out.rows, "mae_mw"), ref.mean_abs_error_mw, rtol=1e-9,
                               atol=1e-12)
    assert out.summary["error_variance_mw2"] == pytest.approx(ref.error_variance_mw2,
                                                              rel=1e-6, abs=1e-15)
    top, bottom = out.figure.axes
    np.testing.assert_array_equal(_lines(top)[0].get_ydata(), _column(out.rows, "mae_mw"))
    np.testing.assert_array_equal(_lines(bottom)[0].get_ydata(),
                                  _column(out.rows, "fuel_difference_kg"))


def test_battery_sizing_moves_the_aircraft_mass_and_plots_the_table(outputs: dict) -> None:
    out = outputs["battery-sizing"]
    for r in out.rows:
        assert r["initial_mass_kg"] == pytest.approx(42000.0 + 4 * (r["battery_mass_kg"] - 2000))
    top, bottom = out.figure.axes
    for i, arch in enumerate(("parallel", "series")):
        np.testing.assert_array_equal(_lines(top)[i].get_ydata(),
                                      _column(out.rows, "fuel_kg", architecture=arch))
        np.testing.assert_array_equal(_lines(bottom)[i].get_ydata(),
                                      _column(out.rows, "final_soc", architecture=arch))
    conv = out.summary["conventional_fuel_kg"]
    assert _lines(top)[2].get_ydata().tolist() == [conv, conv]
    series = _column(out.rows, "fuel_kg", architecture="series")
    parallel = _column(out.rows, "fuel_kg", architecture="parallel")
    assert all(s > p for s, p in zip(series, parallel, strict=True))


def test_break_even_mass_interpolates_the_last_crossing() -> None:
    assert break_even_mass([0, 1, 2, 3], [9, 8, 9, 12], 10.0) == pytest.approx(2 + 1 / 3)
    assert break_even_mass([0, 1], [12, 13], 10.0) is None
    assert break_even_mass([0, 1], [8, 9], 10.0) is None


def test_more_electric_power_late_and_uniform_for_constant_mass() -> None:
    """Section VI-B: the mass-aware plan puts its electrical power late; the constant-mass one
    spreads it evenly where no bound is active (mid-flight)."""
    variable = run_case({"strategy": "admm"})
    constant = run_case({"strategy": "constant_mass"})
    t = np.array(variable["series"]["time_s"])
    mid = (t >= 600) & (t <= 2200)
    pv = np.array(variable["series"]["battery_output_power_mw"])
    pc = np.array(constant["series"]["battery_output_power_mw"])
    def centroid_s(p: np.ndarray) -> float:  # energy-weighted mean time of the power
        return float((t * p).sum() / p.sum())

    # the mass-aware plan's electrical energy goes out later than mid-flight, and later than
    # the constant-mass plan's (the same energy, spent evenly until the descent cuts it)
    assert centroid_s(pv) > max(t[-1] / 2, centroid_s(pc) + 200.0)
    assert pv[(t >= 1800) & (t < 2200)].mean() > 3 * pv[t < 1200].mean()
    assert np.ptp(pc[mid]) < 0.15 * np.ptp(pv[mid])
    assert constant["fuel_kg"] > variable["fuel_kg"]


def test_overrides_scale_the_flight_plan_and_name_bad_keys() -> None:
    sc = scenario_of({"set": {"flight_plan.max_altitude_m": 6375.0,
                              "flight_plan.max_airspeed_m_s": 95.0}})
    assert max(h for _, h in sc.flight_plan.altitude_waypoints) == pytest.approx(6375.0)
    assert sc.options.reference_altitude_m == pytest.approx(6375.0)
    assert sc.flight_plan.speed_waypoints[0][1] == pytest.approx(131.9263 / 2)
    with pytest.raises(ConfigError, match="battery.mass_kgs"):
        scenario_of({"set": {"battery.mass_kgs": 1.0}})
    with pytest.raises(ConfigError, match="battery.mass_kg"):
        scenario_of({"set": {"battery.mass_kg": -1.0}})


def test_groups_keep_first_seen_order() -> None:
    rows = [{"a": 2, "v": 1}, {"a": 1, "v": 2}, {"a": 2, "v": 3}]
    assert list(figures.groups(rows, "a")) == [(2,), (1,)]
    assert [r["v"] for r in figures.groups(rows, "a")[(2,)]] == [1, 3]


def test_disturbed_flights_keep_the_energy_bound_and_plot_the_table(outputs: dict) -> None:
    """Mismatched (drag, fuel map), disturbed, noisy point-mass flights planned from the state
    estimate: the plant's true energy never goes below E_low, no step idles, no flight beats
    its clairvoyant reference by more than 0.01 %; the figure plots the table."""
    out = outputs["disturbed-flights"]
    s = out.summary
    assert s["flights"] == len(out.rows) == 4 and s["failed"] == 0
    assert s["violations"] == 0 and s["worst_energy_above_low_mj"] >= 0.0
    assert s["idle_steps"] == 0
    assert all(abs(r["drag_error"]) <= 0.1 and abs(r["fuel_map_error"]) <= 0.1 for r in out.rows)
    for r in out.rows:
        assert r["regret_pct"] == pytest.approx(
            100.0 * (r["fuel_kg"] / r["clairvoyant_fuel_kg"] - 1.0))
        assert r["regret_pct"] >= -0.01, r
    # Different disturbances burn different fuel than the undisturbed flight.
    assert len({round(r["fuel_penalty_pct"], 6) for r in out.rows}) == 4
    assert s["regret_pct_max"] == pytest.approx(max(r["regret_pct"] for r in out.rows))
    assert s["unused_energy_mj_mean"] == pytest.approx(
        np.mean([r["unused_energy_mj"] for r in out.rows]))
    scatter, margins = out.figure.axes[0], out.figure.axes[1]
    assert np.allclose(scatter.collections[0].get_offsets()[:, 1],
                       [r["regret_pct"] for r in out.rows])
    assert np.allclose(margins.lines[0].get_ydata(),
                       [r["min_energy_above_low_mj"] for r in out.rows])
