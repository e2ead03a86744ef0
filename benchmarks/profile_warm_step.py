"""Where a warm-started MPC step's time goes: the bench's noisy closed loop, each piece of a
step timed with perf_counter (medians and means over the warm steps; the output guard on the
step's plan; the first, cold step and the mean over every step, first included), and
optionally cProfile.

    python benchmarks/profile_warm_step.py [--arch parallel] [--delta 60] [--cprofile]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import statistics
import time

from hybrid_em.mission import Mission
from hybrid_em.mpc import ShrinkingHorizonMPC, output_problem
from hybrid_em.params import load_scenario
from hybrid_em.plant import MeasuredPlant, PredictionModelPlant, SensorNoise
from hybrid_em.solvers.admm import compile_kernel, solve_admm_with_state


def fly(arch: str, delta: float, profile: cProfile.Profile | None = None) -> dict[str, list]:
    mission = Mission(load_scenario("paper", architecture=arch, sample_interval_s=delta))
    plant = MeasuredPlant(PredictionModelPlant(mission), SensorNoise(1.0, 0.5, 0))
    mpc = ShrinkingHorizonMPC(mission)
    state = plant.reset()
    rows: dict[str, list] = {"program_at": [], "solve": [], "solve_inner": [], "guard": [],
                             "step": [], "iterations": [], "every_step": []}
    while not state.final:
        k = state.step
        warm = mpc.has_warm_state
        t0 = time.perf_counter()
        program = mission.program_at(k, state.mass_kg, state.energy_mj)
        t1 = time.perf_counter()
        ws = mpc._state.shifted(1) if warm else None
        t2 = time.perf_counter()
        out = solve_admm_with_state(program, mpc.settings.admm, ws)
        t3 = time.perf_counter()
        if profile is not None:
            profile.enable()
        t4 = time.perf_counter()
        decision = mpc.step(k, state.mass_kg, state.energy_mj)
        t5 = time.perf_counter()
        if profile is not None:
            profile.disable()
        t6 = time.perf_counter()
        output_problem(program, decision.result)
        t7 = time.perf_counter()
        rows["every_step"].append(out.result.solve_time_s)
        if warm and k > 0:
            rows["guard"].append(t7 - t6)
            rows["program_at"].append(t1 - t0)
            rows["solve"].append(t3 - t2)
            rows["solve_inner"].append(out.result.solve_time_s)
            rows["step"].append(t5 - t4)
            rows["iterations"].append(decision.primary.iterations)
        state = plant.advance(decision.setpoint)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--arch", default=None)
    ap.add_argument("--delta", type=float, default=None)
    ap.add_argument("--cprofile", action="store_true")
    args = ap.parse_args()
    compile_kernel()
    for arch in [args.arch] if args.arch else ["parallel", "series"]:
        for delta in [args.delta] if args.delta else [60.0, 10.0]:
            prof = cProfile.Profile() if args.cprofile else None
            rows = fly(arch, delta, prof)
            print(f"{arch} delta={delta:g}: {len(rows['step'])} warm steps; first step's "
                  f"solve_time_s {rows['every_step'][0] * 1e6:.1f} us")
            for key, v in rows.items():
                scale = 1 if key == "iterations" else 1e6
                unit = "" if key == "iterations" else " us"
                print(f"  {key:<12} mean {statistics.fmean(v) * scale:8.1f}{unit}  "
                      f"median {statistics.median(v) * scale:8.1f}{unit}  "
                      f"max {max(v) * scale:8.1f}{unit}")
            if prof is not None:
                pstats.Stats(prof).sort_stats("tottime").print_stats(25)


if __name__ == "__main__":
    main()
