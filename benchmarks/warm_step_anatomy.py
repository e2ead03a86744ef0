"""Where an in-flight warm MPC step's ``solve_time_s`` goes: the bench's noisy closed loop
(sensor noise 1 kg / 0.5 MJ, seed 0, the heap frozen as the bench does, a new mission each
time), flown F times; per
step its ``solve_time_s``, the page faults and collections inside the step, and (``--pieces``)
the solve split at its calls: where the model is cut from (``model_source``), ``warm.begin``
and the result (``_built``), each timed by a wrapper (~0.1 us each added).

    python benchmarks/warm_step_anatomy.py ARCH DELTA_S FLIGHTS [--pieces] [--steps]

Prints the distribution of the per-step times over every step and flight (percentiles), the
steps whose time is above twice the median (how often, which steps, with faults or
collections), the first steps after the cold one, and the per-step minima over the flights.
"""

from __future__ import annotations

import argparse
import gc
import resource
import time

import numpy as np

from hybrid_em.mission import Mission
from hybrid_em.mpc import ShrinkingHorizonMPC
from hybrid_em.params import load_scenario
from hybrid_em.plant import MeasuredPlant, PredictionModelPlant, SensorNoise
from hybrid_em.solvers.admm import driver
from hybrid_em.studies.closed_loop import load_solver

PIECES = ("model_source", "begin", "_built")


def _wrap(name: str, spent: dict[str, float]) -> None:
    inner = getattr(driver, name)
    clock = time.perf_counter

    def timed(*args, **kwargs):  # type: ignore[no-untyped-def]
        t = clock()
        out = inner(*args, **kwargs)
        spent[name] += clock() - t
        return out

    setattr(driver, name, timed)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("arch")
    ap.add_argument("delta", type=float)
    ap.add_argument("flights", type=int)
    ap.add_argument("--pieces", action="store_true")
    ap.add_argument("--steps", action="store_true", help="print every step's figures")
    ap.add_argument("--collect-first", action="store_true",
                    help="collect and freeze the heap before the flight's objects are built "
                         "(then freeze those too), not after")
    ap.add_argument("--noise-free", action="store_true",
                    help="the plant's own state, no sensor noise (as hybrid-em simulate)")
    ap.add_argument("--keep", action="store_true",
                    help="keep every step's decision (its plan's arrays) until the flight "
                         "ends, as the bench's loop does")
    args = ap.parse_args()
    load_solver("admm")
    spent = dict.fromkeys(PIECES, 0.0)
    if args.pieces:
        for name in PIECES:
            _wrap(name, spent)
    collections = [0]
    gc.callbacks.append(lambda phase, info: collections.__setitem__(0, collections[0] + 1)
                        if phase == "start" else None)
    scenario = load_scenario("paper", architecture=args.arch, sample_interval_s=args.delta)
    solve, faults, colls, pieces = [], [], [], []
    for _ in range(args.flights):
        # A mission of its own for each flight, as the bench's loop has (its tables, the
        # model's cuts among them, built in that flight).
        if args.collect_first:
            gc.collect()
            gc.freeze()
        mission = Mission(scenario)
        plant = PredictionModelPlant(mission) if args.noise_free else \
            MeasuredPlant(PredictionModelPlant(mission), SensorNoise(1.0, 0.5, 0))
        mpc = ShrinkingHorizonMPC(mission)
        state = plant.reset()
        if not args.collect_first:
            gc.collect()
        gc.freeze()
        t_row, f_row, c_row, p_row = [], [], [], []
        kept = []
        while not state.final:
            for name in PIECES:
                spent[name] = 0.0
            f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
            c0 = collections[0]
            decision = mpc.step(state.step, state.mass_kg, state.energy_mj)
            f_row.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)
            c_row.append(collections[0] - c0)
            t_row.append(decision.primary.solve_time_s)
            p_row.append([spent[name] for name in PIECES])
            if args.keep:
                kept.append(decision)
            state = plant.advance(decision.setpoint)
        gc.unfreeze()
        solve.append(t_row)
        faults.append(f_row)
        colls.append(c_row)
        pieces.append(p_row)
    t = np.array(solve) * 1e6
    f = np.array(faults)
    c = np.array(colls)
    p = np.array(pieces) * 1e6
    n = t.shape[1]
    warm = t[:, 1:]
    med = float(np.median(warm))
    q = np.percentile(warm, [5, 25, 50, 75, 95, 99])
    print(f"{args.arch} delta={args.delta:g} s, {args.flights} flights of {n} steps; "
          f"solve_time_s, us")
    print(f"  every step, first included: mean {t.mean():.1f}; first step mean "
          f"{t[:, 0].mean():.0f} (min {t[:, 0].min():.0f})")
    print(f"  warm steps: mean {warm.mean():.1f}, percentiles 5/25/50/75/95/99: "
          + " / ".join(f"{v:.1f}" for v in q) + f", max {warm.max():.0f}")
    slow = warm > 2 * med
    print(f"  warm steps above 2x the median ({2 * med:.1f}): {int(slow.sum())} of "
          f"{warm.size}, {float(warm[slow].sum() - slow.sum() * med) / warm.size:.1f} us of "
          f"the warm mean above the median; with page faults {int((slow & (f[:, 1:] > 0)).sum())}"
          f", with a collection {int((slow & (c[:, 1:] > 0)).sum())}")
    steps = np.flatnonzero(slow.any(axis=0)) + 1
    print("  steps slow in some flight (step: flights): "
          + ", ".join(f"{k}: {int(slow[:, k - 1].sum())}" for k in steps))
    print(f"  steps with page faults: {int((f[:, 1:] > 0).sum())} (faults per flight "
          f"{f[:, 1:].sum(axis=1).mean():.1f}, on step 0 {f[:, 0].mean():.1f}); with a "
          f"collection {int((c[:, 1:] > 0).sum())}, their mean "
          f"{warm[c[:, 1:] > 0].mean() if (c[:, 1:] > 0).any() else float('nan'):.1f}")
    head = min(6, n)
    print("  steps 1..5, median over flights: "
          + ", ".join(f"{np.median(t[:, k]):.1f}" for k in range(1, head)))
    mins = t.min(axis=0)
    print(f"  per-step minimum over flights, mean {mins.mean():.1f} (warm {mins[1:].mean():.1f})"
          f"; per-step median, mean {np.median(t, axis=0).mean():.1f}")
    if args.pieces:
        rest = warm - p[:, 1:].sum(axis=2)
        print("  pieces over the warm steps, mean / median: "
              + ", ".join(f"{name} {p[:, 1:, i].mean():.1f} / {np.median(p[:, 1:, i]):.1f}"
                          for i, name in enumerate(PIECES))
              + f", the rest {rest.mean():.1f} / {np.median(rest):.1f}")
    if args.steps:
        for k in range(n):
            extra = "" if not args.pieces else "  " + " ".join(
                f"{np.median(p[:, k, i]):5.1f}" for i in range(len(PIECES)))
            print(f"  step {k:3d}: median {np.median(t[:, k]):6.1f} min {t[:, k].min():6.1f} "
                  f"max {t[:, k].max():7.1f} faults {f[:, k].mean():4.1f}{extra}")


if __name__ == "__main__":
    main()
