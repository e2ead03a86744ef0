"""The nonconvex program (15)/(16) solved directly: the paper's general-purpose NLP comparison.

Section VI-C solves the original problem with a general-purpose NLP solver, "retaining only
assumption 1) from section IV": the flight profile (v, gamma) is prescribed and the loss maps are
the monotone convex quadratics with a-priori coefficients. Everything the convex program (30) gets
from assumptions 2) and 3) is undone here:

- the angle of attack alpha_i is a decision variable and the lift balance (11) an equality
  constraint; the drive power is (12) with C_D(alpha), not the quadratic in mass of eq. (26);
- the power balance (13)/(14) is an equality between the component powers (no relaxation (27));
- the battery nonlinearity stays in the energy dynamics, E_{i+1} = E_i - g(h(P_em,i)) delta
  (parallel) or E_{i+1} = E_i - g(P_c,i) delta (series): no change of variables to P_b;
- the mass dynamics m_{i+1} = m_i - n f(P_gt,i) delta are equality constraints.

Decision variables per step: P_gt and P_em (parallel) or P_gen and P_c (series), m_i, E_{i+1}
and alpha_i. Definitions that merely name an expression (P_drv from (12), P_el = h(P_drv),
P_gt = h_gen(P_gen)) are substituted rather than carried as extra equalities.

Choices, each documented where it is made:
- The thrust's vertical component T sin(alpha) in (11) is neglected by default, as in eq. (26),
  so the NLP and (30) share one model and their difference measures the relaxation and the
  solver alone. ``NlpSettings(thrust_lift=True)`` keeps it, with T = n P_drv / (v cos(alpha))
  (from P_drv = T v cos(alpha), the drive power being thrust times airspeed).
- The bounds are those of the program instance: gas turbine power from the fuel-rate bounds,
  motor (parallel) or battery output power (series) from the battery-power bounds, so both
  solvers search the same set; the angle-of-attack range is checked a posteriori, as Section
  IV-B says, unless ``enforce_alpha_bounds``.
- Descent: where the drive power can be negative over the reachable mass range, the propulsor
  recovers nothing (windmilling off), so the sources must deliver at least max(P_drv, 0); this is
  written as two smooth inequalities (exact at any optimum, since surplus power costs fuel or
  battery energy for nothing). With windmilling, the steps whose prior drive power is negative
  have their battery power fixed as in (30).

Solvers: IPOPT (the one CasADi ships, with MUMPS) by default, on CasADi expressions of the
program (exact first and second derivatives; m and E are variables and each step's dynamics one
equality, so the Jacobian and the Lagrangian's Hessian are banded); scipy's SLSQP with the
analytic Jacobians of ``_Nlp`` as ``NlpSettings(method="slsqp")``. Both reach the same optimum
on every instance of tests/test_nlp.py (fuel within 1e-6 relative); IPOPT in ~15-20 iterations
and tens of milliseconds at N = 60, SLSQP in ~35 and ~0.6 s.

Without ``thrust_lift`` the lift balance gives alpha(m) exactly, so P_drv(m, alpha(m)) is eq. (26)
and a plan's fuel re-simulated through the program (``plan.make_result``) is the NLP's own
objective: the fuel figures are directly comparable with the convex solvers'.

For a problem-v1 instance (no aerodynamic data) ``NlpInputs.from_program`` builds the same NLP
with the drive power of eq. (26) and no alpha: assumptions 1) and 2), but still no relaxation
and no change of variables.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from scipy.optimize import Bounds, minimize

from .. import battery
from ..aircraft import air_density_kg_m3, kinetic_rate_m2_s3
from ..program import HorizonProgram
from ..result import SolveResult, SolverStatus
from .blas import single_threaded
from .plan import failed_result, infeasibility_reason, make_result, repair_battery_plan

if TYPE_CHECKING:
    from ..mission import Mission

SOLVER_NAMES = {"ipopt": "nlp-ipopt", "slsqp": "nlp-slsqp"}
"""The ``solver`` field of a result, per method."""
SOLVER_NAME = SOLVER_NAMES["ipopt"]
"""The default method's."""
Method = Literal["ipopt", "slsqp"]
StartPlan = Literal["cdcs", "uniform"]
_DEG = math.pi / 180.0
OBJECTIVE_UNIT_FRACTION = 0.01
"""The objective is counted in this fraction of n*delta*beta1 kg (the fuel of one step at 1 MW
of turbine power). SLSQP starts its quasi-Newton Hessian at the identity, while the curvature
the problem really has (battery losses, ~2R/U^2 per MW^2) is small: a small unit brings the two
closer. Measured at delta = 60 s (paper set, parallel): fraction 1 -> 184 iterations, 0.1 -> 87,
0.03 -> 53, 0.01 -> 35, 0.003 -> 28, 0.001 -> occasional line-search failures."""


@dataclass(frozen=True)
class NlpSettings:
    """Settings of the direct NLP solve: IPOPT through CasADi (exact first and second
    derivatives, sparse) by default, or scipy's SLSQP with analytic Jacobians."""

    method: Method = "ipopt"
    """'ipopt' (CasADi's IPOPT with MUMPS) or 'slsqp' (scipy, dense quasi-Newton)."""
    max_iterations: int = 500
    """Iterations (IPOPT's, or SLSQP's major ones) before MAX_ITERATIONS is reported."""
    tolerance: float = 1e-8
    """IPOPT's tol (its scaled KKT error) or SLSQP's ftol (objective change and summed
    constraint violation); both in scaled units: objective in OBJECTIVE_UNIT_FRACTION *
    n*delta*beta1 kg, about 0.2 kg at delta = 60 s; constraints in MW or degrees."""
    thrust_lift: bool = False
    """Keep T sin(alpha) in the lift balance (11); off by default to share (30)'s model."""
    enforce_alpha_bounds: bool = False
    """Impose the aircraft's angle-of-attack range as bounds (else checked a posteriori)."""
    start: StartPlan = "uniform"
    """Initial battery plan: 'uniform' spreads the usable energy evenly over the horizon;
    'cdcs' spends it at the upper bound first (Section V's heuristic)."""

    def __post_init__(self) -> None:
        if isinstance(self.max_iterations, bool) or not isinstance(self.max_iterations, int) or (
                self.max_iterations < 1):
            raise ValueError(f"max_iterations={self.max_iterations!r}: must be an integer >= 1")
        if not (math.isfinite(self.tolerance) and self.tolerance > 0):
            raise ValueError(f"tolerance={self.tolerance!r}: must be a finite number > 0")
        if self.method not in SOLVER_NAMES:
            raise ValueError(f"method={self.method!r}: must be 'ipopt' or 'slsqp'")
        if self.start not in ("cdcs", "uniform"):
            raise ValueError(f"start={self.start!r}: must be 'cdcs' or 'uniform'")


@dataclass(frozen=True)
class AeroData:
    """Per-step aerodynamic data of the prescribed profile (arrays of the horizon's length)."""

    airspeed_m_s: np.ndarray
    flight_path_angle_rad: np.ndarray
    lift_load_m_s2: np.ndarray
    """v * Delta(gamma) + g cos(gamma): lift per unit mass that (11) requires."""
    kinetic_rate_m2_s3: np.ndarray
    """Specific kinetic power of (12), per the scenario's kinetic_term option."""
    density_kg_m3: np.ndarray
    gravity_m_s2: float
    wing_area_m2: float
    lift_b0: float
    lift_b1_per_deg: float
    drag_a0: float
    drag_a1_per_deg: float
    drag_a2_per_deg2: float
    alpha_range_deg: tuple[float, float]

    def tail(self, k: int) -> AeroData:
        arrays = {f.name: getattr(self, f.name)[k:] for f in dataclasses.fields(self)
                  if isinstance(getattr(self, f.name), np.ndarray)}
        return dataclasses.replace(self, **arrays)


@dataclass(frozen=True)
class NlpInputs:
    """What the NLP needs: the program instance (bounds, maps, state) and, unless the drive
    power is to be taken from eq. (26), the profile's aerodynamic data."""

    program: HorizonProgram
    aero: AeroData | None = None

    @classmethod
    def from_program(cls, program: HorizonProgram) -> NlpInputs:
        """Drive power from the program's eq. (26) coefficients: no alpha variables."""
        return cls(program, None)

    @classmethod
    def from_mission(cls, mission: Mission, step: int = 0,
                     initial_mass_kg: float | None = None,
                     initial_energy_mj: float | None = None) -> NlpInputs:
        """The shrinking-horizon instance at step k of a mission, with alpha as variables."""
        s = mission.scenario
        program = mission.program
        mass = program.initial_mass_kg if initial_mass_kg is None else float(initial_mass_kg)
        energy = (program.initial_energy_mj if initial_energy_mj is None
                  else float(initial_energy_mj))
        if step != 0 or mass != program.initial_mass_kg or energy != program.initial_energy_mj:
            program = mission.program_at(step, mass, energy)
        prof = mission.profile
        ac = s.aircraft
        gamma = prof.flight_path_angle_rad
        aero = AeroData(
            airspeed_m_s=prof.airspeed_m_s,
            flight_path_angle_rad=gamma,
            lift_load_m_s2=(prof.airspeed_m_s * prof.flight_path_angle_rate_rad_s
                            + ac.gravity_m_s2 * np.cos(gamma)),
            kinetic_rate_m2_s3=kinetic_rate_m2_s3(prof, s.options),
            density_kg_m3=air_density_kg_m3(prof, s.options),
            gravity_m_s2=ac.gravity_m_s2, wing_area_m2=ac.wing_area_m2,
            lift_b0=ac.lift_b0, lift_b1_per_deg=ac.lift_b1_per_deg, drag_a0=ac.drag_a0,
            drag_a1_per_deg=ac.drag_a1_per_deg, drag_a2_per_deg2=ac.drag_a2_per_deg2,
            alpha_range_deg=ac.alpha_range_deg,
        ).tail(step)
        return cls(program, aero)


# --------------------------------------------------------------------------- the NLP itself


class _Nlp:
    """Index layout, scaling, constraints and Jacobians of one instance.

    The full vector z holds, in physical units, blocks of N entries: p1 (P_gt | P_gen),
    p2 (P_em | P_c), m (m_0 .. m_{N-1}, kg), e (E_1 .. E_N, MJ) and, with aerodynamic data,
    a (alpha, deg). The optimiser sees x = z / unit on the free entries only (m_0 and the
    windmilling-fixed battery entries are constants). Units are chosen so that every constraint
    coefficient is of order one: mass in n*delta*beta1 kg (one step's fuel per MW of turbine
    power), energy in delta MJ (one step at 1 MW).
    """

    def __init__(self, inputs: NlpInputs, settings: NlpSettings) -> None:
        p = inputs.program
        self.p = p
        self.aero = inputs.aero
        self.settings = settings
        self.series = p.architecture == "series"
        n = p.horizon
        self.n = n
        if self.aero is not None and len(self.aero.airspeed_m_s) != n:
            raise ValueError(f"aero data has {len(self.aero.airspeed_m_s)} steps, program {n}")
        blocks = ["p1", "p2", "m", "e"] + (["a"] if self.aero is not None else [])
        self.off = {b: j * n for j, b in enumerate(blocks)}
        self.nz = len(blocks) * n
        self.beta1 = float(np.asarray(p.fuel_map.c1))
        self.mass_unit = p.n_systems * p.delta * self.beta1
        unit = np.ones(self.nz)
        unit[self._s("m")] = self.mass_unit
        unit[self._s("e")] = p.delta
        self.unit = unit
        self.obj_scale = p.n_systems * p.delta * self.beta1 * OBJECTIVE_UNIT_FRACTION
        b = p.bounds
        self.bounds = b
        # Gas turbine power bounds from the fuel-rate bounds (the fuel map is increasing there).
        gt_lo = p.fuel_map.inverse(b.fuel_rate_low_kg_s)
        gt_up = p.fuel_map.inverse(b.fuel_rate_up_kg_s)
        pc_lo = battery.output_power_mw(b.battery_power_low_mw, p.voltage_v, p.resistance_ohm)
        pc_up = battery.output_power_mw(b.battery_power_up_mw, p.voltage_v, p.resistance_ohm)
        if self.series:
            p1_lo, p1_up = p.generator_map.inverse(gt_lo), p.generator_map.inverse(gt_up)
            p2_lo, p2_up = pc_lo, pc_up
        else:
            p1_lo, p1_up = gt_lo, gt_up
            p2_lo, p2_up = p.motor_map.inverse(pc_lo), p.motor_map.inverse(pc_up)
        lo = np.full(self.nz, -np.inf)
        up = np.full(self.nz, np.inf)
        lo[self._s("p1")], up[self._s("p1")] = p1_lo, p1_up
        lo[self._s("p2")], up[self._s("p2")] = p2_lo, np.maximum(p2_up, p2_lo)
        # Mass: no lower than burning fuel at the turbine's maximum on every step before.
        step = p.n_systems * p.delta
        m_min = p.initial_mass_kg - step * np.concatenate(
            ([0.0], np.cumsum(b.fuel_rate_up_kg_s[:-1])))
        self.m_min = m_min
        lo[self._s("m")], up[self._s("m")] = m_min, p.initial_mass_kg
        lo[self._s("e")], up[self._s("e")] = p.energy_bounds_mj
        if self.aero is not None and settings.enforce_alpha_bounds:
            lo[self._s("a")], up[self._s("a")] = self.aero.alpha_range_deg
        self.z_lo, self.z_up = lo, up
        # Fixed entries: the initial mass and the windmilling steps' battery entry.
        fixed = np.zeros(self.nz, dtype=bool)
        z_fixed = np.zeros(self.nz)
        fixed[self.off["m"]] = True
        z_fixed[self.off["m"]] = p.initial_mass_kg
        idx = self.off["p2"] + np.flatnonzero(b.fixed)
        fixed[idx] = True
        z_fixed[idx] = p2_lo[b.fixed]
        # Entries whose bounds coincide (e.g. no motor power on a descent step) are constants.
        pinned = ~fixed & (lo >= up)
        fixed |= pinned
        z_fixed[pinned] = lo[pinned]
        self.fixed = fixed
        self.z_fixed = z_fixed
        self.free = np.flatnonzero(~fixed)
        # Descent steps: drive power negative somewhere over the reachable mass range.
        d_hi = p.drive.power_mw(p.initial_mass_kg)
        d_lo = p.drive.power_mw(m_min)
        eta2 = np.asarray(p.drive.eta2_mw_per_kg2, dtype=float)
        curved = eta2 > 0.0
        vertex = np.where(curved, -p.drive.eta1_mw_per_kg / (2.0 * np.where(curved, eta2, 1.0)),
                          p.initial_mass_kg)
        vertex = np.clip(vertex, m_min, p.initial_mass_kg)
        d_min = np.minimum(np.minimum(d_hi, d_lo), p.drive.power_mw(vertex))
        self.descent = (d_min < 0.0) | b.fixed
        self.floored = self.descent & ~b.fixed
        self.demand_steps = np.flatnonzero(~self.descent)
        self.descent_steps = np.flatnonzero(self.descent)
        self.floored_steps = np.flatnonzero(self.floored)

    # ------------------------------------------------------------------ layout helpers

    def _s(self, block: str) -> slice:
        o = self.off[block]
        return slice(o, o + self.n)

    def z_of(self, x: np.ndarray) -> np.ndarray:
        z = self.z_fixed.copy()
        z[self.free] = x * self.unit[self.free]
        return z

    def x_of(self, z: np.ndarray) -> np.ndarray:
        return z[self.free] / self.unit[self.free]

    def _cols(self, jac_z: np.ndarray) -> np.ndarray:
        """Jacobian with respect to z (rows x nz) to the optimiser's x."""
        return jac_z[:, self.free] * self.unit[self.free]

    def split(self, z: np.ndarray) -> tuple[np.ndarray, ...]:
        parts = [z[self._s(b)] for b in ("p1", "p2", "m", "e")]
        alpha = z[self._s("a")] if self.aero is not None else np.zeros(self.n)
        return (*parts, alpha)

    # ------------------------------------------------------------------ model pieces

    def drive(self, m: np.ndarray, alpha: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """P_drv per system (MW) and its partial derivatives in m (kg) and alpha (deg)."""
        p = self.p
        if self.aero is None:
            return (p.drive.power_mw(m), p.drive.derivative_mw_per_kg(m), np.zeros(self.n))
        a = self.aero
        scale = 1.0 / (p.n_systems * 1e6)
        v = a.airspeed_m_s
        dyn = 0.5 * a.density_kg_m3 * a.wing_area_m2 * v**3 * scale
        c_m = (a.kinetic_rate_m2_s3 + a.gravity_m_s2 * np.sin(a.flight_path_angle_rad) * v) * scale
        c_d = a.drag_a0 + (a.drag_a1_per_deg + a.drag_a2_per_deg2 * alpha) * alpha
        return (c_m * m + dyn * c_d, c_m, dyn * (a.drag_a1_per_deg + 2 * a.drag_a2_per_deg2
                                                 * alpha))

    def lift(self, m: np.ndarray, alpha: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Residual of (11) in degrees of alpha, with its partials in m and alpha."""
        a = self.aero
        assert a is not None
        q_lift = 0.5 * a.density_kg_m3 * a.wing_area_m2 * a.airspeed_m_s**2 * a.lift_b1_per_deg
        r = m * a.lift_load_m_s2 / q_lift - a.lift_b0 / a.lift_b1_per_deg - alpha
        r_m = a.lift_load_m_s2 / q_lift
        r_a = -np.ones(self.n)
        if self.settings.thrust_lift:
            d, d_m, d_a = self.drive(m, alpha)
            k = self.p.n_systems * 1e6 / a.airspeed_m_s / q_lift
            t = np.tan(alpha * _DEG)
            r = r - k * d * t
            r_m = r_m - k * d_m * t
            r_a = r_a - k * (d_a * t + d * (1.0 + t * t) * _DEG)
        return r, r_m, r_a

    def demand(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Power the sources must balance: P_drv (parallel) or P_el = h(P_drv) (series)."""
        if not self.series:
            return d, np.ones_like(d)
        h, h1, _ = self.p.motor_map.monotone(d)
        return h, h1

    def gas_turbine(self, p1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if not self.series:
            return p1, np.ones_like(p1)
        gen = self.p.generator_map
        return gen(p1), gen.c1 + 2.0 * gen.c2 * p1

    def battery_chemical(self, p2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """P_b and dP_b/dp2: g(h(P_em)) (parallel) or g(P_c) (series)."""
        p = self.p
        if self.series:
            pc, pc1 = p2, np.ones_like(p2)
        else:
            pc = p.motor_map(p2)
            pc1 = p.motor_map.c1 + 2.0 * p.motor_map.c2 * p2
        k = battery.max_output_power_mw(p.voltage_v, p.resistance_ohm) * 4.0
        disc = np.maximum(1.0 - 4.0 * pc / k, 1e-12)
        pb = battery.chemical_power_mw(np.minimum(pc, k / 4.0), p.voltage_v, p.resistance_ohm)
        return pb, pc1 / np.sqrt(disc)

    # ------------------------------------------------------------------ objective

    def objective(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        z = self.z_of(x)
        p1 = z[self._s("p1")]
        gt, gt1 = self.gas_turbine(p1)
        fm = self.p.fuel_map
        phi = fm(gt)
        grad = np.zeros(self.nz)
        grad[self._s("p1")] = (fm.c1 + 2.0 * fm.c2 * gt) * gt1
        step = self.p.n_systems * self.p.delta
        return (step * float(np.sum(phi)) / self.obj_scale,
                step * grad[self.free] * self.unit[self.free] / self.obj_scale)

    def fuel_kg(self, z: np.ndarray) -> float:
        gt, _ = self.gas_turbine(z[self._s("p1")])
        return self.p.n_systems * self.p.delta * float(np.sum(self.p.fuel_map(gt)))

    # ------------------------------------------------------------------ constraints

    def equalities(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        z = self.z_of(x)
        p1, p2, m, e, alpha = self.split(z)
        n = self.n
        rows: list[np.ndarray] = []
        jacs: list[np.ndarray] = []
        ar = np.arange(n)
        d, d_m, d_a = self.drive(m, alpha)
        if self.aero is not None:
            r, r_m, r_a = self.lift(m, alpha)
            jac = np.zeros((n, self.nz))
            jac[ar, self.off["m"] + ar] = r_m
            jac[ar, self.off["a"] + ar] = r_a
            rows.append(r)
            jacs.append(jac)
        # Power balance (13)/(14) on the steps with positive drive power.
        idx = self.demand_steps
        if idx.size:
            row, jac = self._balance(idx, p1, p2, d, d_m, d_a)
            rows.append(row)
            jacs.append(jac)
        # Mass dynamics (5), scaled to MW of turbine power: m_{i+1} - m_i + n delta f(P_gt).
        if n > 1:
            gt, gt1 = self.gas_turbine(p1)
            fm = self.p.fuel_map
            f_val = fm(gt)
            f_der = (fm.c1 + 2.0 * fm.c2 * gt) * gt1
            k = np.arange(n - 1)
            jac = np.zeros((n - 1, self.nz))
            jac[k, self.off["m"] + k + 1] = 1.0 / self.mass_unit
            jac[k, self.off["m"] + k] = -1.0 / self.mass_unit
            jac[k, self.off["p1"] + k] = f_der[:-1] / self.beta1
            rows.append((m[1:] - m[:-1]) / self.mass_unit + f_val[:-1] / self.beta1)
            jacs.append(jac)
        # Energy dynamics (6) with the battery nonlinearity, in MW.
        pb, pb1 = self.battery_chemical(p2)
        delta = self.p.delta
        prev = np.concatenate(([self.p.initial_energy_mj], e[:-1]))
        jac = np.zeros((n, self.nz))
        jac[ar, self.off["e"] + ar] = 1.0 / delta
        jac[ar[1:], self.off["e"] + ar[:-1]] = -1.0 / delta
        jac[ar, self.off["p2"] + ar] = pb1
        rows.append((e - prev) / delta + pb)
        jacs.append(jac)
        return np.concatenate(rows), self._cols(np.vstack(jacs))

    def _balance(self, idx: np.ndarray, p1: np.ndarray, p2: np.ndarray, d: np.ndarray,
                 d_m: np.ndarray, d_a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sources minus demand, P1 + P2 - demand(P_drv), on steps idx, with its Jacobian."""
        dem, dem1 = self.demand(d)
        k = np.arange(idx.size)
        jac = np.zeros((idx.size, self.nz))
        jac[k, self.off["p1"] + idx] = 1.0
        jac[k, self.off["p2"] + idx] = 1.0
        jac[k, self.off["m"] + idx] = -dem1[idx] * d_m[idx]
        if self.aero is not None:
            jac[k, self.off["a"] + idx] = -dem1[idx] * d_a[idx]
        return p1[idx] + p2[idx] - dem[idx], jac

    def inequalities(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Descent steps: the sources deliver at least the demand at P_drv and (windmilling
        off) at zero drive power, i.e. at least the demand at max(P_drv, 0)."""
        z = self.z_of(x)
        p1, p2, m, _, alpha = self.split(z)
        idx = self.descent_steps
        d, d_m, d_a = self.drive(m, alpha)
        row, jac = self._balance(idx, p1, p2, d, d_m, d_a)
        rows = [row]
        jacs = [jac]
        fl = self.floored_steps
        if fl.size:
            zero_dem, _ = self.demand(np.zeros(self.n))
            k = np.arange(fl.size)
            jac = np.zeros((fl.size, self.nz))
            jac[k, self.off["p1"] + fl] = 1.0
            jac[k, self.off["p2"] + fl] = 1.0
            rows.append(p1[fl] + p2[fl] - zero_dem[fl])
            jacs.append(jac)
        return np.concatenate(rows), self._cols(np.vstack(jacs))

    def kkt_residuals(self, x: np.ndarray, lam: np.ndarray | None) -> tuple[float, float]:
        """Largest constraint violation (scaled: MW or degrees) and the stationarity residual
        max|grad f - J^T lambda| over the variables off their bounds, relative to max|grad f|
        (lambda: the solver's multipliers of the equalities then the inequalities, signed so
        that grad f = J^T lambda at a KKT point; NaN without them)."""
        eq, j_eq = self.equalities(x)
        viol = float(np.max(np.abs(eq), initial=0.0))
        jacs = [j_eq]
        if self.descent_steps.size:
            ineq, j_in = self.inequalities(x)
            viol = max(viol, float(np.max(-ineq, initial=0.0)))
            jacs.append(j_in)
        _, grad = self.objective(x)
        jac = np.vstack(jacs)
        if lam is None or len(lam) != jac.shape[0]:
            return viol, float("nan")
        b = self.x_bounds()
        margin = 1e-7 * np.maximum(1.0, np.abs(x))
        with np.errstate(invalid="ignore"):
            inside = (x - b.lb > margin) & (b.ub - x > margin)
        r = grad - jac.T @ np.asarray(lam)
        scale = max(float(np.max(np.abs(grad), initial=0.0)), 1e-300)
        return viol, float(np.max(np.abs(r[inside]), initial=0.0)) / scale

    # ------------------------------------------------------------------ start and read-out

    def alpha_for(self, m: np.ndarray) -> np.ndarray:
        """Angle of attack satisfying (11) at mass m (Newton steps when thrust lifts too)."""
        a = self.aero
        assert a is not None
        alpha = np.zeros(self.n)
        for _ in range(20):
            r, _, r_a = self.lift(m, alpha)
            step = r / r_a
            alpha = alpha - step
            if float(np.max(np.abs(step))) < 1e-13:
                break
        return alpha

    def start_point(self, battery_power_mw: np.ndarray) -> np.ndarray:
        """A point of the NLP from a battery plan: fly it, then read off every variable."""
        p = self.p
        pb = repair_battery_plan(p, battery_power_mw)
        traj = p.simulate(pb)
        m = traj.mass_kg.copy()
        alpha = self.alpha_for(m) if self.aero is not None else np.zeros(self.n)
        pc = battery.output_power_mw(pb, p.voltage_v, p.resistance_ohm)
        d, _, _ = self.drive(m, alpha)
        d_eff = np.where(self.floored, np.maximum(d, 0.0), d)
        dem, _ = self.demand(d_eff)
        lo, up = self.z_lo, self.z_up
        p2 = pc if self.series else p.motor_map.inverse(pc)
        p2 = np.clip(p2, lo[self._s("p2")], up[self._s("p2")])
        p1 = np.clip(dem - p2, lo[self._s("p1")], up[self._s("p1")])
        z = np.zeros(self.nz)
        z[self._s("p1")] = p1
        z[self._s("p2")] = p2
        z[self._s("m")] = m
        z[self._s("e")] = traj.energy_mj
        if self.aero is not None:
            z[self._s("a")] = alpha
        z = np.where(self.fixed, self.z_fixed, np.clip(z, lo, up))
        return self.x_of(z)

    def x_bounds(self) -> Bounds:
        lo = self.z_lo[self.free] / self.unit[self.free]
        up = self.z_up[self.free] / self.unit[self.free]
        return Bounds(lo, up)


# --------------------------------------------------------------------------- IPOPT (CasADi)


def _casadi_problem(nlp: _Nlp) -> tuple[dict[str, Any], np.ndarray, np.ndarray]:
    """The same program as ``_Nlp``'s, as CasADi expressions of the optimiser's x.

    Same variables (m and E as states, each dynamics step one equality row, so the Jacobian and
    the Lagrangian's Hessian are banded), same scaling, same rows in the same order
    (equalities, then the descent inequalities), so that IPOPT's multipliers plug into
    ``_Nlp.kkt_residuals``. Returns the problem dict for ``casadi.nlpsol`` and the bounds of g.
    """
    import casadi as ca

    p = nlp.p
    n = nlp.n

    def dm(values: np.ndarray | float) -> ca.DM:
        return ca.DM(np.broadcast_to(np.asarray(values, dtype=float), (n,)).copy())

    def quad(c0: Any, c1: Any, c2: Any, x: ca.SX) -> ca.SX:
        return dm(c0) + (dm(c1) + dm(c2) * x) * x

    x = ca.SX.sym("x", int(nlp.free.size))
    z = ca.SX(ca.DM(nlp.z_fixed))
    z[nlp.free.tolist()] = x * ca.DM(nlp.unit[nlp.free])
    p1, p2, m, e = (z[nlp._s(b)] for b in ("p1", "p2", "m", "e"))
    alpha = z[nlp._s("a")] if nlp.aero is not None else None
    series = nlp.series

    # Drive power per system (12), or eq. (26) without aerodynamic data.
    a = nlp.aero
    if a is None or alpha is None:
        drive = quad(p.drive.eta0_mw, p.drive.eta1_mw_per_kg, p.drive.eta2_mw_per_kg2, m)
    else:
        scale = 1.0 / (p.n_systems * 1e6)
        v = a.airspeed_m_s
        dyn = 0.5 * a.density_kg_m3 * a.wing_area_m2 * v**3 * scale
        c_m = (a.kinetic_rate_m2_s3 + a.gravity_m_s2 * np.sin(a.flight_path_angle_rad) * v) * scale
        drive = dm(c_m) * m + dm(dyn) * quad(a.drag_a0, a.drag_a1_per_deg, a.drag_a2_per_deg2,
                                             alpha)

    def demand(d: ca.SX) -> ca.SX:
        if not series:
            return d
        mm = p.motor_map
        vertex = np.maximum(np.broadcast_to(mm.vertex(), (n,)), -1e30)
        return quad(mm.c0, mm.c1, mm.c2, ca.fmax(d, dm(vertex)))

    gen = p.generator_map
    gt = quad(gen.c0, gen.c1, gen.c2, p1) if series else p1
    fm = p.fuel_map
    phi = quad(fm.c0, fm.c1, fm.c2, gt)
    pc = p2 if series else quad(p.motor_map.c0, p.motor_map.c1, p.motor_map.c2, p2)
    k = 4.0 * battery.max_output_power_mw(p.voltage_v, p.resistance_ohm)
    pb = 2.0 * pc / (1.0 + ca.sqrt(ca.fmax(1.0 - 4.0 * pc / k, 1e-12)))

    rows: list[ca.SX] = []
    ineq: list[ca.SX] = []
    if a is not None and alpha is not None:
        q_lift = 0.5 * a.density_kg_m3 * a.wing_area_m2 * a.airspeed_m_s**2 * a.lift_b1_per_deg
        lift = dm(a.lift_load_m_s2 / q_lift) * m - a.lift_b0 / a.lift_b1_per_deg - alpha
        if nlp.settings.thrust_lift:
            kt = p.n_systems * 1e6 / a.airspeed_m_s / q_lift
            lift = lift - dm(kt) * drive * ca.tan(alpha * _DEG)
        rows.append(lift)
    balance = p1 + p2 - demand(drive)
    idx = nlp.demand_steps
    if idx.size:
        rows.append(balance[idx.tolist()])
    if n > 1:
        rows.append((m[1:] - m[:-1]) / nlp.mass_unit + phi[:-1] / nlp.beta1)
    prev = ca.vertcat(ca.SX(p.initial_energy_mj), e[:-1]) if n > 1 else ca.SX(
        p.initial_energy_mj)
    rows.append((e - prev) / p.delta + pb)
    n_eq = sum(r.numel() for r in rows)
    if nlp.descent_steps.size:
        ineq.append(balance[nlp.descent_steps.tolist()])
        fl = nlp.floored_steps
        if fl.size:
            zero = demand(ca.SX.zeros(n))
            ineq.append(p1[fl.tolist()] + p2[fl.tolist()] - zero[fl.tolist()])
    n_in = sum(r.numel() for r in ineq)
    g = ca.vertcat(*rows, *ineq)
    f = p.n_systems * p.delta * ca.sum1(phi) / nlp.obj_scale
    lbg = np.zeros(n_eq + n_in)
    ubg = np.concatenate((np.zeros(n_eq), np.full(n_in, np.inf)))
    return {"x": x, "f": f, "g": g}, lbg, ubg


_IPOPT_STATUS = {
    "Solve_Succeeded": SolverStatus.OPTIMAL,
    "Solved_To_Acceptable_Level": SolverStatus.OPTIMAL,
    "Maximum_Iterations_Exceeded": SolverStatus.MAX_ITERATIONS,
    "Infeasible_Problem_Detected": SolverStatus.INFEASIBLE,
}


@dataclass(frozen=True)
class _Outcome:
    """What either method hands back: the final x, SLSQP-signed multipliers (grad f = J^T lam
    at a KKT point), iterations, status and message."""

    x: np.ndarray
    multipliers: np.ndarray | None
    nit: int
    status: SolverStatus
    message: str


def _run_ipopt(nlp: _Nlp, x0: np.ndarray, settings: NlpSettings) -> _Outcome:
    import casadi as ca

    problem, lbg, ubg = _casadi_problem(nlp)
    bounds = nlp.x_bounds()
    # Constraint violation (MW or degrees) to 1e-2 * tol: IPOPT's default, 1e-4, is far looser
    # than the plans SLSQP returns (~1e-10).
    options: dict[str, Any] = {
        "print_time": False,
        "ipopt": {"print_level": 0, "sb": "yes", "max_iter": settings.max_iterations,
                  "tol": settings.tolerance, "constr_viol_tol": 1e-2 * settings.tolerance}}
    solver = ca.nlpsol("nlp", "ipopt", problem, options)
    sol = solver(x0=x0, lbx=bounds.lb, ubx=bounds.ub, lbg=lbg, ubg=ubg)
    stats = solver.stats()
    text = str(stats.get("return_status", "unknown"))
    status = _IPOPT_STATUS.get(text, SolverStatus.ERROR)
    x = np.asarray(sol["x"], dtype=float).ravel()
    if not np.all(np.isfinite(x)):
        status = SolverStatus.ERROR
    return _Outcome(x, -np.asarray(sol["lam_g"], dtype=float).ravel(),
                    int(stats.get("iter_count", 0)), status, f"IPOPT: {text}")


def _run_slsqp(nlp: _Nlp, x0: np.ndarray, settings: NlpSettings) -> _Outcome:
    constraints = [{"type": "eq", "fun": lambda x: nlp.equalities(x)[0],
                    "jac": lambda x: nlp.equalities(x)[1]}]
    if nlp.descent_steps.size:
        constraints.append({"type": "ineq", "fun": lambda x: nlp.inequalities(x)[0],
                            "jac": lambda x: nlp.inequalities(x)[1]})
    with single_threaded():
        res = minimize(nlp.objective, x0, jac=True, method="SLSQP", bounds=nlp.x_bounds(),
                       constraints=constraints,
                       options={"maxiter": settings.max_iterations, "ftol": settings.tolerance})
    if res.status == 0:
        status, message = SolverStatus.OPTIMAL, f"SLSQP: {res.message}"
    elif res.status == 9:
        status, message = SolverStatus.MAX_ITERATIONS, f"SLSQP: {res.message}"
    else:
        status, message = SolverStatus.ERROR, f"SLSQP status {res.status}: {res.message}"
    lam = getattr(res, "multipliers", None)
    return _Outcome(np.asarray(res.x), None if lam is None else np.asarray(lam), int(res.nit),
                    status, message)


def _start_plan(program: HorizonProgram, start: StartPlan) -> np.ndarray:
    b = program.bounds
    if start == "cdcs":
        return b.battery_power_up_mw.copy()
    usable = program.initial_energy_mj - program.energy_bounds_mj[0]
    even = usable / (program.delta * program.horizon)
    return np.clip(np.full(program.horizon, even), b.battery_power_low_mw, b.battery_power_up_mw)


def _as_inputs(mission_or_inputs: Mission | NlpInputs | HorizonProgram, step: int,
               initial_mass_kg: float | None, initial_energy_mj: float | None) -> NlpInputs:
    if isinstance(mission_or_inputs, HorizonProgram):
        mission_or_inputs = NlpInputs.from_program(mission_or_inputs)
    if isinstance(mission_or_inputs, NlpInputs):
        inputs = mission_or_inputs
        p = inputs.program
        if step or initial_mass_kg is not None or initial_energy_mj is not None:
            mass = p.initial_mass_kg if initial_mass_kg is None else float(initial_mass_kg)
            energy = p.initial_energy_mj if initial_energy_mj is None else float(
                initial_energy_mj)
            if not 0 <= step < p.horizon:
                raise ValueError(f"step={step}: must be in [0, {p.horizon - 1}]")
            inputs = NlpInputs(p.tail(step, mass, energy),
                               None if inputs.aero is None else inputs.aero.tail(step))
        return inputs
    return NlpInputs.from_mission(mission_or_inputs, step, initial_mass_kg, initial_energy_mj)


def solve_nlp(mission_or_inputs: Mission | NlpInputs | HorizonProgram,
              initial_mass_kg: float | None = None, initial_energy_mj: float | None = None,
              *, step: int = 0, settings: NlpSettings | None = None) -> SolveResult:
    """Solve the nonconvex problem (15)/(16) over the horizon from step k (IPOPT by default,
    ``NlpSettings(method="slsqp")`` for SLSQP).

    ``mission_or_inputs`` is a ``Mission`` (alpha as variables, the full NLP), ready
    ``NlpInputs``, or a bare ``HorizonProgram`` (drive power from eq. (26), no alpha). The state
    defaults to the mission's (or program's) initial one. The returned plan is P_b = g(h(P_em))
    (parallel) or g(P_c) (series), re-simulated through ``plan.make_result`` so that its fuel
    is comparable with the convex solvers'; ``objective_iterate_kg`` is the NLP's own fuel.
    """
    settings = settings or NlpSettings()
    start = time.perf_counter()
    inputs = _as_inputs(mission_or_inputs, step, initial_mass_kg, initial_energy_mj)
    program = inputs.program
    reason = infeasibility_reason(program)
    if reason is not None:
        return failed_result(program, SOLVER_NAME, SolverStatus.INFEASIBLE, reason,
                             solve_time_s=time.perf_counter() - start)
    nlp = _Nlp(inputs, settings)
    x0 = nlp.start_point(_start_plan(program, settings.start))
    name = SOLVER_NAMES[settings.method]
    run = _run_ipopt if settings.method == "ipopt" else _run_slsqp
    try:
        out = run(nlp, x0, settings)
    except (ValueError, ArithmeticError, RuntimeError, np.linalg.LinAlgError) as exc:
        return failed_result(program, name, SolverStatus.ERROR,
                             f"{settings.method.upper()} failed: {exc}",
                             solve_time_s=time.perf_counter() - start)
    elapsed = time.perf_counter() - start
    z = nlp.z_of(out.x)
    alpha = nlp.split(z)[4]
    status, message = out.status, out.message
    pb_raw, _ = nlp.battery_chemical(nlp.split(z)[1])
    pb = repair_battery_plan(program, pb_raw)
    notes = ["drive power from (11)-(12) with alpha free" if inputs.aero is not None
             else "drive power from eq. (26) (no angle-of-attack data)"]
    repaired = float(np.max(np.abs(pb - pb_raw), initial=0.0))
    if repaired > 1e-9:
        notes.append(f"plan repaired by up to {repaired:.3g} MW")
    if inputs.aero is not None and alpha.size:
        a_lo, a_up = inputs.aero.alpha_range_deg
        if alpha.min() < a_lo - 1e-9 or alpha.max() > a_up + 1e-9:
            notes.append(f"alpha in [{alpha.min():.3g}, {alpha.max():.3g}] deg leaves the "
                         f"range [{a_lo:g}, {a_up:g}]")
    primal, dual = nlp.kkt_residuals(out.x, out.multipliers)
    return make_result(program, name, status, "; ".join([message, *notes]), pb,
                       iterations=out.nit, primal_residual=primal, dual_residual=dual,
                       solve_time_s=elapsed, objective_iterate_kg=nlp.fuel_kg(z))


def load_nlp() -> float:
    """Load CasADi and IPOPT's libraries now (a 6-step NLP solved); returns the seconds it took.

    The first IPOPT solve in a process otherwise pays it (~0.1-0.2 s): whatever times NLP solves
    calls this before its first clock starts.
    """
    from ..mission import Mission
    from ..params import Scenario

    t0 = time.perf_counter()
    result = solve_nlp(Mission(Scenario(sample_interval_s=600.0)))
    if not result.success:  # pragma: no cover - the nominal instance solves
        raise RuntimeError(f"NLP warm-up did not solve: {result.message}")
    return time.perf_counter() - t0
