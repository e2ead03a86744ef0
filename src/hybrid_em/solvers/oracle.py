"""The convex program (30) in CVXPY, solved by an interior-point method: the optimality oracle.

The formulation is DCP through an epigraph chain of monotone convex maps:
phi >= f(t), t >= P_drv(m) - u(P_b) (parallel, u = h^-1 o g^-1 concave), or
phi >= f(w), w >= h_gen(y), y >= h(P_drv(m)) - g^-1(P_b) (series). The mass enters as the
deviation from m(k delta) in tonnes so that every coefficient is of order one.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings

import numpy as np

from ..program import HorizonProgram
from ..result import SolveResult, SolverStatus
from .plan import failed_result, infeasibility_reason, make_result, repair_battery_plan

MASS_UNIT_KG = 1000.0


def _monotone_quadratic(cp, c0: float, c1: float, c2: float, x):  # type: ignore[no-untyped-def]
    """Non-decreasing convex extension of c0 + c1 x + c2 x^2 as a DCP expression of x."""
    if c2 <= 0.0:
        return c0 + c1 * x
    xv = -c1 / (2.0 * c2)
    return (c0 + c1 * xv + c2 * xv * xv) + c2 * cp.square(cp.pos(x - xv))


def solve_oracle(program: HorizonProgram, solver: str = "CLARABEL",
                 **solver_options: object) -> SolveResult:
    """Solve (30) with CVXPY; the plan is re-simulated like every other solver's.

    ``solve_time_s`` covers CVXPY's model build and compilation and the solve;
    ``backend_time_s`` is the backend's own solve time (``problem.solver_stats.solve_time``).
    """
    import cvxpy as cp

    start = time.perf_counter()
    name = f"oracle-{solver.lower()}"
    reason = infeasibility_reason(program)
    if reason is not None:
        return failed_result(program, name, SolverStatus.INFEASIBLE, reason,
                             solve_time_s=time.perf_counter() - start)
    p = program
    n = p.horizon
    b = p.bounds
    step = p.n_systems * p.delta
    pb = cp.Variable(n, name="battery_power_mw")
    phi = cp.Variable(n, name="fuel_rate_kg_s")
    # Mass deviation (tonnes): d_i = -(n delta / 1000) * sum_{l<i} phi_l.
    burnt = cp.cumsum(phi)
    d = -(step / MASS_UNIT_KG) * cp.hstack([np.zeros(1), burnt[:-1]]) if n > 1 else \
        cp.Constant(np.zeros(1))
    d0 = p.drive.power_mw(p.initial_mass_kg)
    d1 = p.drive.derivative_mw_per_kg(p.initial_mass_kg) * MASS_UNIT_KG
    d2 = p.drive.eta2_mw_per_kg2 * MASS_UNIT_KG**2
    drive = d0 + cp.multiply(d1, d) + cp.multiply(d2, cp.square(d))
    floor = b.floor_drive_power
    if np.all(floor):
        drive = cp.pos(drive)
    elif np.any(floor):
        drive = cp.multiply(floor.astype(float), cp.pos(drive)) + cp.multiply(
            (~floor).astype(float), drive)
    a = 1e6 * p.resistance_ohm / p.voltage_v**2
    pc = pb - a * cp.square(pb)
    k0, k1, k2 = (np.asarray(c, dtype=float) for c in (p.motor_map.c0, p.motor_map.c1,
                                                       p.motor_map.c2))
    cons = []
    if p.architecture == "parallel":
        u = cp.Variable(n, name="motor_power_mw")
        quad = k2 > 0
        if np.any(~quad):
            idx = np.flatnonzero(~quad)
            cons.append(u[idx] <= cp.multiply(1.0 / k1[idx], pc[idx] - k0[idx]))
        if np.any(quad):
            idx = np.flatnonzero(quad)
            root = cp.sqrt(k1[idx] ** 2 - 4 * k2[idx] * k0[idx]
                           + cp.multiply(4 * k2[idx], pc[idx]))
            cons.append(u[idx] <= cp.multiply(1.0 / (2 * k2[idx]), root - k1[idx]))
        t = cp.Variable(n, name="gas_turbine_power_mw")
        cons.append(t >= drive - u)
        fm = p.fuel_map
        cons.append(phi >= _monotone_quadratic(cp, float(fm.c0), float(fm.c1), float(fm.c2), t))
    else:
        if np.any(k2 > 0):
            demand = k0 + cp.multiply(k1, drive) + cp.multiply(k2, cp.square(drive))
        else:
            demand = k0 + cp.multiply(k1, drive)
        y = cp.Variable(n, name="generator_power_mw")
        cons.append(y >= demand - pc)
        gm = p.generator_map
        w = cp.Variable(n, name="gas_turbine_power_mw")
        cons.append(w >= _monotone_quadratic(cp, float(gm.c0), float(gm.c1), float(gm.c2), y))
        fm = p.fuel_map
        cons.append(phi >= _monotone_quadratic(cp, float(fm.c0), float(fm.c1), float(fm.c2), w))
    energy = p.initial_energy_mj - p.delta * cp.cumsum(pb)
    lo, up = p.energy_bounds_mj
    cons += [energy >= lo, energy <= up, phi >= b.fuel_rate_low_kg_s, phi <= b.fuel_rate_up_kg_s]
    free = np.flatnonzero(~b.fixed)
    fixed = np.flatnonzero(b.fixed)
    if free.size:
        cons += [pb[free] >= b.battery_power_low_mw[free], pb[free] <= b.battery_power_up_mw[free]]
    if fixed.size:
        cons.append(pb[fixed] == b.battery_power_low_mw[fixed])
    problem = cp.Problem(cp.Minimize(step * cp.sum(phi)), cons)
    try:
        with warnings.catch_warnings():  # the status says it, and the result carries it
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            problem.solve(solver=solver, **solver_options)
    except cp.error.SolverError as exc:
        return failed_result(p, name, SolverStatus.ERROR, f"solver failed: {exc}",
                             solve_time_s=time.perf_counter() - start)
    elapsed = time.perf_counter() - start
    stats = problem.solver_stats
    iterations = int(stats.num_iters or 0) if stats is not None else 0
    own = stats.solve_time if stats is not None else None
    backend = float(own) if own is not None and math.isfinite(own) else float("nan")
    if problem.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        return failed_result(p, name, SolverStatus.INFEASIBLE,
                             f"{solver} reports the program infeasible", iterations=iterations,
                             solve_time_s=elapsed, backend_time_s=backend)
    if problem.status == cp.USER_LIMIT:  # Clarabel's iteration or time limit (no plan)
        limited = SolverStatus.TIME_LIMIT if "time_limit" in solver_options \
            else SolverStatus.MAX_ITERATIONS
        return failed_result(p, name, limited, f"{solver} status {problem.status}",
                             iterations=iterations, solve_time_s=elapsed, backend_time_s=backend)
    if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or pb.value is None:
        return failed_result(p, name, SolverStatus.ERROR, f"{solver} status {problem.status}",
                             iterations=iterations, solve_time_s=elapsed, backend_time_s=backend)
    status = SolverStatus.OPTIMAL if problem.status == cp.OPTIMAL else SolverStatus.INACCURATE
    # Interior-point iterates sit a hair inside or outside the bounds: clip to them.
    plan = repair_battery_plan(p, pb.value)
    result = make_result(p, name, status, f"{solver}: {problem.status}", plan,
                         iterations=iterations, solve_time_s=elapsed,
                         objective_iterate_kg=float(problem.value))
    return dataclasses.replace(result, backend_time_s=backend)
