"""The hybrid-em command line: exit codes, one-line errors, and the result schema."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from hybrid_em import cli
from hybrid_em.mission import Mission
from hybrid_em.params import load_scenario
from hybrid_em.problem_format import dumps, program_from_json, program_to_json
from hybrid_em.solvers.oracle import solve_oracle

SRC = Path(__file__).resolve().parents[1] / "src"
RESULT_KEYS = {"format", "solver", "status", "message", "fuel_kg", "battery_power_mw",
               "fuel_rate_kg_s", "mass_kg", "energy_mj", "gas_turbine_power_mw",
               "motor_power_mw", "iterations", "primal_residual", "dual_residual",
               "solve_time_s", "backend_time_s", "lower_bound_kg", "duality_gap_kg",
               "setup_time_s", "penalty_updates", "best_iteration", "load_time_s"}


def run_cli(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    """``python -m hybrid_em.cli`` in a fresh interpreter, as a user would run it."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(SRC), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return subprocess.run([sys.executable, "-m", "hybrid_em.cli", *args], input=stdin,
                          capture_output=True, text=True, env=env, timeout=120, check=False)


def assert_bad_input(proc: subprocess.CompletedProcess[str], *words: str) -> None:
    assert proc.returncode == 2, proc.stderr
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for w in words:
        assert w in lines[0], lines[0]


@pytest.fixture(scope="module")
def parallel_doc() -> dict[str, Any]:
    return program_to_json(Mission(load_scenario("paper")).program)


@pytest.fixture()
def problem_file(tmp_path: Path, parallel_doc: dict[str, Any]) -> Path:
    path = tmp_path / "problem.json"
    path.write_text(dumps(parallel_doc), encoding="utf-8")
    return path


# ------------------------------------------------------------------------- subprocess


def test_problem_then_solve_oracle_end_to_end(tmp_path: Path) -> None:
    made = run_cli("problem", "--params", "paper", "--architecture", "series")
    assert made.returncode == 0, made.stderr
    program = program_from_json(json.loads(made.stdout))
    assert program.architecture == "series" and program.horizon == 60
    path = tmp_path / "series.json"
    path.write_text(made.stdout, encoding="utf-8")
    solved = run_cli("solve", "--solver", "oracle", str(path))
    assert solved.returncode == 0, solved.stderr
    doc = json.loads(solved.stdout)
    assert set(doc) == RESULT_KEYS | {"generator_power_mw", "electrical_power_mw"}
    assert doc["format"] == "hybrid-em/result-v1"
    assert doc["status"] == "optimal"
    assert all(len(doc[k]) == 60 for k in ("battery_power_mw", "mass_kg", "energy_mj"))
    assert doc["fuel_kg"] == pytest.approx(solve_oracle(program).fuel_kg, rel=1e-6)


def test_solve_reads_stdin(parallel_doc: dict[str, Any]) -> None:
    proc = run_cli("solve", "--solver", "oracle", "-", stdin=dumps(parallel_doc))
    assert proc.returncode == 0, proc.stderr
    assert set(json.loads(proc.stdout)) == RESULT_KEYS


@pytest.mark.parametrize(("edit", "words"), [
    (lambda d: d.update(initial_mass_kg=-1.0), ("initial_mass_kg", "> 0")),
    (lambda d: d.update(energy_bounds_mj=[1487.5, 350.0]), ("energy_bounds_mj", "lower bound")),
    (lambda d: d["drive_power"].update(eta0_mw=d["drive_power"]["eta0_mw"][:-2]),
     ("drive_power.eta0_mw", "length")),
    (lambda d: d["drive_power"]["eta1_mw_per_kg"].__setitem__(2, float("nan")),
     ("drive_power.eta1_mw_per_kg[2]", "finite")),
    (lambda d: d.update(architecture="tandem"), ("architecture", "must be one of")),
    (lambda d: d.update(extra=1), ("extra", "unknown key")),
])
def test_bad_problem_exits_2_with_one_line(tmp_path: Path, parallel_doc: dict[str, Any],
                                           edit: Any, words: tuple[str, ...]) -> None:
    doc = json.loads(json.dumps(parallel_doc))
    edit(doc)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc), encoding="utf-8")  # json.dumps writes NaN as Python does
    assert_bad_input(run_cli("solve", "--solver", "oracle", str(path)), *words)


def test_unreadable_input_exits_2(tmp_path: Path) -> None:
    assert_bad_input(run_cli("solve", "--solver", "oracle", str(tmp_path / "nope.json")),
                     "file not found")
    broken = tmp_path / "broken.json"
    broken.write_text("{not json", encoding="utf-8")
    assert_bad_input(run_cli("solve", "--solver", "oracle", str(broken)), "not valid JSON")


def test_usage_errors_exit_2() -> None:
    assert_bad_input(run_cli("solve", "--solver", "simplex", "x.json"), "--solver")
    assert_bad_input(run_cli(), "command")
    assert_bad_input(run_cli("problem", "--params", "nonexistent"), "--params")


# ------------------------------------------------------------------------- in process


def test_simulate_writes_the_time_series(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    from hybrid_em.studies import closed_loop

    # As in a fresh process: nothing loaded yet.
    monkeypatch.setattr(closed_loop, "_LOADED", set())
    out = tmp_path / "flight.csv"
    assert cli.main(["simulate", "--strategy", "cdcs", "--delta", "300", "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "fuel burnt:" in printed
    rows = out.read_text(encoding="utf-8").strip().splitlines()
    assert rows[0].startswith("step,time_s,mass_kg,energy_mj")
    assert len(rows) == 1 + 12
    as_json = tmp_path / "flight.json"
    assert cli.main(["simulate", "--delta", "300", "-o", str(as_json)]) == 0
    doc = json.loads(as_json.read_text(encoding="utf-8"))
    assert doc["summary"]["strategy"] == "admm" and len(doc["steps"]) == 12
    # The kernel is loaded before the first step, apart from the steps' solve times.
    assert doc["summary"]["solver_load_s"] > 0.0
    fuel = float(printed.split("fuel burnt:")[1].split("kg")[0])
    assert fuel > 0
    assert cli.main(["simulate", "-o", str(tmp_path / "x.txt"), "--delta", "600"]) == 2


def test_table2_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "table2.json"
    assert cli.main(["table2", "--params", "paper", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "variable mass" in text and "2115" in text
    doc = json.loads(out.read_text(encoding="utf-8"))
    for arch in ("parallel", "series"):
        assert set(doc[arch]) == {"cdcs", "constant_mass", "variable_mass"}
        assert doc[arch]["variable_mass"] < doc[arch]["constant_mass"] < doc[arch]["cdcs"]
    assert doc["conventional"] > doc["parallel"]["cdcs"]


def test_solve_nlp_from_problem_json(problem_file: Path, parallel_doc: dict[str, Any],
                                     capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["solve", "--solver", "nlp", str(problem_file)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["solver"] == "nlp-ipopt" and doc["status"] == "optimal"
    assert "eq. (26)" in doc["message"]
    oracle = solve_oracle(program_from_json(parallel_doc))
    assert doc["fuel_kg"] == pytest.approx(oracle.fuel_kg, rel=1e-6)


def test_admm_missing_is_a_clear_error(problem_file: Path, monkeypatch: pytest.MonkeyPatch,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    # the import now raises ImportError
    monkeypatch.setitem(sys.modules, "hybrid_em.solvers.admm", None)
    assert cli.main(["solve", "--solver", "admm", str(problem_file)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "admm" in err and "--solver oracle" in err


def test_admm_when_present(problem_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("hybrid_em.solvers.admm")
    code = cli.main(["solve", str(problem_file)])  # admm is the default solver
    out = capsys.readouterr().out
    assert code in (0, 1)
    doc = json.loads(out)
    assert set(doc) == RESULT_KEYS


@pytest.mark.parametrize("solver", ["oracle", "admm"])
def test_solve_reports_load_and_solve_times(problem_file: Path, solver: str,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    """load_time_s (imports, kernel, problem) apart from solve_time_s; no threshold on either."""
    if solver == "admm":
        pytest.importorskip("hybrid_em.solvers.admm")
    assert cli.main(["solve", "--solver", solver, str(problem_file)]) in (0, 1)
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) == RESULT_KEYS
    for key in ("load_time_s", "solve_time_s"):
        assert isinstance(doc[key], float) and doc[key] >= 0, key
    for key in ("backend_time_s", "lower_bound_kg", "duality_gap_kg"):
        assert doc[key] is None or isinstance(doc[key], float), key
    if solver == "oracle":
        assert isinstance(doc["backend_time_s"], float) and doc["backend_time_s"] >= 0
        assert doc["lower_bound_kg"] is None and doc["duality_gap_kg"] is None
        assert doc["setup_time_s"] is None and doc["penalty_updates"] == 0
    else:  # ADMM's set-up is part of its solve time, its best plan from an iteration it ran
        assert 0 <= doc["setup_time_s"] <= doc["solve_time_s"]
        assert 0 <= doc["best_iteration"] <= doc["iterations"]


def test_problem_options(capsys: pytest.CaptureFixture[str]) -> None:
    code = cli.main(["problem", "--params", "authors-code", "--delta", "120", "--step", "4",
                     "--mass-kg", "41000", "--energy-mj", "1200"])
    assert code == 0
    program = program_from_json(json.loads(capsys.readouterr().out))
    assert program.sample_interval_s == 120.0
    assert program.horizon == 30 - 4
    assert (program.initial_mass_kg, program.initial_energy_mj) == (41000.0, 1200.0)


def test_problem_step_out_of_range(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["problem", "--step", "60"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--step" in err and len(err.splitlines()) == 1


def test_unsolved_exit_1(tmp_path: Path, parallel_doc: dict[str, Any],
                         capsys: pytest.CaptureFixture[str]) -> None:
    """A well-formed instance whose energy window cannot be kept: a result, exit status 1."""
    doc = json.loads(json.dumps(parallel_doc))
    doc["initial_energy_mj"] = 100.0  # below E_low, and the battery cannot recharge
    path = tmp_path / "infeasible.json"
    path.write_text(dumps(doc), encoding="utf-8")
    assert cli.main(["solve", "--solver", "oracle", str(path)]) == 1
    assert json.loads(capsys.readouterr().out)["status"] == "infeasible"


def test_inaccurate_exit_4_with_the_result(problem_file: Path,
                                           capsys: pytest.CaptureFixture[str],
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """A feasible plan of unproven accuracy is written, with its own non-zero status."""
    import dataclasses

    from hybrid_em.result import SolverStatus
    from hybrid_em.solvers import oracle

    def unproven(program: Any) -> Any:
        result = solve_oracle(program)
        return dataclasses.replace(result, status=SolverStatus.INACCURATE)

    monkeypatch.setattr(oracle, "solve_oracle", unproven)
    assert cli.main(["solve", "--solver", "oracle", str(problem_file)]) == cli.EXIT_INACCURATE
    out = json.loads(capsys.readouterr().out)
    assert out["status"] == "inaccurate" and out["fuel_kg"] > 0


def test_iteration_limit_is_never_exit_0(problem_file: Path, monkeypatch: pytest.MonkeyPatch,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    """ADMM stopped by its iteration limit: exit 1 (no usable plan) or 4 (a feasible plan of
    unproven accuracy) as its status says, and the result JSON is still written."""
    import dataclasses

    from hybrid_em.solvers import admm

    settings = dataclasses.replace(admm.DEFAULT_SETTINGS, max_iterations=3, eps_gap=0.0)
    monkeypatch.setattr(cli, "_load_solver",
                        lambda name: lambda program: admm.solve_admm(program, settings))
    code = cli.main(["solve", str(problem_file)])
    status = json.loads(capsys.readouterr().out)["status"]
    assert status in ("max_iterations", "inaccurate")
    assert code == (cli.EXIT_UNSOLVED if status == "max_iterations" else cli.EXIT_INACCURATE)


def test_limits_exit_2(problem_file: Path, parallel_doc: dict[str, Any], tmp_path: Path) -> None:
    assert_bad_input(run_cli("solve", "--solver", "oracle", "--max-horizon", "50",
                             str(problem_file)), "drive_power", "limit of 50 steps")
    assert_bad_input(run_cli("solve", "--max-bytes", "100", str(problem_file)),
                     "larger than the limit of 100 bytes")
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000, encoding="utf-8")
    assert_bad_input(run_cli("solve", str(deep)), "nested too deeply")
    huge = json.loads(json.dumps(parallel_doc))
    huge["initial_mass_kg"] = 1e300
    path = tmp_path / "huge.json"
    path.write_text(json.dumps(huge), encoding="utf-8")
    proc = run_cli("solve", str(path))
    assert_bad_input(proc, "initial_mass_kg", "physical range")
    assert "Warning" not in proc.stderr
