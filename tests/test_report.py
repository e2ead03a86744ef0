"""``hybrid-em report``: what is plotted is the run's data.

A small flight bag is written without ROS (rosbags' Writer, hybrid_em_msgs registered from the
source tree's .msg files into rosbags' Jazzy typestore), from the offline closed loop at
delta = 600 s, with setpoints that differ from the applied powers (so a line drawn from the wrong
one fails), a re-sent state copy and one fallback step. The tests decode the bag themselves with
AnyReader and compare with the data of the artists in the Figure objects the report returns.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from hybrid_em import cli, names
from hybrid_em.battery import output_power_mw
from hybrid_em.params import load_scenario
from hybrid_em.profile import FlightProfile
from hybrid_em.studies import report as report_module
from hybrid_em.studies.closed_loop import ClosedLoopResult, fly
from hybrid_em.studies.flight_summary import read_bag, summarise_flight
from hybrid_em.studies.report import make_report
from hybrid_em.studies.run_data import (
    DEFAULT_TOPICS,
    DIAGNOSTICS_TYPE,
    SETPOINT_TYPE,
    STATE_TYPE,
    ReportError,
    load_run,
)

MSG_DIR = Path(__file__).resolve().parent.parent / "hybrid_em_msgs" / "msg"
DELTA = 600.0
#: Setpoints sent differ from what the plant reports having applied by this much (W).
SETPOINT_OFFSET_W = 1234.0
FALLBACK_STEP = 2


def _typestore() -> Any:
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for path in sorted(MSG_DIR.glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(encoding="utf-8"),
                                        f"hybrid_em_msgs/msg/{path.stem}"))
    store.register(types)
    return store


#: A run with estimates: per step k the estimated energy is the state's plus this times k (MJ),
#: the true energy the state's less TRUE_OFFSET_MJ, so that a line drawn from the wrong one fails.
ESTIMATE_SLOPE_MJ, TRUE_OFFSET_MJ = 0.1, 0.7


def _estimate(k: int, energy_mj: float, mass_kg: float) -> dict[str, float]:
    return {"estimated_battery_energy": (energy_mj + ESTIMATE_SLOPE_MJ * k) * 1e6,
            "estimated_battery_energy_std": (2.0 - 0.1 * k) * 1e6,
            "estimated_mass": mass_kg + 1.0, "estimated_mass_std": 5.0 - 0.2 * k,
            "drag_factor": 1.0 + 0.01 * k, "drag_factor_std": 0.1 / (k + 1),
            "fuel_map_factor": 1.0 - 0.005 * k, "fuel_map_factor_std": 0.05 / (k + 1)}


NO_ESTIMATE = {f: math.nan for f in _estimate(0, 0.0, 0.0)}


def _write_bag(bag: Path, result: ClosedLoopResult, skip_states: tuple[int, ...] = (),
               estimates: bool = False) -> None:
    """The messages a flight of ``result`` would have recorded (first copies 1 s apart), less
    the states ``skip_states``; ``estimates``: diagnostics with state estimates, and the true
    states on the plant's true-state topic."""
    store = _typestore()
    T = store.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    State, Setpoint, Diag = T[STATE_TYPE], T[SETPOINT_TYPE], T[DIAGNOSTICS_TYPE]
    arch = 0 if result.scenario.architecture == "parallel" else 1
    n_sys = result.scenario.aircraft.n_systems
    writer = Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conns = {t: writer.add_connection(DEFAULT_TOPICS[t], t, typestore=store)
             for t in (STATE_TYPE, SETPOINT_TYPE, DIAGNOSTICS_TYPE)}
    if estimates:
        conns["true"] = writer.add_connection(names.absolute(names.TRUE_STATE_TOPIC),
                                              STATE_TYPE, typestore=store)
    steps = result.steps

    def header(t: float) -> Any:
        return Header(stamp=Time(sec=int(t), nanosec=0), frame_id="")

    def state(k: int) -> Any:
        start = steps[k] if k < len(steps) else None
        prev = steps[k - 1] if k > 0 else None
        fs = result.final_state
        mass = start.mass_kg if start else fs.mass_kg
        energy = start.energy_mj if start else fs.energy_mj

        def applied(name: str) -> float:
            return 0.0 if prev is None else getattr(prev, name) * 1e6

        return State(header=header(k * DELTA), step=k, time=k * DELTA, mass=mass,
                     fuel_mass=1000.0, battery_energy=energy * 1e6, airspeed=100.0,
                     flight_path_angle=0.0, altitude=1000.0,
                     drive_power=applied("drive_power_mw"),
                     gas_turbine_power=applied("gas_turbine_power_mw"),
                     motor_power=applied("motor_power_mw"),
                     generator_power=applied("generator_power_mw"),
                     battery_power=applied("battery_power_mw"),
                     fuel_rate=0.0 if prev is None else prev.fuel_rate_kg_s / n_sys,
                     architecture=arch, n_systems=n_sys, final=k == len(steps),
                     battery_deficit=0.0, limits=0, excursions=0, limited_steps=0,
                     excursion_steps=0, demand_shortfall=0.0, flight_id=1,
                     scenario_fingerprint=0, plan_id="reference", plan_revision=0)

    def write(t: str, ns: int, msg: Any) -> None:
        writer.write(conns[t], ns, store.serialize_cdr(msg, STATE_TYPE if t == "true" else t))

    ns = 1_000_000_000
    for k in range(len(steps) + 1):
        if k not in skip_states:
            write(STATE_TYPE, k * ns, state(k))
        if estimates:
            true = state(k)
            true.battery_energy -= TRUE_OFFSET_MJ * 1e6
            write("true", k * ns + 100, true)
        if k == 1:  # a re-sent copy, later: the first one is the one used
            write(STATE_TYPE, k * ns + 500_000_000, state(k))
        if k == len(steps):
            break
        s = steps[k]
        off = SETPOINT_OFFSET_W * (k + 1)
        write(SETPOINT_TYPE, k * ns + 1000, Setpoint(
            header=header(k * DELTA), step=k, architecture=arch,
            battery_power=s.battery_power_mw * 1e6 + off,
            gas_turbine_power=s.gas_turbine_power_mw * 1e6 + off,
            motor_power=s.motor_power_mw * 1e6 + off,
            generator_power=s.generator_power_mw * 1e6 + off,
            battery_output_power=s.battery_output_power_mw * 1e6 + off,
            fuel_rate=0.0, fuel_rate_plan=np.zeros(1), battery_power_plan=np.zeros(1),
            mass_plan=np.zeros(1), battery_energy_plan=np.zeros(1), sample_interval=DELTA,
            scenario_fingerprint=0, flight_id=1, plan_id="reference", plan_revision=0))
        fb = k == FALLBACK_STEP
        write(DIAGNOSTICS_TYPE, k * ns + 2000, Diag(
            header=header(k * DELTA), step=k, solver="admm", status=2 if fb else 0,
            source=2 if fb else 0, message="", iterations=10 * (k + 1), primal_residual=0.0,
            dual_residual=0.0, solve_time=1e-3 * (k + 1), horizon_length=len(steps) - k,
            predicted_fuel=0.0, lower_bound=0.0, duality_gap=0.0, fallback=fb,
            fallback_reason="max iterations" if fb else "", flight_id=1,
            **(_estimate(k, s.energy_mj, s.mass_kg) if estimates else NO_ESTIMATE)))
    writer.close()


def _decoded(bag: Path) -> dict[str, dict[int, Any]]:
    """The first copy per step of each of our topics, decoded with the bag's own types."""
    out: dict[str, dict[int, Any]] = {t: {} for t in (STATE_TYPE, SETPOINT_TYPE,
                                                      DIAGNOSTICS_TYPE)}
    with AnyReader([bag]) as reader:
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            out[conn.msgtype].setdefault(int(msg.step), msg)
    return out


def _make_run(root: Path, architecture: str, summary_json: bool = True,
              skip_states: tuple[int, ...] = (), estimates: bool = False) -> tuple[Path, Any]:
    scenario = load_scenario("paper", architecture=architecture, sample_interval_s=DELTA)
    result = fly(scenario, "admm")
    run = root / f"{architecture}-run"
    run.mkdir()
    _write_bag(run / "bag", result, skip_states, estimates)
    if summary_json:
        (run / "summary.json").write_text(json.dumps({
            "name": run.name, "architecture": architecture, "params_set": "paper",
            "sample_interval_s": DELTA, "solver": "admm"}))
    return run, result


@pytest.fixture(scope="module")
def parallel_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any]:
    return _make_run(tmp_path_factory.mktemp("report"), "parallel")


@pytest.fixture(scope="module")
def parallel_report(parallel_run: tuple[Path, Any]) -> Any:
    """The report of the parallel run, made once (drawing and writing is most of the time)."""
    return make_report([parallel_run[0]])


def _artist(fig: Any, gid: str) -> Any:
    found = [a for ax in fig.axes for a in (*ax.lines, *ax.patches, *ax.collections)
             if a.get_gid() == gid]
    assert len(found) == 1, f"{gid}: {len(found)} artists"
    return found[0]


def _stairs(fig: Any, gid: str) -> tuple[np.ndarray, np.ndarray]:
    data = _artist(fig, gid).get_data()
    return np.asarray(data.values), np.asarray(data.edges)


def test_power_axes_are_the_bags_states_and_setpoints(parallel_run: tuple[Path, Any],
                                                      parallel_report: Any) -> None:
    run_dir, result = parallel_run
    report = parallel_report
    assert report.out_dir == run_dir / "report"
    msgs = _decoded(run_dir / "bag")
    states, setpoints = msgs[STATE_TYPE], msgs[SETPOINT_TYPE]
    n = len(result.steps)
    fig = report.figures["power_split.png"]
    times = [states[k].time for k in range(n + 1)]
    # Over step k: what state k+1 reports as applied; the setpoint k as sent.
    for key, field in (("P_drv", "drive_power"), ("P_em", "motor_power"),
                       ("P_gt", "gas_turbine_power")):
        values, edges = _stairs(fig, f"applied:{key}")
        assert values == pytest.approx([getattr(states[k + 1], field) / 1e6 for k in range(n)],
                                       rel=1e-12, abs=1e-15)
        assert edges == pytest.approx(times)
    for key, field in (("P_em", "motor_power"), ("P_gt", "gas_turbine_power")):
        values, _ = _stairs(fig, f"setpoint:{key}")
        assert values == pytest.approx([getattr(setpoints[k], field) / 1e6 for k in range(n)],
                                       rel=1e-12, abs=1e-15)
    applied_gt, _ = _stairs(fig, "applied:P_gt")
    setpoint_gt, _ = _stairs(fig, "setpoint:P_gt")
    offsets_mw = SETPOINT_OFFSET_W * 1e-6 * np.arange(1, n + 1)
    assert setpoint_gt - applied_gt == pytest.approx(offsets_mw)
    # And the applied ones are the closed loop's (the bag was made from it).
    assert applied_gt == pytest.approx([s.gas_turbine_power_mw for s in result.steps])


def test_energy_fuel_and_margins_are_the_states(parallel_run: tuple[Path, Any],
                                                parallel_report: Any) -> None:
    run_dir, result = parallel_run
    report = parallel_report
    states = _decoded(run_dir / "bag")[STATE_TYPE]
    ks = sorted(states)
    scenario = report.runs[0].scenario
    fig = report.figures["energy_fuel.png"]
    energy = _artist(fig, "energy")
    assert energy.get_xdata() == pytest.approx([states[k].time for k in ks])
    assert energy.get_ydata() == pytest.approx([states[k].battery_energy / 1e6 for k in ks],
                                               rel=1e-12)
    fuel = _artist(fig, "fuel").get_ydata()
    assert fuel == pytest.approx([scenario.aircraft.initial_mass_kg - states[k].mass for k in ks])
    assert fuel[-1] == pytest.approx(result.fuel_kg, rel=1e-12)
    lo, up = scenario.battery.energy_bounds_mj
    margins = report.figures["margins.png"]
    e_margin = _artist(margins, "energy_margin").get_ydata()
    assert e_margin == pytest.approx([min(states[k].battery_energy / 1e6 - lo,
                                          up - states[k].battery_energy / 1e6) for k in ks])
    pb, _ = _stairs(margins, "applied:P_b")
    assert pb == pytest.approx([states[k + 1].battery_power / 1e6 for k in ks[:-1]])
    low, _ = _stairs(margins, "bound:low")
    upper, _ = _stairs(margins, "bound:up")
    p_margin, _ = _stairs(margins, "power_margin")
    assert p_margin == pytest.approx(np.minimum(pb - low, upper - pb))
    # The smallest margins drawn are the closed loop's (one definition: studies.margins).
    assert min(e_margin) == pytest.approx(result.min_energy_margin_mj, abs=1e-9)
    assert min(p_margin) == pytest.approx(result.min_power_margin_mw, abs=1e-9)


def test_fuel_table_is_the_summary(parallel_run: tuple[Path, Any],
                                   parallel_report: Any) -> None:
    run_dir, _ = parallel_run
    report = parallel_report
    scenario = load_scenario("paper", sample_interval_s=DELTA)
    summary = summarise_flight(scenario, read_bag(
        run_dir / "bag", state_topic=DEFAULT_TOPICS[STATE_TYPE],
        setpoint_topic=DEFAULT_TOPICS[SETPOINT_TYPE],
        diagnostics_topic=DEFAULT_TOPICS[DIAGNOSTICS_TYPE]))
    (row,) = report.table
    assert row["fuel_burnt_kg"] == summary["fuel_burnt_kg"]
    assert row["final_energy_mj"] == summary["final_battery_energy_mj"]
    assert row["min_energy_margin_mj"] == summary["min_energy_margin_mj"]
    assert row["min_power_margin_mw"] == summary["min_battery_power_margin_mw"]
    assert (row["solves"], row["fallbacks"], row["steps"]) == (
        summary["solves"], summary["fallbacks"], summary["steps_flown"])
    assert row["fallbacks"] == 1 and row["run"] == run_dir.name
    md = report.markdown.read_text()
    assert f"{summary['fuel_burnt_kg']:.3f}" in md
    for png in report.figures:
        assert f"]({png})" in md and (report.out_dir / png).stat().st_size > 0
    page = report.html.read_text()
    assert page.count("src='data:image/png;base64,") == len(report.figures)
    assert ".png'" not in page and f"{summary['fuel_burnt_kg']:.3f}" in page


def test_solver_figure_is_the_diagnostics(parallel_run: tuple[Path, Any],
                                          parallel_report: Any) -> None:
    run_dir, _ = parallel_run
    report = parallel_report
    diags = _decoded(run_dir / "bag")[DIAGNOSTICS_TYPE]
    fig = report.figures["solver.png"]
    ks = sorted(diags)
    assert list(_artist(fig, "iterations").get_xdata()) == ks
    assert list(_artist(fig, "iterations").get_ydata()) == [diags[k].iterations for k in ks]
    assert _artist(fig, "solve_time").get_ydata() == pytest.approx(
        [1e3 * diags[k].solve_time for k in ks])
    status_ax = _artist(fig, "status").axes
    rows = [t.get_text() for t in status_ax.get_yticklabels()]
    assert rows == ["max_iterations", "optimal"]
    assert [rows[int(y)] for y in _artist(fig, "status").get_ydata()] == [
        "max_iterations" if k == FALLBACK_STEP else "optimal" for k in ks]
    assert list(_artist(fig, "source:fallback").get_xdata()) == [FALLBACK_STEP]


def test_estimation_figure_is_the_diagnostics_and_true_states(tmp_path: Path) -> None:
    """A bag whose diagnostics carry estimates gets the estimation figure: the estimated
    energy and its band, the true energy (the true-state topic), the measured energy and the
    factors, each the bag's numbers at its states' times."""
    run, _ = _make_run(tmp_path, "parallel", estimates=True)
    meta = json.loads((run / "summary.json").read_text())
    meta["disturbed"] = {"plant": {"drag_error": -0.08, "fuel_map_error": 0.05}}
    (run / "summary.json").write_text(json.dumps(meta))
    report = make_report([run], tmp_path / "out")
    fig = report.figures["estimation.png"]
    assert (tmp_path / "out" / "estimation.png").is_file()
    dec = _decoded(run / "bag")
    states, diags = dec[STATE_TYPE], dec[DIAGNOSTICS_TYPE]
    steps = sorted(diags)
    t = np.array([states[k].time for k in steps])
    measured = np.array([states[k].battery_energy for k in sorted(states)]) / 1e6
    est = np.array([diags[k].estimated_battery_energy for k in steps]) / 1e6
    x, y = _artist(fig, "energy:estimated").get_data()
    np.testing.assert_allclose(x, t)
    np.testing.assert_allclose(y, est)
    x, y = _artist(fig, "energy:true").get_data()
    np.testing.assert_allclose(x, t)
    # The true states are the measured ones less the offset (the bag's true-state topic).
    np.testing.assert_allclose(y, np.array([states[k].battery_energy for k in steps]) / 1e6
                               - TRUE_OFFSET_MJ)
    np.testing.assert_allclose(_artist(fig, "energy:measured").get_data()[1], measured)
    for gid, field in (("factor:drag", "drag_factor"), ("factor:fuel_map", "fuel_map_factor")):
        x, y = _artist(fig, gid).get_data()
        np.testing.assert_allclose(x, t)
        np.testing.assert_allclose(y, [getattr(diags[k], field) for k in steps])
    x, y = _artist(fig, "energy_error:estimated").get_data()
    np.testing.assert_allclose(x, t)
    np.testing.assert_allclose(y, ESTIMATE_SLOPE_MJ * np.array(steps) + TRUE_OFFSET_MJ)
    _, y = _artist(fig, "energy_error:measured").get_data()
    np.testing.assert_allclose(y, TRUE_OFFSET_MJ)
    assert _artist(fig, "factor:drag:true").get_ydata()[0] == pytest.approx(0.92)
    assert _artist(fig, "factor:fuel_map:true").get_ydata()[0] == pytest.approx(1.05)
    # The fuel table is the true states' (their energy TRUE_OFFSET_MJ below the measured).
    truth = read_bag(run / "bag", state_topic=names.absolute(names.TRUE_STATE_TOPIC),
                     setpoint_topic=DEFAULT_TOPICS[SETPOINT_TYPE],
                     diagnostics_topic=DEFAULT_TOPICS[DIAGNOSTICS_TYPE])
    scenario = load_scenario("paper", sample_interval_s=DELTA)
    expected = summarise_flight(scenario, truth)
    (row,) = report.table
    assert row["final_soc"] == pytest.approx(
        expected["final_battery_energy_mj"] / scenario.battery.capacity_mj)
    band = _artist(fig, "energy:estimated:band").get_paths()[0].vertices
    std = np.array([diags[k].estimated_battery_energy_std for k in steps]) / 1e6
    assert band[:, 1].min() == pytest.approx(float(np.min(est - std)))
    assert band[:, 1].max() == pytest.approx(float(np.max(est + std)))
    assert "estimation.png" in report.markdown.read_text(encoding="utf-8")


def test_no_estimation_figure_without_estimates(parallel_report: Any) -> None:
    assert "estimation.png" not in parallel_report.figures
    assert all(r.estimates is None for r in parallel_report.runs)


def test_series_bag_draws_p_el_p_c_p_gen(tmp_path: Path) -> None:
    # No summary.json: the architecture from the messages, delta from the states' times.
    run_dir, result = _make_run(tmp_path, "series", summary_json=False)
    run = load_run(run_dir / "bag")
    assert (run.architecture, run.scenario.sample_interval_s) == ("series", DELTA)
    assert run.default_out == run_dir / "report"
    report = make_report([run_dir / "bag"], tmp_path / "out")
    msgs = _decoded(run_dir / "bag")
    states, setpoints = msgs[STATE_TYPE], msgs[SETPOINT_TYPE]
    n = len(result.steps)
    bat = run.scenario.battery
    fig = report.figures["power_split.png"]
    pb = np.array([states[k + 1].battery_power / 1e6 for k in range(n)])
    pgen = np.array([states[k + 1].generator_power / 1e6 for k in range(n)])
    pc = output_power_mw(pb, bat.open_circuit_voltage_v, bat.resistance_ohm)
    assert _stairs(fig, "applied:P_gen")[0] == pytest.approx(pgen)
    assert _stairs(fig, "applied:P_c")[0] == pytest.approx(pc)
    assert _stairs(fig, "applied:P_el")[0] == pytest.approx(pc + pgen)
    # The battery map's inverse gives back what the plant applied.
    assert _stairs(fig, "applied:P_c")[0] == pytest.approx(
        [s.battery_output_power_mw for s in result.steps], abs=1e-9)
    sp_c = [setpoints[k].battery_output_power / 1e6 for k in range(n)]
    sp_gen = [setpoints[k].generator_power / 1e6 for k in range(n)]
    assert _stairs(fig, "setpoint:P_c")[0] == pytest.approx(sp_c)
    assert _stairs(fig, "setpoint:P_el")[0] == pytest.approx(np.add(sp_c, sp_gen))
    labels = {a.get_gid() for ax in fig.axes for a in ax.patches}
    assert not {"applied:P_drv", "applied:P_em", "applied:P_gt"} & labels


def test_missing_states_leave_their_steps_blank(tmp_path: Path) -> None:
    run_dir, result = _make_run(tmp_path, "parallel", skip_states=(0, 3))
    run = load_run(run_dir)
    p_gt = run.applied.values["P_gt"]
    # State 3 ends step 2 and starts step 3: both unknown; state 0 only starts step 0.
    assert np.isnan(p_gt[2]) and not np.isnan(p_gt[3]) and not np.isnan(p_gt[0])
    assert p_gt[[0, 1, 3, 4, 5]] == pytest.approx(
        [result.steps[k].gas_turbine_power_mw for k in (0, 1, 3, 4, 5)])
    low, _ = run.power_bounds_mw
    assert np.isnan(low[[0, 3]]).all() and np.isfinite(low[[1, 2, 4, 5]]).all()
    assert list(run.steps) == [1, 2, 4, 5, 6]
    assert any("2 of 7 states not in the bag (steps 0, 3)" in n for n in run.notes)


def test_several_runs_compare_on_shared_axes(tmp_path: Path,
                                             parallel_run: tuple[Path, Any]) -> None:
    run_dir, _ = parallel_run
    scenario = load_scenario("paper", sample_interval_s=DELTA)
    offline = {s: fly(scenario, s) for s in ("cdcs", "constant_mass")}
    csvs = []
    for strategy, result in offline.items():
        path = tmp_path / f"flight_{strategy}.csv"
        result.write_csv(path)
        csvs.append(path)
    report = make_report([run_dir, *csvs], tmp_path / "cmp")
    fig = report.figures["comparison.png"]
    labels = [run_dir.name, "flight_cdcs", "flight_constant_mass"]
    for what in ("soc", "fuel"):
        lines = [ln for ln in fig.axes[1 if what == "soc" else 2].lines]
        assert [ln.get_gid() for ln in lines] == [f"run:{lb}:{what}" for lb in labels]
    assert len(fig.axes[0].patches) == 3
    assert [r.strategy for r in report.runs] == ["admm", "cdcs", "constant_mass"]
    for row, (strategy, result) in zip(report.table[1:], offline.items(), strict=True):
        # The CSV lacks the final state: rebuilt with the prediction plant's update, exactly.
        assert row["fuel_burnt_kg"] == pytest.approx(result.fuel_kg, rel=1e-12)
        assert row["final_energy_mj"] == pytest.approx(result.final_state.energy_mj, rel=1e-12)
        assert row["min_energy_margin_mj"] == pytest.approx(result.min_energy_margin_mj,
                                                            abs=1e-9)
        fuel_line = _artist(fig, f"run:flight_{strategy}:fuel")
        assert fuel_line.get_ydata()[-1] == pytest.approx(result.fuel_kg, rel=1e-12)
        p_c, _ = _stairs(fig, f"run:flight_{strategy}:P_c")
        assert p_c == pytest.approx([s.battery_output_power_mw for s in result.steps])
    assert report.table[1]["fuel_vs_first_rel"] == pytest.approx(
        offline["cdcs"].fuel_kg / report.table[0]["fuel_burnt_kg"] - 1.0)
    assert len(report.figures) == 3 * 4 + 1


def test_offline_csv_and_json_through_the_cli(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str],
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    made: list[Any] = []

    def recorded(*args: Any, **kwargs: Any) -> Any:
        made.append(make_report(*args, **kwargs))
        return made[-1]

    monkeypatch.setattr(report_module, "make_report", recorded)
    csv_path, json_path = tmp_path / "sim.csv", tmp_path / "sim_series.json"
    assert cli.main(["simulate", "--delta", str(DELTA), "-o", str(csv_path)]) == 0
    assert cli.main(["simulate", "--delta", str(DELTA), "--architecture", "series",
                     "-o", str(json_path)]) == 0
    capsys.readouterr()
    assert cli.main(["report", str(csv_path)]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"report of 1 run -> {tmp_path / 'report'}")
    assert "sim: csv, parallel, admm, 6 steps; fuel" in out
    for name in ("power_split.png", "energy_fuel.png", "solver.png", "margins.png",
                 "report.md", "report.html"):
        assert (tmp_path / "report" / name).stat().st_size > 0
    # What the command drew is the CSV's: its powers per step, its states and solver columns.
    with csv_path.open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    (report,) = made
    figs = report.figures

    def column(name: str) -> list[float]:
        return [float(r[name]) for r in rows]

    times = column("time_s")
    for key, name in (("P_drv", "drive_power_mw"), ("P_em", "motor_power_mw"),
                      ("P_gt", "gas_turbine_power_mw")):
        values, edges = _stairs(figs["power_split.png"], f"applied:{key}")
        assert values.tolist() == column(name)
        assert edges.tolist() == [*times, times[-1] + DELTA]
    energy = _artist(figs["energy_fuel.png"], "energy").get_ydata()
    assert list(energy[:-1]) == column("energy_mj")
    assert energy[-1] == pytest.approx(
        column("energy_mj")[-1] - DELTA * column("battery_power_mw")[-1], rel=1e-12)
    assert list(_artist(figs["solver.png"], "iterations").get_ydata()) == [
        int(r["iterations"]) for r in rows]
    pb, _ = _stairs(figs["margins.png"], "applied:P_b")
    assert pb.tolist() == column("battery_power_mw")
    run = load_run(json_path)
    doc = json.loads(json_path.read_text())
    assert run.architecture == "series" and run.kind == "json"
    assert run.summary["fuel_burnt_kg"] == pytest.approx(doc["summary"]["fuel_burnt_kg"])
    assert run.energy_mj[-1] == doc["summary"]["final_energy_mj"]


def test_an_amended_offline_flight_is_drawn_on_its_amended_plan(tmp_path: Path) -> None:
    """``simulate --amend`` JSON: the report flies the plan its summary's changes make (a hold
    makes it a step longer), draws that plan's profile and marks the revision."""
    amendments, json_path = tmp_path / "amend.yaml", tmp_path / "amended.json"
    amendments.write_text("- {at_s: 1200, hold_s: 600}\n", encoding="utf-8")
    assert cli.main(["simulate", "--delta", str(DELTA), "--amend", str(amendments),
                     "-o", str(json_path)]) == 0
    summary = json.loads(json_path.read_text())["summary"]
    assert summary["plan_changes"] == [{"kind": "hold", "start_s": 1200.0, "value": 600.0,
                                        "rate": 0.0}]
    run = load_run(json_path)
    plan = run.scenario.flight_plan
    assert plan.revision == 1 and plan.duration_s == 4200.0
    assert run.steps.tolist() == list(range(8))  # 7 steps flown and the final state
    assert [(m.revision, m.step) for m in run.revisions] == [(1, 2)]
    assert run.altitude_m.tolist() == FlightProfile(plan).altitude_m(run.time_s).tolist()
    # Level from 1200 s to 1800 s at the altitude of 1200 s.
    assert run.altitude_m[2] == run.altitude_m[3]
    doc = json.loads(json_path.read_text())
    doc["summary"]["plan_changes"] = [{"kind": "hold", "start_s": 1200.0}]
    json_path.write_text(json.dumps(doc), encoding="utf-8")
    with pytest.raises(ReportError, match="summary.plan_changes: not a flown plan's changes"):
        load_run(json_path)


@pytest.mark.parametrize("kind", ["missing", "empty_dir", "text_file", "not_a_bag"])
def test_bad_path_is_one_line_exit_2(tmp_path: Path, kind: str,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / kind
    if kind == "empty_dir":
        path.mkdir()
    elif kind == "text_file":
        path = tmp_path / "notes.txt"
        path.write_text("hello")
    elif kind == "not_a_bag":
        path.mkdir()
        (path / "metadata.yaml").write_text("nothing: here\n")
    assert cli.main(["report", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"hybrid-em: {path}")
    with pytest.raises(ReportError):
        load_run(path)


def test_truncated_csv_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "sim.csv"
    fly(load_scenario("paper", sample_interval_s=DELTA), "admm").write_csv(path)
    assert math.isfinite(load_run(path).summary["fuel_burnt_kg"])
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:-1]) + "\n")  # one step short of the mission
    with pytest.raises(ReportError, match="5 steps, but the scenario"):
        load_run(path)
