"""Two builds of the compiled kernel side by side in one process: this tree's modules (A) and
the modules in another package directory (B), each kernel call alternating between them and
timed (a solve is the same either way, so the two see the same calls in the same memory
state). Timing the builds in turn is at the mercy of the machine's speed, which moves by
30-50 % within minutes here.

    python benchmarks/export_ab.py B_PACKAGE_DIR SPEC [SPEC ...]

SPEC: ``ARCH:N:SOLVES`` (cold solves of the Table I mission at N steps), ``ARCH:N:SOLVES:alone``
(the iterations without the dual's search) or ``mpc:ARCH:DELTA_S:FLIGHTS`` (noisy MPC flights,
the warm steps only; the flights alternate which build takes the odd steps, whose early ones
are slow). B's entry points must take the same arguments as A's (``aot.ENTRY_POINTS``' kinds);
their split into parts may differ. Prints, per entry point called, the mean time per call of
each build and B's over A's. Check the method with B = a copy of A's own modules in another
directory: its ratios are the method's noise (~1.00 for cold solves, within ~5 % for flights).
"""

from __future__ import annotations

import argparse
import collections
import importlib
import importlib.util
import time
from pathlib import Path
from typing import Any

import numpy as np

from hybrid_em import aot
from hybrid_em.mission import Mission
from hybrid_em.mpc import ShrinkingHorizonMPC
from hybrid_em.params import load_scenario
from hybrid_em.solvers.admm import solve_admm
from hybrid_em.studies.bench import ITERATIONS_ALONE, _duration_s, _program

Totals = dict[str, list[int]]


def _load(path: Path) -> Any:
    spec = importlib.util.spec_from_file_location(f"hybrid_em.{path.name.split('.')[0]}", path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"{path}: not an extension module")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _bind(other: Path, state: dict[str, Any]) -> Totals:
    """Every entry point bound to a caller alternating A's export and B's."""
    for part in aot.PARTS:  # A's modules first: the loader would hand B's to A's import
        aot._module(part)
    mods = [_load(p) for p in sorted(other.glob(f"{aot.MODULE}_*.so"))]
    if not mods:
        raise SystemExit(f"{other}: no {aot.MODULE}_*.so")
    totals: Totals = collections.defaultdict(lambda: [0, 0, 0, 0])
    for _, module, function, _, _ in aot.ENTRY_POINTS:
        k = getattr(importlib.import_module(f"hybrid_em.{module}"), function)
        name = aot.export_name(module, function)
        a = aot.export_of(k.py_func)
        b = next((getattr(m, name) for m in mods if hasattr(m, name)), None)
        if a is None or b is None:
            raise SystemExit(f"{name}: missing in {'A' if a is None else 'B'} "
                             "(build A with make kernel)")
        k._target = _alternating(name, a, b, totals, state)
    return totals


def _alternating(name: str, a: Any, b: Any, totals: Totals, state: dict[str, Any]) -> Any:
    calls = [0]
    clock = time.perf_counter_ns

    def call(*args: Any) -> Any:
        side = (calls[0] + state["parity"]) % 2
        calls[0] += 1
        t = clock()
        out = (a if side == 0 else b)(*args)
        spent = clock() - t
        if state["on"]:
            row = totals[name]
            row[2 * side] += spent
            row[2 * side + 1] += 1
        return out

    return call


def _cold(arch: str, n: int, solves: int, alone: bool) -> None:
    program = _program("paper", arch, n, _duration_s("paper"))
    for _ in range(solves):
        if alone:
            solve_admm(program, ITERATIONS_ALONE)
        else:
            solve_admm(program)


def _flights(arch: str, delta_s: float, flights: int, state: dict[str, Any]) -> None:
    rng = np.random.default_rng(0)
    for f in range(flights):
        state["parity"] = f % 2
        mission = Mission(load_scenario("paper", architecture=arch, sample_interval_s=delta_s))
        mpc = ShrinkingHorizonMPC(mission)
        p = mission.program
        m, e = p.initial_mass_kg, p.initial_energy_mj
        for k in range(p.horizon):
            state["on"] = k > 0
            r = mpc.step(k, m + rng.normal(0.0, 1.0), e + rng.normal(0.0, 0.5)).result
            m = float(r.mass_kg[1]) if len(r.mass_kg) > 1 else m
            e = float(r.energy_mj[0])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("other", type=Path, help="B's package directory (its _kernels_*.so)")
    ap.add_argument("specs", nargs="+")
    args = ap.parse_args()
    state: dict[str, Any] = {"on": True, "parity": 0}
    totals = _bind(args.other.resolve(), state)
    solve_admm(_program("paper", "parallel", 60, _duration_s("paper")))  # both builds loaded
    for spec in args.specs:
        fields = spec.split(":")
        totals.clear()
        state.update(on=True, parity=0)
        if fields[0] == "mpc":
            _flights(fields[1], float(fields[2]), int(fields[3]), state)
        else:
            _cold(fields[0], int(fields[1]), int(fields[2]), fields[3:] == ["alone"])
        for name, (ta, na, tb, nb) in sorted(totals.items()):
            if na and nb:
                print(f"{spec:24s} {name:40s} A {ta / na / 1e3:9.2f} us  B {tb / nb / 1e3:9.2f}"
                      f" us  B/A {tb / nb / (ta / na):.3f}  ({na}+{nb} calls)")


if __name__ == "__main__":
    main()
