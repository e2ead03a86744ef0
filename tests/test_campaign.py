"""Campaigns: grids, failures recorded, resume without re-running finished cases (after an
interrupt and after the driver is killed), and the same results serially, on a process pool and
on a loopback Dask LocalCluster."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from hybrid_em.cli import main
from hybrid_em.studies import figures
from hybrid_em.studies.campaign import (
    LOG_NAME,
    CampaignError,
    CampaignSettings,
    grid_cases,
    local_cluster,
    make_case,
    read_record,
    run_campaign,
)
from hybrid_em.studies.cases import run_case

SERIAL = CampaignSettings(scheduler="serial", progress=False)
TIMING = ("solve_time_s", "backend_time_s", "elapsed_s", "worker_pid")


def _grid(**extra: Any) -> dict[str, Any]:
    doc = {"name": "small", "params": "paper", "architecture": ["parallel", "series"],
           "strategy": "admm", "delta": 600.0,
           "grid": {"battery.mass_kg": [1000.0, 2000.0], "battery.resistance_ohm": [0.035]}}
    doc.update(extra)
    return doc


def _log_lines(out: Path, kind: str) -> Counter:
    lines = (out / LOG_NAME).read_text(encoding="utf-8").splitlines()
    return Counter(line.split("\t")[1] for line in lines if line.startswith(kind + "\t"))


def _without_timing(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _without_timing(v) for k, v in obj.items() if k not in TIMING}
    if isinstance(obj, list):
        return [_without_timing(v) for v in obj]
    return obj


def _results(report: Any) -> dict[str, Any]:
    return {k: _without_timing(r["result"]) for k, r in report.records.items()}


def wait_until(predicate: Any, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.05)


def test_grid_is_the_product_of_its_lists() -> None:
    cases = grid_cases(_grid())
    assert len(cases) == 4 and len({c.key for c in cases}) == 4
    specs = [(c.spec["architecture"], c.spec["set"]["battery.mass_kg"]) for c in cases]
    assert specs == [("parallel", 1000.0), ("parallel", 2000.0), ("series", 1000.0),
                     ("series", 2000.0)]
    assert cases[0].spec["label"] == {"battery.mass_kg": 1000.0, "battery.resistance_ohm": 0.035}
    # the key is the content's: the same spec, the same key
    assert make_case(cases[0].spec, "x").key.split("-")[-1] == cases[0].key.split("-")[-1]


@pytest.mark.parametrize("doc,match", [
    ({"grid": {"a": [1]}, "colour": 1}, "colour: unknown grid key"),
    ({"strategy": "magic"}, "strategy='magic'"),
    ({"mode": "sideways"}, "mode='sideways'"),
    ({"grid": {"battery.mass_kg": []}}, "grid.battery.mass_kg: needs at least one value"),
])
def test_bad_grids_are_rejected_naming_the_key(doc: dict, match: str) -> None:
    with pytest.raises(CampaignError, match=match):
        grid_cases(doc)


def test_bad_settings_are_rejected() -> None:
    with pytest.raises(CampaignError, match="scheduler='udp://x'"):
        CampaignSettings(scheduler="udp://x")
    with pytest.raises(CampaignError, match="workers=0"):
        CampaignSettings(workers=0)


def test_a_failing_case_is_recorded_and_the_campaign_goes_on(tmp_path: Path) -> None:
    cases = grid_cases(_grid(architecture="parallel",
                             grid={"battery.mass_kg": [1000.0, -5.0, 2000.0]}))
    report = run_campaign(cases, tmp_path, SERIAL)
    assert report.ran == 3 and report.failed == 1
    bad = report.records[cases[1].key]
    assert bad["status"] == "error" and "battery.mass_kg=-5.0" in bad["error"]
    assert "Traceback" in bad["traceback"]
    on_disk = read_record(tmp_path / "cases" / f"{cases[1].key}.json")
    assert on_disk is not None and on_disk["error"] == bad["error"]
    assert report.result(cases[0].key)["fuel_kg"] > 0
    assert report.result(cases[2].key)["fuel_kg"] > 0
    # a rerun skips all three (the failure stays recorded) unless asked to retry it
    again = run_campaign(cases, tmp_path, SERIAL)
    assert (again.ran, again.skipped, again.failed) == (0, 3, 1)
    retry = run_campaign(cases, tmp_path, CampaignSettings(scheduler="serial", progress=False,
                                                           retry_failed=True))
    assert (retry.ran, retry.skipped) == (1, 2)
    assert _log_lines(tmp_path, "start") == Counter(
        {cases[0].key: 1, cases[1].key: 2, cases[2].key: 1})


class InterruptAfter:
    """A runner that behaves like run_case for ``k`` cases, then is interrupted (Ctrl-C)."""

    def __init__(self, k: int) -> None:
        self.k = k
        self.calls = 0

    def __call__(self, spec: Mapping[str, Any]) -> dict[str, Any]:
        self.calls += 1
        if self.calls > self.k:
            raise KeyboardInterrupt
        return run_case(spec)


def test_interrupted_campaign_resumes_without_rerunning_finished_cases(tmp_path: Path) -> None:
    cases = grid_cases(_grid(grid={"battery.mass_kg": [800.0, 1200.0, 1600.0]}))
    assert len(cases) == 6
    with pytest.raises(KeyboardInterrupt):
        run_campaign(cases, tmp_path, SERIAL, runner=InterruptAfter(2))
    finished = sorted(p.stem for p in (tmp_path / "cases").glob("*.json"))
    assert finished == sorted(c.key for c in cases[:2])
    report = run_campaign(cases, tmp_path, SERIAL)
    assert (report.ran, report.skipped, report.failed) == (4, 2, 0)
    ends = _log_lines(tmp_path, "end")
    assert ends == Counter({c.key: 1 for c in cases})  # every case finished exactly once
    starts = _log_lines(tmp_path, "start")
    assert all(starts[k] == 1 for k in finished)
    assert starts[cases[2].key] == 2  # the one interrupted mid-run, and only it, ran again


@pytest.mark.slow
def test_killed_campaign_resumes_without_rerunning_finished_cases(tmp_path: Path) -> None:
    """The driver (and its pool) killed by PID midway; the restart runs only what was left."""
    grid = tmp_path / "grid.yaml"
    masses = [600.0 + 100.0 * i for i in range(12)]
    grid.write_text(yaml.safe_dump(_grid(architecture="parallel", delta=60.0,
                                         mode="closed_loop", grid={"battery.mass_kg": masses})))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "hybrid_em.cli", "campaign", str(grid), "--out", str(out),
           "--workers", "1", "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        wait_until(lambda: len(list((out / "cases").glob("*.json"))) >= 3, 240,
                   "three finished cases")
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the driver's own session: it and its workers
        proc.wait(timeout=30)
    before = {p.stem for p in (out / "cases").glob("*.json")}
    assert 3 <= len(before) < len(masses), "the campaign was not interrupted midway"
    assert main(["campaign", str(grid), "--out", str(out), "--scheduler", "serial",
                 "--no-progress"]) == 0
    after = {p.stem for p in (out / "cases").glob("*.json")}
    assert len(after) == len(masses)
    starts, ends = _log_lines(out, "start"), _log_lines(out, "end")
    assert all(starts[k] == 1 and ends[k] == 1 for k in before)
    assert all(ends[k] >= 1 for k in after)
    assert (out / "table.csv").read_text().count("\n") == len(masses) + 1


def test_process_pool_equals_the_serial_run(tmp_path: Path) -> None:
    cases = grid_cases(_grid())
    serial = run_campaign(cases, tmp_path / "serial", SERIAL)
    pool = run_campaign(cases, tmp_path / "pool",
                        CampaignSettings(scheduler="process", workers=2, progress=False))
    assert pool.ran == 4 and pool.failed == 0
    assert _results(pool) == _results(serial)
    assert len({r["worker_pid"] for r in pool.records.values()} - {os.getpid()}) >= 1


@pytest.mark.slow
def test_dask_local_cluster_is_loopback_and_equals_the_serial_run(tmp_path: Path) -> None:
    cases = grid_cases(_grid(strategy=["admm", "oracle"]))
    serial = run_campaign(cases, tmp_path / "serial", SERIAL)
    dask = run_campaign(cases, tmp_path / "dask",
                        CampaignSettings(scheduler="local", workers=2, progress=False))
    assert dask.ran == 8 and dask.failed == 0
    assert _results(dask) == _results(serial)
    # the workers ran the cases (their own processes) and logged each once
    assert os.getpid() not in {r["worker_pid"] for r in dask.records.values()}
    assert _log_lines(tmp_path / "dask", "end") == Counter({c.key: 1 for c in cases})
    # a running scheduler by address (here our own loopback cluster): the same results
    cluster = local_cluster(1)
    try:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        workers = cluster.scheduler_info["workers"]
        assert workers and all(addr.startswith("tcp://127.0.0.1:") for addr in workers)
        assert "127.0.0.1" in cluster.dashboard_link
        remote = run_campaign(cases[:3], tmp_path / "remote",
                              CampaignSettings(scheduler=address, progress=False))
    finally:
        cluster.close()
    assert remote.ran == 3
    assert _results(remote) == {k: v for k, v in _results(serial).items()
                                if k in {c.key for c in cases[:3]}}
    assert not (tmp_path / "remote" / LOG_NAME).exists()  # remote workers log nothing here


def test_cli_campaign_writes_its_table_and_reports_failures(tmp_path: Path,
                                                            capsys: pytest.CaptureFixture,
                                                            monkeypatch: pytest.MonkeyPatch
                                                            ) -> None:
    drawn: list[Any] = []
    grid_figure = figures.grid_figure

    def recorded(*args: Any, **kwargs: Any) -> Any:
        drawn.append(grid_figure(*args, **kwargs))
        return drawn[-1]

    monkeypatch.setattr(figures, "grid_figure", recorded)
    grid = tmp_path / "g.yaml"
    grid.write_text(yaml.safe_dump(_grid(architecture="parallel",
                                         grid={"battery.mass_kg": [1000.0, -1.0]})))
    rc = main(["campaign", str(grid), "--out", str(tmp_path / "o"), "--scheduler", "serial",
               "--no-progress"])
    assert rc == 1  # one case failed; the other's row is in the table all the same
    with (tmp_path / "o" / "table.csv").open(encoding="utf-8") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 2 and table[1]["error"] and not table[0]["error"]
    assert "battery.mass_kg=-1.0" in table[1]["error"]
    # The figure written is the table's: fuel against the grid's key, the failed case a gap.
    (fig,) = drawn
    (line,) = fig.axes[0].get_lines()
    np.testing.assert_array_equal(line.get_xdata(), [float(r["battery.mass_kg"]) for r in table])
    np.testing.assert_array_equal(line.get_ydata(), [float(table[0]["fuel_kg"]), np.nan])
    assert (tmp_path / "o" / "small.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "2 cases (2 run now, 0 already done, 1 failed)" in capsys.readouterr().out


def test_cli_rejects_a_bad_scheduler(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    rc = main(["study", "beta0", "--quick", "--out", str(tmp_path), "--scheduler", "ftp://x"])
    assert rc == 2
    assert "scheduler='ftp://x'" in capsys.readouterr().err
