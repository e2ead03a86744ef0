"""The oracle's program (30) on Clarabel's own interface: the MPC's fallback solver.

The same epigraph chain as :mod:`.oracle` (CVXPY + Clarabel), written directly as the conic
program Clarabel solves (``A x + s = b``, ``s`` in zero, non-negative and second-order cones),
banded: the mass deviation (tonnes, as in the oracle) and the energy are variables with one-step
recursions, so the constraint matrix has O(N) non-zeros. Importing Clarabel takes ~10 ms where
CVXPY takes ~1 s, so a node can hold this fallback ready at start-up for free; the CVXPY oracle
stays the optimality oracle of the tests and the bench (tests/test_fallback.py checks the two
agree).

Variables per step: battery power P_b, fuel rate phi, mass deviation d, energy E, s >= P_b^2,
the drive power's epigraph v (>= 0 where negative drive power counts as zero, with q >= d^2
where the drive is quadratic in mass) and per architecture
- parallel: motor power u <= h^-1(P_b - a s) (with r <= sqrt(.) where the motor map is
  quadratic), gas turbine power t >= v - u, phi >= f(t);
- series: generator power y >= h(v) - (P_b - a s) (with v^2's epigraph where h is quadratic),
  gas turbine power w >= h_gen(y), phi >= f(w).
A map's quadratic enters through its non-decreasing convex extension, as in the oracle. (Where
the series motor map is quadratic and the drive power may be negative, the demand h(v) gets
that extension too; CVXPY refuses that program as not DCP.)
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np

from ..program import HorizonProgram
from ..result import SolveResult, SolverStatus
from .oracle import MASS_UNIT_KG
from .plan import failed_result, infeasibility_reason, make_result, repair_battery_plan

NAME = "oracle-direct"
"""The fallback's solver name (an oracle: the MPC does not fall back from it to itself)."""

_ZERO, _NONNEG, _SOC = 0, 1, 2


class _CscMatrix:
    """A compressed-column matrix with the attributes Clarabel reads from a
    ``scipy.sparse.csc_matrix`` (shape, indptr, indices, data), built from coordinates with
    NumPy alone; duplicate entries are summed."""

    has_canonical_format = True
    has_sorted_indices = True

    def __init__(self, shape: tuple[int, int], rows: np.ndarray, cols: np.ndarray,
                 values: np.ndarray) -> None:
        order = np.lexsort((rows, cols))
        rows, cols, values = rows[order], cols[order], values[order]
        if rows.size:
            first = np.ones(rows.size, dtype=bool)
            first[1:] = (rows[1:] != rows[:-1]) | (cols[1:] != cols[:-1])
            starts = np.flatnonzero(first)
            values = np.add.reduceat(values, starts)
            rows, cols = rows[starts], cols[starts]
        self.shape = shape
        self.indptr = np.searchsorted(cols, np.arange(shape[1] + 1)).astype(np.int64)
        self.indices = rows.astype(np.int64)
        self.data = values.astype(np.float64)
        self.nnz = int(self.data.size)


Terms = list[tuple[np.ndarray, Any]]
"""Pairs (variable indices (m,), coefficients (m,) or a scalar): the sum of coefficient times
variable, row by row."""


class _ConicProgram:
    """Rows of ``A x + s = b`` collected by cone kind, then assembled in Clarabel's order."""

    def __init__(self) -> None:
        self.n_vars = 0
        self._blocks: dict[int, list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]] = {
            _ZERO: [], _NONNEG: [], _SOC: []}

    def var(self, m: int) -> np.ndarray:
        idx = np.arange(self.n_vars, self.n_vars + m)
        self.n_vars += m
        return idx

    def _add(self, kind: int, rhs: np.ndarray, row_of: np.ndarray, terms: Terms,
             sign: float) -> None:
        rows, cols, vals = [], [], []
        for idx, coef in terms:
            rows.append(row_of[: len(idx)])
            cols.append(idx)
            vals.append(sign * np.broadcast_to(np.asarray(coef, dtype=float), (len(idx),)))
        self._blocks[kind].append((np.asarray(rhs, dtype=float), np.concatenate(rows),
                                   np.concatenate(cols), np.concatenate(vals)))

    def equal(self, terms: Terms, rhs: Any) -> None:
        """sum(terms) == rhs, row by row."""
        rhs = np.atleast_1d(np.asarray(rhs, dtype=float))
        self._add(_ZERO, rhs, np.arange(rhs.size), terms, 1.0)

    def at_most(self, terms: Terms, rhs: Any) -> None:
        """sum(terms) <= rhs, row by row."""
        rhs = np.atleast_1d(np.asarray(rhs, dtype=float))
        self._add(_NONNEG, rhs, np.arange(rhs.size), terms, 1.0)

    def cones3(self, parts: tuple[tuple[Terms, Any], tuple[Terms, Any], tuple[Terms, Any]],
               m: int) -> None:
        """m second-order cones ||(z1, z2)|| <= z0, z_k = const_k + sum(terms_k) row by row."""
        rhs = np.empty(3 * m)
        rows, cols, vals = [], [], []
        for k, (terms, const) in enumerate(parts):
            rhs[k::3] = const
            for idx, coef in terms:
                rows.append(3 * np.arange(len(idx)) + k)
                cols.append(idx)
                vals.append(-np.broadcast_to(np.asarray(coef, dtype=float), (len(idx),)))
        self._blocks[_SOC].append((rhs, np.concatenate(rows), np.concatenate(cols),
                                   np.concatenate(vals)))

    def square(self, x: np.ndarray) -> np.ndarray:
        """New variables q >= x^2: ||(q - 1, 2x)|| <= q + 1."""
        q = self.var(len(x))
        self.cones3((([(q, 1.0)], 1.0), ([(q, 1.0)], -1.0), ([(x, 2.0)], 0.0)), len(x))
        return q

    def assemble(self) -> tuple[_CscMatrix, np.ndarray, list[Any]]:
        import clarabel

        rhs, rows, cols, vals, cones = [], [], [], [], []
        offset = 0
        for kind in (_ZERO, _NONNEG, _SOC):
            size = 0
            for b, r, c, v in self._blocks[kind]:
                rhs.append(b)
                rows.append(r + offset + size)
                cols.append(c)
                vals.append(v)
                size += b.size
            if size and kind == _ZERO:
                cones.append(clarabel.ZeroConeT(size))
            elif size and kind == _NONNEG:
                cones.append(clarabel.NonnegativeConeT(size))
            elif size:
                cones.extend(clarabel.SecondOrderConeT(3) for _ in range(size // 3))
            offset += size
        a = _CscMatrix((offset, self.n_vars), np.concatenate(rows), np.concatenate(cols),
                       np.concatenate(vals))
        return a, np.concatenate(rhs), cones


def _monotone_quadratic(c: _ConicProgram, c0: float, c1: float, c2: float, x: np.ndarray,
                        y: np.ndarray) -> None:
    """y >= the non-decreasing convex extension of c0 + c1 x + c2 x^2, row by row: y >= c0 +
    c1 g + c2 g^2 with g >= max(x, vertex), where the quadratic increases. (The oracle's
    shift to the vertex, (x - vertex)^2, is the same set; this keeps the cone's entries of the
    order of x when the vertex lies far below, as a nearly linear map's does.)"""
    if c2 <= 0.0:
        c.at_most([(x, c1), (y, -1.0)], np.full(len(x), -c0))
        return
    g = c.var(len(x))
    c.at_most([(x, 1.0), (g, -1.0)], np.zeros(len(x)))
    c.at_most([(g, -1.0)], np.full(len(x), c1 / (2.0 * c2)))  # g >= -c1 / (2 c2)
    h = c.square(g)
    c.at_most([(g, c1), (h, c2), (y, -1.0)], np.full(len(x), -c0))


def _build(p: HorizonProgram) -> tuple[_ConicProgram, np.ndarray, np.ndarray]:
    """The conic program of (30) on ``p``; returns it, the objective and P_b's indices."""
    n = p.horizon
    b = p.bounds
    step = p.n_systems * p.delta
    c = _ConicProgram()
    pb, phi, dev, energy = c.var(n), c.var(n), c.var(n), c.var(n)
    # Mass deviation (tonnes): d_0 = 0, d_i = d_{i-1} - (n delta / 1000) phi_{i-1}.
    c.equal([(dev[:1], 1.0)], 0.0)
    if n > 1:
        c.equal([(dev[1:], 1.0), (dev[:-1], -1.0), (phi[:-1], step / MASS_UNIT_KG)],
                np.zeros(n - 1))
    # Energy: E_1 = E_0 - delta P_b,0, E_i = E_{i-1} - delta P_b,i-1.
    c.equal([(energy[:1], 1.0), (pb[:1], p.delta)], p.initial_energy_mj)
    if n > 1:
        c.equal([(energy[1:], 1.0), (energy[:-1], -1.0), (pb[1:], p.delta)], np.zeros(n - 1))
    lo, up = p.energy_bounds_mj
    c.at_most([(energy, 1.0)], np.full(n, up))
    c.at_most([(energy, -1.0)], np.full(n, -lo))
    c.at_most([(phi, 1.0)], b.fuel_rate_up_kg_s)
    c.at_most([(phi, -1.0)], -b.fuel_rate_low_kg_s)
    free, fixed = np.flatnonzero(~b.fixed), np.flatnonzero(b.fixed)
    if free.size:
        c.at_most([(pb[free], 1.0)], b.battery_power_up_mw[free])
        c.at_most([(pb[free], -1.0)], -b.battery_power_low_mw[free])
    if fixed.size:
        c.equal([(pb[fixed], 1.0)], b.battery_power_low_mw[fixed])
    sq = c.square(pb)
    a = 1e6 * p.resistance_ohm / p.voltage_v**2
    # Battery output power P_c = P_b - a s (concave in P_b through s >= P_b^2).
    # Drive power at the planned mass: v >= d0 + d1 d + d2 d^2, v >= 0 where it is floored.
    d0 = np.asarray(p.drive.power_mw(p.initial_mass_kg), dtype=float)
    d1 = np.asarray(p.drive.derivative_mw_per_kg(p.initial_mass_kg), dtype=float) * MASS_UNIT_KG
    d2 = np.broadcast_to(np.asarray(p.drive.eta2_mw_per_kg2, dtype=float) * MASS_UNIT_KG**2,
                         (n,))
    v = c.var(n)
    flat, curved = np.flatnonzero(d2 <= 0), np.flatnonzero(d2 > 0)
    if flat.size:
        c.at_most([(dev[flat], d1[flat]), (v[flat], -1.0)], -d0[flat])
    if curved.size:
        dev_sq = c.square(dev[curved])
        c.at_most([(dev[curved], d1[curved]), (dev_sq, d2[curved]), (v[curved], -1.0)],
                  -d0[curved])
    floor = np.flatnonzero(b.floor_drive_power)
    if floor.size:
        c.at_most([(v[floor], -1.0)], np.zeros(floor.size))
    k0, k1, k2 = (np.broadcast_to(np.asarray(x, dtype=float), (n,))
                  for x in (p.motor_map.c0, p.motor_map.c1, p.motor_map.c2))
    fm = p.fuel_map
    if p.architecture == "parallel":
        u = c.var(n)
        lin, quad = np.flatnonzero(k2 <= 0), np.flatnonzero(k2 > 0)
        if lin.size:  # u <= (P_c - k0) / k1
            c.at_most([(u[lin], 1.0), (pb[lin], -1.0 / k1[lin]), (sq[lin], a / k1[lin])],
                      -k0[lin] / k1[lin])
        if quad.size:  # u <= (r - k1) / (2 k2), r <= sqrt(k1^2 - 4 k2 k0 + 4 k2 P_c)
            kq0, kq1, kq2 = k0[quad], k1[quad], k2[quad]
            r = c.var(quad.size)
            z0 = kq1**2 - 4 * kq2 * kq0
            z: Terms = [(pb[quad], 4 * kq2), (sq[quad], -4 * kq2 * a)]
            c.cones3(((z, z0 + 1.0), (z, z0 - 1.0), ([(r, 2.0)], 0.0)), quad.size)
            c.at_most([(u[quad], 1.0), (r, -1.0 / (2 * kq2))], -kq1 / (2 * kq2))
        t = c.var(n)  # gas turbine power t >= v - u
        c.at_most([(v, 1.0), (u, -1.0), (t, -1.0)], np.zeros(n))
        _monotone_quadratic(c, float(fm.c0), float(fm.c1), float(fm.c2), t, phi)
    else:
        y = c.var(n)  # generator power y >= k0 + k1 v + k2 v^2 - P_c
        lin, quad = np.flatnonzero(k2 <= 0), np.flatnonzero(k2 > 0)
        if lin.size:
            c.at_most([(v[lin], k1[lin]), (pb[lin], -1.0), (sq[lin], a), (y[lin], -1.0)],
                      -k0[lin])
        if quad.size:
            v_sq = c.square(v[quad])
            c.at_most([(v[quad], k1[quad]), (v_sq, k2[quad]), (pb[quad], -1.0),
                       (sq[quad], a), (y[quad], -1.0)], -k0[quad])
        gm = p.generator_map
        w = c.var(n)
        _monotone_quadratic(c, float(gm.c0), float(gm.c1), float(gm.c2), y, w)
        _monotone_quadratic(c, float(fm.c0), float(fm.c1), float(fm.c2), w, phi)
    objective = np.zeros(c.n_vars)
    objective[phi] = step
    return c, objective, pb


def _status(clarabel: Any, status: Any) -> SolverStatus:
    s = clarabel.SolverStatus
    if status == s.Solved:
        return SolverStatus.OPTIMAL
    if status == s.AlmostSolved:
        return SolverStatus.INACCURATE
    if status in (s.PrimalInfeasible, s.AlmostPrimalInfeasible):
        return SolverStatus.INFEASIBLE
    if status == s.MaxIterations:
        return SolverStatus.MAX_ITERATIONS
    if status == s.MaxTime:
        return SolverStatus.TIME_LIMIT
    return SolverStatus.ERROR


def load() -> float:
    """Import Clarabel and solve a 6-step instance once (what a first fallback would otherwise
    pay); returns the seconds it took."""
    from ..mission import Mission
    from ..params import Scenario

    t0 = time.perf_counter()
    solve_fallback(Mission(Scenario(sample_interval_s=600.0)).program)
    return time.perf_counter() - t0


def solve_fallback(program: HorizonProgram, time_limit_s: float | None = None) -> SolveResult:
    """Solve (30) with Clarabel on the banded conic formulation; the plan is re-simulated like
    every other solver's. ``solve_time_s`` covers the build and the solve; ``backend_time_s``
    is Clarabel's own solve time. ``time_limit_s``: Clarabel's wall-clock limit (no plan when
    it is hit)."""
    import clarabel

    start = time.perf_counter()
    reason = infeasibility_reason(program)
    if reason is not None:
        return failed_result(program, NAME, SolverStatus.INFEASIBLE, reason,
                             solve_time_s=time.perf_counter() - start)
    conic, objective, pb = _build(program)
    a, rhs, cones = conic.assemble()
    empty = _CscMatrix((conic.n_vars, conic.n_vars), np.zeros(0, dtype=np.int64),
                       np.zeros(0, dtype=np.int64), np.zeros(0))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    if time_limit_s is not None:
        settings.time_limit = float(time_limit_s)
    try:
        solution = clarabel.DefaultSolver(empty, objective, a, rhs, cones, settings).solve()
    except Exception as exc:  # noqa: BLE001 - Clarabel raises plain exceptions
        return failed_result(program, NAME, SolverStatus.ERROR, f"Clarabel failed: {exc}",
                             solve_time_s=time.perf_counter() - start)
    elapsed = time.perf_counter() - start
    status = _status(clarabel, solution.status)
    iterations = int(solution.iterations)
    own = float(solution.solve_time)
    backend = own if math.isfinite(own) else float("nan")
    label = f"Clarabel: {solution.status}"
    if status not in (SolverStatus.OPTIMAL, SolverStatus.INACCURATE):
        return failed_result(program, NAME, status, label, iterations=iterations,
                             solve_time_s=elapsed, backend_time_s=backend)
    x = np.asarray(solution.x, dtype=float)
    if not np.all(np.isfinite(x[pb])):
        return failed_result(program, NAME, SolverStatus.ERROR, f"{label}, non-finite plan",
                             iterations=iterations, solve_time_s=elapsed, backend_time_s=backend)
    # Interior-point iterates sit a hair inside or outside the bounds: clip to them.
    plan = repair_battery_plan(program, x[pb])
    result = make_result(program, NAME, status, label, plan, iterations=iterations,
                         solve_time_s=elapsed, objective_iterate_kg=float(solution.obj_val))
    return dataclasses.replace(result, backend_time_s=backend)
