"""Side-by-side solve times: ADMM vs the interior-point oracle (CVXPY + Clarabel), Fig. 14 style.

Run: python benchmarks/solvers.py [--deltas 120 60 30 10] [--repeat 3]. Prints, per horizon, the
median wall time of each solver (the oracle's includes CVXPY's compilation, which is part of
what a user pays per MPC step; Clarabel's own time is shown too), ADMM's iterations and the
relative fuel difference. No assertion: figures to compare, not a test.
"""

from __future__ import annotations

import argparse
import statistics
import time

from hybrid_em.admm import solve_admm
from hybrid_em.mission import Mission
from hybrid_em.oracle import solve_oracle
from hybrid_em.params import load_scenario


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="paper")
    ap.add_argument("--deltas", type=float, nargs="+", default=[120.0, 60.0, 30.0, 10.0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    solve_admm(Mission(load_scenario(args.params)).program)  # compile the kernel once
    print(f"{'arch':<9}{'delta s':>8}{'N':>6}{'admm s':>10}{'iters':>7}{'oracle s':>10}"
          f"{'clarabel s':>11}{'speed-up':>9}{'rel fuel':>10}")
    for arch in ("parallel", "series"):
        for delta in args.deltas:
            program = Mission(load_scenario(args.params, architecture=arch,
                                            sample_interval_s=delta)).program
            t_admm, t_or, t_cl = [], [], []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                a = solve_admm(program)
                t_admm.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                o = solve_oracle(program)
                t_or.append(time.perf_counter() - t0)
                t_cl.append(o.solver_time_s if hasattr(o, "solver_time_s") else float("nan"))
            ta, to = statistics.median(t_admm), statistics.median(t_or)
            rel = (a.fuel_kg - o.fuel_kg) / o.fuel_kg
            print(f"{arch:<9}{delta:>8g}{program.horizon:>6}{ta:>10.4f}{a.iterations:>7}"
                  f"{to:>10.4f}{statistics.median(t_cl):>11.4f}{to / ta:>9.1f}{rel:>10.1e}")


if __name__ == "__main__":
    main()
