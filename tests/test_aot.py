"""hybrid_em.aot: the kernel compiled ahead of time, what it exports, when it is used, and that
it computes what numba's jit of the same kernels computes."""

from __future__ import annotations

import importlib
import multiprocessing
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hybrid_em import aot
from hybrid_em.jit import Kernel
from hybrid_em.mission import Mission
from hybrid_em.params import Scenario
from hybrid_em.solvers.admm import AdmmSettings, solve_admm_with_state
from hybrid_em.studies.instances import random_program

SRC = Path(aot.__file__).resolve().parent.parent
BUILD_HINT = "the kernel compiled ahead of time is not current: run `make kernel`"


def _kernels() -> list[tuple[str, Kernel]]:
    found = []
    for _, module, function, _, _ in aot.ENTRY_POINTS:
        k = getattr(importlib.import_module(f"hybrid_em.{module}"), function)
        assert isinstance(k, Kernel), f"{module}.{function} is not a kernel"
        found.append((aot.export_name(module, function), k))
    return found


def test_the_modules_are_current_and_export_every_entry_point() -> None:
    assert aot.loaded() is not None, BUILD_HINT
    parts = {aot.export_name(e[1], e[2]): e[0] for e in aot.ENTRY_POINTS}
    for name, k in _kernels():
        module = importlib.import_module(f"hybrid_em.{aot.module_name(parts[name])}")
        assert callable(getattr(module, name, None)), f"{name} not exported"
        assert name.endswith("__" + k.py_func.__name__)
        assert aot.export_of(k.py_func) is not None
    # The parts share no compiled function: each module exports only its own part's.
    for part in aot.PARTS:
        module = importlib.import_module(f"hybrid_em.{aot.module_name(part)}")
        own = {n for n, p in parts.items() if p == part}
        assert {n for n in dir(module) if n in parts} == own


def test_every_kernel_python_calls_is_an_entry_point() -> None:
    """The compiled functions the core calls from Python code (not from compiled code) are
    exported: a process that solves, plans and steps the MPC imports no numba (the test
    below); the plant's kernels are used by the offline studies, through numba."""
    code = (
        "import sys\n"
        "from hybrid_em.mission import Mission\n"
        "from hybrid_em.mpc import MpcSettings, ShrinkingHorizonMPC\n"
        "from hybrid_em.params import Scenario\n"
        "from hybrid_em.solvers.admm import compile_kernel\n"
        "from hybrid_em.solvers.plan import repair_battery_plan\n"
        "compile_kernel()\n"
        "mission = Mission(Scenario(sample_interval_s=300.0))\n"
        "mpc = ShrinkingHorizonMPC(mission, MpcSettings())\n"
        "p = mission.program\n"
        "m, e = p.initial_mass_kg, p.initial_energy_mj\n"
        "for k in range(4):\n"
        "    r = mpc.step(k, m, e).result\n"
        "    assert r.status.name in ('OPTIMAL', 'TRIVIAL'), r.message\n"
        "    m, e = float(r.mass_kg[1]), float(r.energy_mj[0])\n"
        "repair_battery_plan(p, p.bounds.battery_power_low_mw.copy())\n"
        "print('numba' in sys.modules)\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH",
                                                                                   "")]))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=300, check=False)
    assert out.returncode == 0, out.stderr
    assert aot.is_current(), BUILD_HINT
    assert out.stdout.strip().splitlines()[-1] == "False", "numba was imported"


@pytest.fixture
def through_jit() -> Iterator[None]:
    """Every entry point bound to numba's jit for the test, the exports after it."""
    bound = [(k, k._target) for _, k in _kernels()]
    for k, _ in bound:
        k._target = k.jitted()
    yield
    for k, target in bound:
        k._target = target


def _solves(programs: list) -> list[tuple]:
    rows = []
    for p in programs:
        for settings in (AdmmSettings(), AdmmSettings(dual_passes=0)):
            out = solve_admm_with_state(p, settings)
            r = out.result
            rows.append((r.status, r.iterations, r.fuel_kg, r.lower_bound_kg,
                         np.asarray(r.battery_power_mw).copy()))
            if out.state is not None and p.horizon > 2:
                tail = p.tail(1, p.initial_mass_kg - 1.0, p.initial_energy_mj - 0.5)
                w = solve_admm_with_state(tail, settings, warm_start=out.state.shifted(1)).result
                rows.append((w.status, w.iterations, w.fuel_kg, w.lower_bound_kg,
                             np.asarray(w.battery_power_mw).copy()))
    return rows


def _instances() -> list:
    rng = np.random.default_rng(20261221)
    programs = [random_program(rng, architecture=("parallel", "series")[i % 2])
                for i in range(12)]
    return programs + [Mission(Scenario(sample_interval_s=60.0)).program]


def _compare(exported: list[tuple], jitted: list[tuple]) -> None:
    assert len(exported) == len(jitted)
    for i, (a, b) in enumerate(zip(exported, jitted, strict=True)):
        assert a[:2] == b[:2], f"solve {i}: status/iterations {a[:2]} (export) vs {b[:2]} (jit)"
        assert a[2] == pytest.approx(b[2], rel=1e-12, abs=1e-12), f"solve {i}: fuel"
        assert a[3] == pytest.approx(b[3], rel=1e-12, abs=1e-12), f"solve {i}: bound"
        np.testing.assert_allclose(a[4], b[4], rtol=1e-10, atol=1e-12, err_msg=f"solve {i}")


def test_exports_compute_what_numbas_jit_computes(request: pytest.FixtureRequest) -> None:
    """Cold (the dual's search), iterations alone and warm steps on random missions of both
    architectures: the same statuses, iterations, fuel, bounds and plans."""
    assert aot.loaded() is not None, BUILD_HINT
    programs = _instances()
    exported = _solves(programs)
    request.getfixturevalue("through_jit")
    _compare(exported, _solves(programs))


def test_a_checked_export_names_the_argument_that_does_not_fit(
        monkeypatch: pytest.MonkeyPatch) -> None:
    assert aot.loaded() is not None, BUILD_HINT
    from hybrid_em.solvers.plan_kernel import repair_plan

    monkeypatch.setenv(aot.CHECKS_ENV, "1")
    export = aot.export_of(repair_plan.py_func)
    good = np.zeros(4)
    with pytest.raises(TypeError, match=r"repair_plan: argument pb_lo=float64\(4,\): must be "
                                        r"f8\[::1\]"):
        export(good, np.zeros(8)[::2], good, 1.0, 0.0, 2.0, 60.0, good)
    with pytest.raises(TypeError, match=r"argument pb_in=float32\(4,\)"):
        export(good.astype(np.float32), good, good, 1.0, 0.0, 2.0, 60.0, good)
    with pytest.raises(TypeError, match=r"argument e0=str"):
        export(good, good, good, "1", 0.0, 2.0, 60.0, good)
    with pytest.raises(TypeError, match="7 arguments, expected 8"):
        export(good, good, good, 1.0, 0.0, 2.0, 60.0)
    pb = np.empty(4)
    export(np.array([1.0, -5.0, 0.5, 9.0]), np.full(4, -1.0), np.full(4, 1.0), 10.0, 0.0, 20.0,
           1.0, pb)
    np.testing.assert_array_equal(pb, [1.0, -1.0, 0.5, 1.0])


def test_a_module_not_built_from_the_current_sources_is_left_unused(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    first, *others = aot.PARTS
    assert not aot.is_current(tmp_path)  # nothing built
    aot.module_path(first, tmp_path).write_bytes(b"")
    (tmp_path / aot.STAMP).write_text(aot.fingerprint() + "\n", encoding="ascii")
    assert not aot.is_current(tmp_path)  # a part missing
    for part in others:
        aot.module_path(part, tmp_path).write_bytes(b"")
    (tmp_path / aot.STAMP).unlink()
    assert not aot.is_current(tmp_path)  # no stamp
    (tmp_path / aot.STAMP).write_text("0" * 64 + "\n", encoding="ascii")
    assert not aot.is_current(tmp_path)  # built from other sources
    (tmp_path / aot.STAMP).write_text(aot.fingerprint() + "\n", encoding="ascii")
    assert aot.is_current(tmp_path)
    monkeypatch.setenv(aot.JIT_ENV, "jit")
    assert not aot.is_current(tmp_path)


def test_modules_built_for_another_cpu_are_not_this_ones(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(aot.CPU_ENV, raising=False)
    for part in aot.PARTS:
        aot.module_path(part, tmp_path).write_bytes(b"")
    (tmp_path / aot.STAMP).write_text(aot.fingerprint() + "\n", encoding="ascii")
    monkeypatch.setenv(aot.CPU_ENV, "haswell")
    assert aot.target_cpu() == "haswell"
    assert not aot.is_current(tmp_path)  # stamped for the host, asked for haswell
    monkeypatch.setenv(aot.CPU_ENV, "")
    assert aot.target_cpu() == "host"
    assert aot.is_current(tmp_path)


def test_a_program_made_of_strided_arrays_reaches_the_exports_contiguous() -> None:
    """A program built from strided or integer-valued coefficient arrays holds C-contiguous
    float64 copies, which the (checked) exports take; its solve equals the contiguous one's."""
    import dataclasses

    from hybrid_em.aircraft import DrivePowerCoefficients

    program = Mission(Scenario(sample_interval_s=300.0)).program
    d = program.drive
    wide = [np.repeat(a, 2) for a in (d.eta2_mw_per_kg2, d.eta1_mw_per_kg, d.eta0_mw)]
    strided = DrivePowerCoefficients(*(a[::2] for a in wide))
    assert not strided.eta0_mw.flags.c_contiguous
    built = dataclasses.replace(program, drive=strided, step_end_drive=strided)
    for a in (built.drive.eta2_mw_per_kg2, built.drive.eta0_mw,
              built.step_end_drive.eta1_mw_per_kg):
        assert a.flags.c_contiguous and a.dtype == np.float64
    same = dataclasses.replace(program, step_end_drive=program.drive)
    assert solve_admm_with_state(built).result.fuel_kg == \
        solve_admm_with_state(same).result.fuel_kg
    with pytest.raises(ValueError, match="drive: coefficients must be arrays of numbers"):
        dataclasses.replace(program, drive=DrivePowerCoefficients(["x"], d.eta1_mw_per_kg,
                                                                  d.eta0_mw))


def test_a_build_whose_part_fails_leaves_no_stamp(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """The second part is built by a child process; when it fails the build says which part
    and writes no stamp (the modules stay unused); a build whose modules are current returns
    at once."""
    from hybrid_em import aot_build

    built: list[str] = []

    def compile_part(part: str, out_dir: Path) -> None:
        built.append(part)
        aot.module_path(part, out_dir).write_bytes(b"")

    monkeypatch.setattr(aot_build, "_compile", compile_part)
    monkeypatch.setattr(aot_build, "_cores", lambda: 2)
    def failing(part: str, out_dir: Path) -> Any:
        child = multiprocessing.get_context("spawn").Process(target=sys.exit, args=(3,))
        child.start()
        return child

    monkeypatch.setattr(aot_build, "_spawn", failing)
    with pytest.raises(RuntimeError, match=r"kernel part 'iterate'.*exit status 3"):
        aot_build.build(tmp_path)
    assert built == ["start"]
    assert not (tmp_path / aot.STAMP).exists()
    # One core: the parts in turn, in this process.
    monkeypatch.setattr(aot_build, "_cores", lambda: 1)
    assert aot_build.build(tmp_path) is not None
    assert built == ["start", "start", "iterate"]
    assert aot.is_current(tmp_path)
    assert aot_build.build(tmp_path) is None
    assert built == ["start", "start", "iterate"]
