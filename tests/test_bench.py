"""Smoke test of ``hybrid-em bench --quick``: the document's shape, never a timing."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import pytest

from hybrid_em import cli
from hybrid_em.studies import bench

pytest.importorskip("hybrid_em.solvers.admm")


def test_quick_bench_writes_the_figures(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sub" / "bench.json"
    assert cli.main(["bench", "--quick", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "CVXPY+Clarabel" in printed and "ECOS" in printed and "warm MPC" in printed
    doc = json.loads(out.read_text(encoding="utf-8"))
    assert doc["format"] == bench.BENCH_FORMAT
    assert set(doc) == {"format", "config", "platform", "compile_time_s", "kernel",
                        "instances", "exponents", "mpc"}
    assert doc["kernel"] == "compiled ahead of time"  # make builds it
    assert doc["config"]["sizes"] == [60] and doc["config"]["repeat"] == 1
    assert {(d["architecture"], d["n"]) for d in doc["instances"]} == {("parallel", 60),
                                                                       ("series", 60)}
    for d in doc["instances"]:
        assert set(d["solvers"]) == {"admm", "oracle", "ecos", "nlp"}
        for name, s in d["solvers"].items():
            assert math.isfinite(s["fuel_rel_error"]), (name, s)
            assert s["max_violation"] is not None and s["time_s"]["median"] is not None
        assert set(d["solvers"]["admm"]) >= {"iterations", "time_per_iteration_s",
                                             "duality_gap_rel", "lower_bound_kg"}
        own = {key: d["solvers"][key]["backend_time_s"]["median"] for key in ("oracle", "ecos")}
        assert None not in own.values()
        # The peer is the faster interior-point solver, by its own time.
        assert d["peer"]["name"] == ("clarabel" if own["oracle"] <= own["ecos"] else "ecos")
        assert d["peer"]["time_s"] == min(own.values())
        assert d["peer"]["admm_speedup"] == pytest.approx(
            min(own.values()) / d["solvers"]["admm"]["time_s"]["median"])
    assert set(doc["exponents"]) == {"parallel", "series"}  # one size: no slope to fit
    assert {(m["architecture"], m["delta_s"]) for m in doc["mpc"]} == {
        (a, d) for a in ("parallel", "series") for d in (60.0, 10.0)}
    for m in doc["mpc"]:
        assert m["steps_flown"] == 5 and len(m["steps"]) == 5
        assert m["first_step"]["admm_time_s"] is not None
        assert set(m["warm"]) >= {"admm_time_s", "clarabel_time_s", "admm_over_clarabel_mean",
                                  "ecos_time_s", "admm_over_ecos_mean", "admm_over_peer_mean"}
        w = m["warm"]
        if w["steps"]:
            assert w["admm_over_peer_mean"] == pytest.approx(
                max(w["admm_over_clarabel_mean"], w["admm_over_ecos_mean"]))
        assert all(s["ecos_status"] and s["ecos_time_s"] for s in m["steps"])
        assert set(m["warm"]["admm_time_s"]) == {"mean", "median", "max"}
        assert set(m["warm"]) >= {"certified_at_start", "mpc_step_time_s",
                                  "skipped_below_floor"}
        assert m["warm"]["mpc_step_time_s"]["mean"] is not None
        assert all(isinstance(s["measured_below_floor"], bool) for s in m["steps"])


def test_exponent_fit() -> None:
    assert bench._slope([60, 360, 3600], [1.0, 6.0, 60.0]) == pytest.approx(1.0)
    assert bench._slope([60], [1.0]) is None
    assert bench._slope([60, 360], [1.0, None]) is None


def test_bad_options_are_usage_errors(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["bench", "--sizes", "0"]) == 2
    assert cli.main(["bench", "--repeat", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "--sizes" in err[0] and "--repeat" in err[1]
    with pytest.raises(bench.BenchError, match="architectures"):
        bench.BenchConfig(architectures=("tandem",))


def test_clarabel_inside_or_after_the_loop_sees_the_same_steps() -> None:
    """The closed loop is the controller's alone either way (Clarabel does not feed it), so
    solving Clarabel after the flight or inside the loop compares the same step programs."""
    config = bench.BenchConfig(sizes=(60,), architectures=("series",), nlp=False,
                               mpc_deltas_s=(60.0,), mpc_steps=4)
    after = bench.bench_mpc(config, "series", 60.0)
    inside = bench.bench_mpc(replace(config, mpc_interleaved=True), "series", 60.0)
    assert (after["interleaved"], inside["interleaved"]) == (False, True)
    keys = ("step", "horizon", "warm_started", "admm_status", "admm_iterations",
            "oracle_status", "fuel_rel_diff")
    assert [{k: s[k] for k in keys} for s in after["steps"]] == \
        [{k: s[k] for k in keys} for s in inside["steps"]]
    assert after["fuel_kg"] == inside["fuel_kg"]
