"""The bench's noisy closed loop flown R times: each step's ``solve_time_s`` at its minimum over
the flights (what a loaded machine's preemption touches least), averaged over the steps, the
first (cold) step included; beside it the per-step medians and the whole MPC step's minima.

    python benchmarks/warm_loop_minima.py ARCH DELTA_S FLIGHTS

Run it from two checkouts alternately (PYTHONPATH=<checkout>/src) to compare their codes.
"""

from __future__ import annotations

import sys

import numpy as np

from hybrid_em.mission import Mission
from hybrid_em.mpc import ShrinkingHorizonMPC
from hybrid_em.params import load_scenario
from hybrid_em.plant import MeasuredPlant, PredictionModelPlant, SensorNoise
from hybrid_em.studies.closed_loop import load_solver


def main() -> None:
    arch, delta, flights = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
    load_solver("admm")
    mission = Mission(load_scenario("paper", architecture=arch, sample_interval_s=delta))
    solve, whole = [], []
    for _ in range(flights):
        plant = MeasuredPlant(PredictionModelPlant(mission), SensorNoise(1.0, 0.5, 0))
        mpc = ShrinkingHorizonMPC(mission)
        state = plant.reset()
        times, walls = [], []
        while not state.final:
            decision = mpc.step(state.step, state.mass_kg, state.energy_mj)
            times.append(decision.primary.solve_time_s)
            walls.append(decision.wall_time_s)
            state = plant.advance(decision.setpoint)
        solve.append(times)
        whole.append(walls)
    t = np.array(solve) * 1e6
    w = np.array(whole) * 1e6
    mins, meds = t.min(axis=0), np.median(t, axis=0)
    print(f"{arch} delta={delta:g} s, {flights} flights: solve_time_s per-step minimum, mean "
          f"{mins.mean():.1f} us (first step {mins[0]:.0f}, the others {mins[1:].mean():.1f}); "
          f"per-step median, mean {meds.mean():.1f} us; whole MPC step per-step minimum, mean "
          f"{w.min(axis=0).mean():.1f} us")


if __name__ == "__main__":
    main()
