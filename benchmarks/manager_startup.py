"""The energy manager's start-up, measured in fresh interpreters: its module imports, the node
(rclpy's context and the node's creation) and its configure (the scenario, the MPC, the solvers'
load), in CPU seconds of the process beside the wall time; with the kernel compiled ahead of
time and, alternately in the same run, through numba's jit (``HYBRID_EM_KERNEL=jit``).

Run in the ROS environment (``source tools/ros_env.sh``):
``python benchmarks/manager_startup.py --runs 5``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

CHILD = r"""
import json, sys, time
marks = [(time.process_time(), time.perf_counter())]
from hybrid_em_node.energy_manager import EnergyManagerNode, start
marks.append((time.process_time(), time.perf_counter()))
import rclpy
rclpy.init()
node = EnergyManagerNode()
marks.append((time.process_time(), time.perf_counter()))
start(node)
marks.append((time.process_time(), time.perf_counter()))
step = {k: v for k, v in node.solver_load_s.items()}
numba = "numba" in sys.modules
node.destroy_node()
rclpy.shutdown()
names = ("imports", "node", "configure")
print(json.dumps({"cpu": {n: b[0] - a[0] for n, a, b in zip(names, marks, marks[1:])},
                  "wall": {n: b[1] - a[1] for n, a, b in zip(names, marks, marks[1:])},
                  "solver_load_s": step, "numba": numba}))
"""


def one(kernel: str) -> dict:
    env = dict(os.environ)
    env.pop("HYBRID_EM_KERNEL", None)
    if kernel == "jit":
        env["HYBRID_EM_KERNEL"] = "jit"
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True,
                         timeout=300, check=False)
    if out.returncode != 0:
        raise RuntimeError(out.stderr)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args()
    rows: dict[str, list[dict]] = {"aot": [], "jit": []}
    for _ in range(args.runs):
        for kernel in rows:
            rows[kernel].append(one(kernel))
    print("kernel  imports cpu  node cpu  configure cpu  total cpu (wall)  numba imported;"
          "  wall: imports, node, configure")
    for kernel, runs in rows.items():
        def med(kind: str, part: str, runs: list[dict] = runs) -> float:
            return statistics.median(r[kind][part] for r in runs)

        total = [sum(r["cpu"].values()) for r in runs]
        wall = [sum(r["wall"].values()) for r in runs]
        print(f"{kernel:6}  {med('cpu', 'imports'):11.3f}  {med('cpu', 'node'):8.3f}  "
              f"{med('cpu', 'configure'):13.3f}  {statistics.median(total):9.3f} "
              f"({statistics.median(wall):.3f})  {sorted({r['numba'] for r in runs})};  "
              f"{med('wall', 'imports'):.3f}, {med('wall', 'node'):.3f}, "
              f"{med('wall', 'configure'):.3f}")
        print(f"        total cpu per run: {', '.join(f'{t:.3f}' for t in total)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
