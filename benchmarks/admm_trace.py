"""Where ADMM's iterations go: the iterations alone (no dual search) on Table I's mission,
paused at every check interval (``iteration.run`` resumes a paused solve exactly), printing
per check the best plan's fuel error against a tight Clarabel optimum, the bound at that
plan (``certificate.closing_bound``) and the best bound so far, the residual norms of the
five rows and the penalties.

    PYTHONPATH=src python benchmarks/admm_trace.py 3600 series [--every 3] [--shared]

``--shared`` runs Section V's rule with the settings and weights it was tuned with (series'
weights twice today's). Figures to read, no assertion (docs/performance.md, 2026-12-21, has
the findings).
"""
from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np

from hybrid_em.mission import Mission
from hybrid_em.params import Scenario
from hybrid_em.solvers.admm import AdmmSettings
from hybrid_em.solvers.admm import driver as d
from hybrid_em.solvers.admm import layout as L
from hybrid_em.solvers.admm.certificate import closing_bound
from hybrid_em.solvers.admm.iteration import run
from hybrid_em.solvers.admm.model import model_of
from hybrid_em.solvers.admm.warm import FIG_PROBLEM, FIGURES, OUT_BEST, OUT_STATE, begin
from hybrid_em.solvers.admm.warm import OUT_ROWS as WARM_ROWS
from hybrid_em.solvers.oracle import solve_oracle

TIGHT = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}
SHARED_WEIGHTS = {"series": (10.0, 0.3, 1.0, 10.0, 0.3)}
"""The weights tuned with Section V's rule where they differ from today's."""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("n", type=int)
    ap.add_argument("architecture", choices=["parallel", "series"])
    ap.add_argument("--every", type=int, default=1, help="print every k-th check")
    ap.add_argument("--shared", action="store_true", help="Section V's penalty rule")
    args = ap.parse_args()
    settings = AdmmSettings(dual_passes=0)
    if args.shared:
        settings = dataclasses.replace(settings, penalty_rule="shared",
                                       penalty_update_interval=20, tau_max=2.0, mu=5.0,
                                       over_relaxation=1.6, penalty_weights=(
                                           SHARED_WEIGHTS.get(args.architecture)))
    p = Mission(Scenario(architecture=args.architecture,
                         sample_interval_s=3600.0 / args.n)).program
    optimum = solve_oracle(p, "CLARABEL", **TIGHT).fuel_kg
    model, bnd, n = model_of(p), p.bounds_rows, p.horizon
    e_lo, e_up = p.energy_bounds_mj
    out, figures = np.empty((WARM_ROWS, n)), np.empty(FIGURES)
    _, _, phi_s, p_s, _, fuel, bound, *_ = begin(
        model[0], 0, model[1], d._NO_STATE, bnd, out, figures, p.initial_mass_kg,
        p.initial_energy_mj, e_lo, e_up, p.n_systems * p.sample_interval_s, p.sample_interval_s,
        d.FEASIBILITY_TOL_MJ, settings.eps_gap, d.FEASIBILITY_TOL_KG_S, 0.0, 0)
    prob = figures[FIG_PROBLEM:]
    data = out[OUT_STATE:OUT_STATE + L.STATE_ROWS]
    best = out[OUT_BEST:OUT_BEST + L.PLAN_ROWS]
    sigma0 = d._initial_penalties(p, settings, phi_s, p_s)
    penalties = L.fresh_penalties(sigma0.copy(), sigma0, settings.sigma_range)
    fset, iset = settings.kernel_arrays
    info = L.fresh_info()
    if math.isfinite(fuel):
        info[L.O_FUEL] = fuel
    info[L.O_BOUND] = bound
    scratch = np.empty((L.SCRATCH_ROWS, n))
    step, delta = prob[L.P_STEP], prob[L.P_DELTA]
    print(f"{p.architecture} N={n}: optimum {optimum:.6f} kg; relative errors below")
    print("  iter  plan err  bound@plan  best bound  |r_chi|  |r_mass|  |r_energy|  |r_phi|"
          "  |r_pb|  sigma_1..5")
    checks = 0
    while True:
        stop = run(model, data, penalties, bnd, prob, fset, iset, best, info, scratch,
                   int(info[L.O_ITER]) + settings.check_interval)
        checks += 1
        at = info.copy()
        at[L.O_BOUND] = -np.inf
        closing_bound(model, penalties[L.SIG_NOW], data[L.LAM3], best, bnd, prob,
                      settings.eps_gap, at)
        burnt = np.concatenate(([0.0], np.cumsum(step * data[L.XI])[:-1]))
        rows = (data[L.CHI] - data[L.XI] + scratch[L.T_F],
                data[L.MASS] - prob[L.P_M0] + burnt,
                data[L.ENERGY] - prob[L.P_E0] + np.cumsum(delta * data[L.ZETA]),
                data[L.XI] - data[L.PHI], data[L.ZETA] - data[L.PB])
        done = stop != L.STOP_PAUSED
        if done or checks % args.every == 0:
            print(f"{int(info[L.O_ITER]):6d}  {(info[L.O_FUEL] - optimum) / optimum:8.1e}"
                  f"  {(optimum - at[L.O_BOUND]) / optimum:10.1e}"
                  f"  {(optimum - info[L.O_BOUND]) / optimum:10.1e}  "
                  + "  ".join(f"{np.linalg.norm(r):8.1e}" for r in rows) + "  "
                  + " ".join(f"{s:.2e}" for s in penalties[L.SIG_NOW]))
        if done:
            print(f"stop {L.Stop(stop).name} after {int(info[L.O_ITER])} iterations, "
                  f"{int(info[L.O_CHANGES])} penalty updates")
            return


if __name__ == "__main__":
    main()
