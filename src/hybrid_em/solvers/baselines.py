"""Baseline energy-management strategies of Section VI-B, as plans over a horizon.

- CDCS (charge-depleting, charge-sustaining): the battery at its upper power bound from the
  start until the energy reaches E_low, then the gas turbine alone.
- Conventional: no battery power at all (gas turbine only). Table II's conventional figure is
  the parallel aircraft flown this way (P_gt = P_drv).
- Constant mass: planned by ADMM with the mass frozen; see :mod:`hybrid_em.mpc`.
"""

from __future__ import annotations

import time

import numpy as np

from ..program import HorizonProgram
from ..result import SolveResult, SolverStatus
from .plan import make_result


def cdcs_plan(program: HorizonProgram) -> SolveResult:
    """Deplete the battery as fast as its bounds allow, then sustain at the lowest power."""
    t0 = time.perf_counter()
    b = program.bounds
    lo = program.energy_bounds_mj[0]
    delta = program.delta
    pb = np.empty(program.horizon)
    energy = program.initial_energy_mj
    for i in range(program.horizon):
        room = (energy - lo) / delta
        pb[i] = max(min(b.battery_power_up_mw[i], room), b.battery_power_low_mw[i])
        energy -= delta * pb[i]
    return make_result(program, "cdcs", SolverStatus.OPTIMAL, "charge-depleting heuristic", pb,
                       solve_time_s=time.perf_counter() - t0)


def conventional_plan(program: HorizonProgram) -> SolveResult:
    """The battery idle (at zero power, or its nearest bound) throughout."""
    t0 = time.perf_counter()
    b = program.bounds
    pb = np.clip(np.zeros(program.horizon), b.battery_power_low_mw, b.battery_power_up_mw)
    return make_result(program, "conventional", SolverStatus.OPTIMAL, "gas turbine only", pb,
                       solve_time_s=time.perf_counter() - t0)
