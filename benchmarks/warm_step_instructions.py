"""Instructions and simulated cache misses of an MPC flight's solves, counted by valgrind's
callgrind: figures that do not depend on how fast the machine is this minute.

    python benchmarks/warm_step_instructions.py ARCH DELTA_S [--cpu haswell] [--tree DIR]

The bench's noisy closed loop (sensor noise 1 kg / 0.5 MJ, seed 0, the heap frozen) is flown
twice; in the second flight callgrind counts inside each ADMM solve only (the call that
``solve_time_s`` times), the first (cold) solve apart from the warm ones. Printed: instructions
per solve, and per warm solve by object (the compiled kernel, the interpreter, NumPy, libc)
with callgrind's simulated first-level instruction and data cache misses (the misses, not the
instructions, decide a warm step's time in flight: each costs a reach into the next cache).
The counting switch's own calls (ctypes, ~1,400 instructions a solve) are shown apart.

valgrind does not decode AVX-512, which ``host`` builds use on this machine, so the kernel is
built for ``--cpu`` (``HYBRID_EM_KERNEL_CPU``) into a copy of the package under ``--tree``
(default runs/instructions; built once, again when a kernel source changes). Needs valgrind
(with its headers, for the collection switch) and a C compiler.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SWITCH_C = """#include <valgrind/callgrind.h>
void toggle(void) { CALLGRIND_TOGGLE_COLLECT; }
void dump(const char *s) { CALLGRIND_DUMP_STATS_AT(s); }
"""
OBJECTS = (("the switch (ctypes)", ("_ctypes", "libffi")), ("kernel", ("_kernels_",)),
           ("numpy", ("_multiarray",)), ("libc", ("libc.so", "ld-linux")),
           ("interpreter", ("libpython", "/Python-3.")))
"""Where a function's cost goes, by the first of these its callgrind line names (CPython's
inlined functions name their source, not the library)."""


def _fly(arch: str, delta_s: float, switch: str, report: str) -> None:
    """Inside valgrind: a warm-up flight, then the counted one."""
    import ctypes

    from hybrid_em import mpc as mpc_module
    from hybrid_em.collector import collector_off
    from hybrid_em.mission import Mission
    from hybrid_em.params import load_scenario
    from hybrid_em.plant import MeasuredPlant, PredictionModelPlant, SensorNoise
    from hybrid_em.studies.closed_loop import load_solver

    lib = ctypes.CDLL(switch)
    counting = [False]
    solve = mpc_module.solve_admm_with_state

    def counted(*args, **kwargs):  # type: ignore[no-untyped-def]
        if counting[0]:
            lib.toggle()
        try:
            return solve(*args, **kwargs)
        finally:
            if counting[0]:
                lib.toggle()

    mpc_module.solve_admm_with_state = counted
    load_solver("admm")
    steps = 0
    for flight in range(2):
        mission = Mission(load_scenario("paper", architecture=arch, sample_interval_s=delta_s))
        plant = MeasuredPlant(PredictionModelPlant(mission), SensorNoise(1.0, 0.5, 0))
        controller = mpc_module.ShrinkingHorizonMPC(mission)
        state = plant.reset()
        steps = 0
        with collector_off(collect_first=True):
            while not state.final:
                counting[0] = flight == 1
                decision = controller.step(state.step, state.mass_kg, state.energy_mj)
                counting[0] = False
                if flight == 1 and steps == 0:
                    lib.dump(b"cold")
                state = plant.advance(decision.setpoint)
                steps += 1
    Path(report).write_text(json.dumps({"steps": steps}))


def _tree(tree: Path, cpu: str) -> Path:
    """A copy of the package (its sources; its modules built for ``cpu``) under ``tree``."""
    package = tree / "hybrid_em"
    source = ROOT / "src" / "hybrid_em"
    for path in source.rglob("*"):
        rel = path.relative_to(source)
        if "__pycache__" in rel.parts or path.suffix == ".so" or path.name.startswith(
                "_kernels.sha256") or not path.is_file():
            continue
        target = package / rel
        if not target.exists() or target.read_bytes() != path.read_bytes():
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, target)
    env = {**os.environ, "PYTHONPATH": str(tree), "HYBRID_EM_KERNEL_CPU": cpu,
           "NUMBA_CPU_NAME": cpu, "NUMBA_CACHE_DIR": str(tree / "numba-cache")}
    subprocess.run([sys.executable, "-m", "hybrid_em.aot_build"], env=env, check=True)
    return package


def _by_object(path: Path, solves: int) -> dict[str, list[int]]:
    """Per solve: instructions, I1 and D1 misses of each object (callgrind_annotate's
    exclusive costs)."""
    text = subprocess.run(["callgrind_annotate", "--auto=no", "--threshold=100",
                           "--show=Ir,I1mr,D1mr", str(path)], capture_output=True, text=True,
                          check=True).stdout
    rows = []
    for line in text.split("file:function", 1)[1].splitlines()[2:]:
        fields = re.sub(r"\([ 0-9.]+%\)", "", line).split()
        if len(fields) < 4:
            continue
        try:
            costs = [0 if x == "." else int(x.replace(",", "")) for x in fields[:3]]
        except ValueError:
            continue
        rows.append((costs, line))
    total = max(c[0] for c, _ in rows)
    out: dict[str, list[int]] = defaultdict(lambda: [0, 0, 0])
    for costs, line in rows:
        if costs[0] >= total:  # the callers' lines (main, ...), inclusive of everything
            continue
        name = next((label for label, keys in OBJECTS if any(k in line for k in keys)),
                    "other")
        for i in range(3):
            out[name][i] += costs[i]
    return {k: [round(x / solves) for x in v] for k, v in out.items()}


def _summary(path: Path) -> list[int]:
    events = summary = None
    for line in path.read_text().splitlines():
        if line.startswith("events:"):
            events = line.split()[1:]
        elif line.startswith("summary:"):
            summary = [int(x) for x in line.split()[1:]]
    if events is None or summary is None:
        raise SystemExit(f"{path}: no summary (did valgrind fail? see its log)")
    return [summary[events.index(e)] for e in ("Ir", "I1mr", "D1mr")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("arch", choices=("parallel", "series"))
    ap.add_argument("delta", type=float, help="sample interval delta (s)")
    ap.add_argument("--cpu", default="haswell", help="the CPU the kernel is built for")
    ap.add_argument("--tree", type=Path, default=ROOT / "runs" / "instructions")
    ap.add_argument("--inside", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.inside:
        _fly(args.arch, args.delta, *args.inside)
        return
    missing = [tool for tool in ("valgrind", "callgrind_annotate", "cc")
               if shutil.which(tool) is None]
    if missing:
        raise SystemExit(f"needs {', '.join(missing)} (apt-get install valgrind gcc)")
    package = _tree(args.tree, args.cpu)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        (work / "switch.c").write_text(SWITCH_C)
        subprocess.run(["cc", "-O2", "-shared", "-fPIC", "-o", str(work / "switch.so"),
                        str(work / "switch.c")], check=True)
        report = work / "report.json"
        env = {**os.environ, "PYTHONPATH": str(package.parent),
               "HYBRID_EM_KERNEL_CPU": args.cpu}
        # --trace-children: the ROS wheels' bootstrapper starts the interpreter again.
        run = subprocess.run(
            ["valgrind", "--tool=callgrind", "--trace-children=yes", "--collect-atstart=no",
             "--cache-sim=yes", f"--callgrind-out-file={work}/callgrind.%p", sys.executable,
             __file__, args.arch, str(args.delta), "--inside", str(work / "switch.so"),
             str(report)], env=env, capture_output=True, text=True)
        if run.returncode != 0 or not report.exists():
            raise SystemExit(f"valgrind's run failed:\n{run.stderr[-3000:]}")
        steps = json.loads(report.read_text())["steps"]
        cold = next(work.glob("callgrind.*.1"))
        warm = next(p for p in work.glob("callgrind.*") if p.suffix != ".1"
                    and _summary(p)[0] > 0)
        c, w = _summary(cold), _summary(warm)
        solves = steps - 1
        print(f"{args.arch} delta = {args.delta:g} s, {steps} steps; kernel built for "
              f"{args.cpu}; per solve: instructions, I1 misses, D1 misses (simulated)")
        print(f"  first (cold) solve: {c[0]:>9,} {c[1]:>7,} {c[2]:>7,}")
        print(f"  warm solve, mean:   {w[0] // solves:>9,} {w[1] // solves:>7,} "
              f"{w[2] // solves:>7,}")
        for name, (ir, i1, d1) in sorted(_by_object(warm, solves).items(),
                                         key=lambda kv: -kv[1][0]):
            print(f"    {name:<16}  {ir:>9,} {i1:>7,} {d1:>7,}")


if __name__ == "__main__":
    main()
