"""Section VI-C's Monte Carlo: the nonconvex NLP against a convex solver over random batteries.

Each instance draws the battery mass per system uniformly (default 1000-3000 kg), solves the
whole-flight program once with the NLP (SLSQP, hybrid_em.solvers.nlp) and once with the convex
solver, and records the mean absolute difference of the battery plans P_b. The paper reports the
variance of that error distribution over 100 instances as 9.3e-5 MW^2 (fmincon against ADMM).

Run from the repository root:
    PYTHONPATH=src python studies/nlp_monte_carlo.py --instances 100 --solver admm
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable

# Small dense problems: one BLAS thread is faster and steadier (must precede numpy's import).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")


def _solver(name: str) -> Callable:  # type: ignore[type-arg]
    if name == "oracle":
        from hybrid_em.solvers.oracle import solve_oracle
        return solve_oracle
    try:
        from hybrid_em.solvers.admm import solve_admm  # type: ignore[attr-defined]
    except ImportError as exc:
        sys.exit(f"nlp_monte_carlo: --solver admm needs hybrid_em.solvers.admm.solve_admm ({exc})")
    return solve_admm  # type: ignore[no-any-return]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--instances", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--architecture", choices=("parallel", "series"), default="parallel")
    parser.add_argument("--solver", choices=("oracle", "admm"), default="oracle")
    parser.add_argument("--params", default="paper", help="paper, authors-code or a YAML path")
    parser.add_argument("--delta", type=float, default=None, help="sample interval s")
    parser.add_argument("--battery-range-kg", type=float, nargs=2, default=(1000.0, 3000.0))
    parser.add_argument("--thrust-lift", action="store_true",
                        help="keep T sin(alpha) in the lift balance (the paper's NLP did)")
    parser.add_argument("--verbose", action="store_true", help="one line per instance")
    args = parser.parse_args(argv)
    if args.instances < 1:
        parser.error("--instances must be >= 1")

    import numpy as np

    from hybrid_em.solvers.nlp import NlpSettings, monte_carlo_battery_sizes

    mc = monte_carlo_battery_sizes(
        args.instances, args.seed, args.architecture, scenario=args.params,
        battery_mass_range_kg=tuple(args.battery_range_kg), solver=_solver(args.solver),
        settings=NlpSettings(thrust_lift=args.thrust_lift), sample_interval_s=args.delta)
    if args.verbose:
        print("battery_kg  mae_MW      fuel_nlp_kg  fuel_solver_kg  nlp_s  solver_s  status")
        for i in range(args.instances):
            print(f"{mc.battery_mass_kg[i]:10.1f}  {mc.mean_abs_error_mw[i]:.3e}  "
                  f"{mc.fuel_nlp_kg[i]:11.4f}  {mc.fuel_solver_kg[i]:14.4f}  "
                  f"{mc.nlp_time_s[i]:5.2f}  {mc.solver_time_s[i]:8.3f}  "
                  f"{mc.nlp_status[i].label}/{mc.solver_status[i].label}")
    fuel_rel = (mc.fuel_nlp_kg - mc.fuel_solver_kg) / mc.fuel_solver_kg
    ok_nlp = sum(s.label == "optimal" for s in mc.nlp_status)
    ok_sol = sum(s.label in ("optimal", "trivial") for s in mc.solver_status)
    print(f"instances: {args.instances} ({args.architecture}, {args.params}, "
          f"solver {args.solver}, thrust_lift={args.thrust_lift}, seed {args.seed})")
    print(f"optimal: NLP {ok_nlp}/{args.instances}, solver {ok_sol}/{args.instances}")
    print(f"mean absolute P_b error per instance: mean {np.nanmean(mc.mean_abs_error_mw):.3e} MW, "
          f"max {np.nanmax(mc.mean_abs_error_mw):.3e} MW")
    print(f"variance of the per-instance errors: {mc.error_variance_mw2:.3e} MW^2 "
          f"(paper: 9.3e-5 MW^2)")
    print(f"variance of all pointwise P_b differences: {mc.pointwise_error_variance_mw2:.3e} MW^2")
    print(f"fuel NLP - solver: max |rel| {np.nanmax(np.abs(fuel_rel)):.2e}, "
          f"mean {np.nanmean(mc.fuel_nlp_kg - mc.fuel_solver_kg):+.4f} kg")
    print(f"solve time: NLP mean {np.mean(mc.nlp_time_s):.2f} s (max {np.max(mc.nlp_time_s):.2f}),"
          f" solver mean {np.mean(mc.solver_time_s):.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
