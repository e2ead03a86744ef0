"""The unified convex program (30) over one horizon, for the parallel and series architectures.

An instance holds every input of the horizon (the problem-v1 JSON maps onto it one to one) and
derives the bounds of Section IV-C/D, the fuel-rate function f_phi(m, P_b) with its derivatives,
the forward simulation of a battery plan, and the power split of a plan.

Choices where the paper is silent or ambiguous (each reachable through a setting):
- Negative drive power (descent) counts as zero in the power balance unless windmilling is on:
  the propulsor recovers nothing for free.
- A loss map with a zero quadratic coefficient is monotone everywhere, so its monotonicity bound
  (-c1/(2 c2) = -inf) is dropped; ``series_generator_floor='zero_generator_power'`` instead keeps
  the generator from motoring (P_gen >= 0).
- ``battery_upper_bound='propulsor'`` (default) caps the motor at what the propulsor can use:
  at step i, the largest over the masses the aircraft can reach by then (every earlier step's
  fuel rate within its bounds) of the drive power's minimum over the step (the lower of its
  start and end values; the end is the start, the drive power held as (30) has it, unless
  ``step_end_drive`` gives it, e.g. the next step's start: :func:`next_step_drive`), less the
  gas turbine's minimum (:func:`usable_drive_power_mw`). It never cuts a plan the propulsor
  can fly (its motor power within the drive power it can use over each step, at its own mass):
  where the motor-rating optimum is such a plan it is this program's optimum too; and no plan
  holds the motor above what the step's drive power can take at any mass.
  ``'drive_power_prior'`` caps it at the drive power at the current mass held over the horizon
  less the gas turbine's minimum (exact for the first step only); ``'motor_rating'`` is the
  paper's bound.
- With windmilling, steps whose prior drive power is negative have P_b fixed to
  g(h(eta_w * P_drv)) with the motor clipped at -P_em_up (Section VI-B); other steps keep their
  ordinary bounds.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import numpy as np

from . import battery
from .aircraft import DrivePowerCoefficients
from .fuel_rate import drive_power_array, fuel_rate_terms_array
from .powertrain import QuadraticMap
from .propulsor import usable_drive_power_mw

Architecture = Literal["parallel", "series"]
ARCHITECTURES = ("parallel", "series")


BATTERY_UPPER_BOUNDS = ("propulsor", "drive_power_prior", "motor_rating")


def next_step_drive(drive: DrivePowerCoefficients) -> DrivePowerCoefficients:
    """Each step's end taken as the next step's start (the last step's its own): the
    ``step_end_drive`` of an aircraft whose drive power moves within a step from one sampled
    value to the next."""
    return DrivePowerCoefficients(*(np.append(a[1:], a[-1:]) for a in (
        np.asarray(drive.eta2_mw_per_kg2, dtype=float),
        np.asarray(drive.eta1_mw_per_kg, dtype=float), np.asarray(drive.eta0_mw, dtype=float))))


class ProgramError(ValueError):
    """An instance that is malformed or physically impossible; names the key and the rule."""


@dataclass(frozen=True)
class ProgramBounds:
    """Bounds of (30), per step: fuel rate (kg/s) and battery chemical power (MW)."""

    fuel_rate_low_kg_s: np.ndarray
    fuel_rate_up_kg_s: np.ndarray
    battery_power_low_mw: np.ndarray
    battery_power_up_mw: np.ndarray
    fixed: np.ndarray
    """Steps whose battery power is fixed (windmilling)."""
    floor_drive_power: np.ndarray
    """Steps where negative drive power counts as zero."""


VIOLATIONS = ("energy below E_low (MJ)", "energy above E_up (MJ)",
              "battery power below its bound (MW)", "battery power above its bound (MW)",
              "fuel rate above its bound (kg/s)")
"""The bounds a flown plan is checked against, in the order of every violation tuple."""
_UNITS = (0, 0, 1, 1, 2)
"""Which unit each of VIOLATIONS is in: 0 MJ, 1 MW, 2 kg/s."""


@dataclass(frozen=True)
class Violations:
    """Largest violation of each bound of a flown plan (ordered as VIOLATIONS; 0 where it holds).

    The units differ, so there is no single "worst": each is compared with its own tolerance.
    """

    by_bound: tuple[float, float, float, float, float]

    @property
    def energy_mj(self) -> float:
        """Energy outside [E_low, E_up] (MJ per system)."""
        return max(self.by_bound[0], self.by_bound[1])

    @property
    def battery_power_mw(self) -> float:
        """Battery power outside its per-step bounds (MW per system)."""
        return max(self.by_bound[2], self.by_bound[3])

    @property
    def fuel_rate_kg_s(self) -> float:
        """Fuel rate above its bound (kg/s per system)."""
        return self.by_bound[4]

    @property
    def message(self) -> str:
        """Every violated bound and by how much ('' if none is)."""
        return self.beyond(0.0, 0.0, 0.0)

    def beyond(self, tol_mj: float, tol_mw: float, tol_kg_s: float) -> str:
        """The bounds violated by more than their unit's tolerance, in words ('' if none)."""
        tol = (tol_mj, tol_mw, tol_kg_s)
        rows = zip(VIOLATIONS, self.by_bound, _UNITS, strict=True)
        return "; ".join(f"{name}: {x:.3g}" for name, x, u in rows if not x <= tol[u])


def summarise_violations(values: tuple[float, ...] | np.ndarray) -> Violations:
    """The violations (ordered as VIOLATIONS; negative counts as 0, NaN as violated)."""
    v = tuple(0.0 if x <= 0 else float(x) for x in values)
    if len(v) != len(VIOLATIONS):
        raise ValueError(f"violations: {len(v)} values, must be {len(VIOLATIONS)}")
    return Violations(v)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Trajectory:
    """A battery plan simulated forward through the dynamics (30)."""

    battery_power_mw: np.ndarray
    fuel_rate_kg_s: np.ndarray
    mass_kg: np.ndarray
    """At the start of each step (N values)."""
    final_mass_kg: float
    energy_mj: np.ndarray
    """After each step (E_1 ... E_N)."""
    fuel_kg: float
    violations: Violations
    """Largest violation of each kind of bound, per unit."""


@dataclass(frozen=True)
class HorizonProgram:
    """One instance of (30): per-system powers (MW), fuel rates (kg/s), energies (MJ)."""

    architecture: Architecture
    n_systems: int
    sample_interval_s: float
    initial_mass_kg: float
    initial_energy_mj: float
    energy_bounds_mj: tuple[float, float]
    voltage_v: float
    resistance_ohm: float
    fuel_map: QuadraticMap
    motor_map: QuadraticMap
    generator_map: QuadraticMap
    gas_turbine_power_bounds_mw: tuple[float, float]
    motor_power_bounds_mw: tuple[float, float]
    drive: DrivePowerCoefficients
    windmilling: bool = False
    windmilling_efficiency: float = 0.5
    battery_upper_bound: str = "propulsor"
    series_generator_floor: str = "monotonicity"
    step_end_drive: DrivePowerCoefficients | None = None
    """Drive-power coefficients at the end of each step, for the propulsor bound's minimum
    over the step (:func:`next_step_drive`: an aircraft whose drive power moves within a step
    towards the next step's); None: the step's own (the drive power held over the step, as
    the program's dynamics have it). A tail's are its origin's."""
    step_offset: int = field(default=0, compare=False)
    """Global index of the first step (for messages and plots)."""

    def __post_init__(self) -> None:
        # The compiled kernels take C-contiguous float64 arrays (the exports compiled ahead of
        # time read them unchecked): a strided or integer array given is copied into one.
        for key in ("drive", "step_end_drive"):
            drive = getattr(self, key)
            if drive is None:
                continue
            try:
                object.__setattr__(self, key, DrivePowerCoefficients(*(
                    np.ascontiguousarray(c, dtype=float) for c in (
                        drive.eta2_mw_per_kg2, drive.eta1_mw_per_kg, drive.eta0_mw))))
            except (TypeError, ValueError):
                raise ProgramError(f"{key}: coefficients must be arrays of numbers") from None
        n = len(self.drive.eta0_mw)
        try:
            motor = QuadraticMap(*(np.array(np.broadcast_to(np.asarray(c, dtype=float), (n,)))
                                   for c in (self.motor_map.c0, self.motor_map.c1,
                                             self.motor_map.c2)))
        except ValueError:
            raise ProgramError(
                f"motor_map: coefficient arrays must have the horizon's length {n}") from None
        object.__setattr__(self, "motor_map", motor)
        self._validate()

    # ------------------------------------------------------------------ validation

    def _validate(self) -> None:
        def bad(key: str, value: object, rule: str) -> None:
            raise ProgramError(f"{key}={value!r}: {rule}")

        if self.architecture not in ARCHITECTURES:
            bad("architecture", self.architecture, f"must be one of {list(ARCHITECTURES)}")
        if self.n_systems < 1:
            bad("n_systems", self.n_systems, "must be >= 1")
        for key, value in (("sample_interval_s", self.sample_interval_s),
                           ("battery.open_circuit_voltage_v", self.voltage_v),
                           ("battery.resistance_ohm", self.resistance_ohm)):
            if not (math.isfinite(value) and value > 0):
                bad(key, value, "must be a finite number > 0")
        lo, up = self.energy_bounds_mj
        if not (math.isfinite(lo) and math.isfinite(up)) or lo > up or lo < 0:
            bad("energy_bounds_mj", [lo, up], "must be finite with 0 <= E_low <= E_up")
        for key, (a, b) in (("gas_turbine_power_bounds_mw", self.gas_turbine_power_bounds_mw),
                            ("motor_power_bounds_mw", self.motor_power_bounds_mw)):
            if not (math.isfinite(a) and math.isfinite(b)) or a > b:
                bad(key, [a, b], "must be finite with lower <= upper")
        n = len(self.drive.eta0_mw)
        if n < 1:
            bad("drive_power", n, "needs at least one step")
        arrays = {
            "drive_power.eta2_mw_per_kg2": self.drive.eta2_mw_per_kg2,
            "drive_power.eta1_mw_per_kg": self.drive.eta1_mw_per_kg,
            "drive_power.eta0_mw": self.drive.eta0_mw,
            "motor_map.kappa0_mw": np.broadcast_to(self.motor_map.c0, (n,)),
            "motor_map.kappa1": np.broadcast_to(self.motor_map.c1, (n,)),
            "motor_map.kappa2_per_mw": np.broadcast_to(self.motor_map.c2, (n,)),
        }
        for key, arr in arrays.items():
            arr = np.asarray(arr, dtype=float)
            if arr.shape != (n,):
                bad(key, f"length {arr.size}", f"must have the horizon's length {n}")
            if not np.all(np.isfinite(arr)):
                bad(key, "NaN/inf", "must be finite")
        if np.any(np.asarray(self.drive.eta2_mw_per_kg2) < 0):
            bad("drive_power.eta2_mw_per_kg2", "< 0", "must be >= 0 (drive power convex in m)")
        for key, raw, positive in (
                ("fuel_map.beta0_kg_s", self.fuel_map.c0, False),
                ("fuel_map.beta1_kg_mj", self.fuel_map.c1, True),
                ("fuel_map.beta2_kg_s_mw2", self.fuel_map.c2, False),
                ("generator_map.nu0_mw", self.generator_map.c0, False),
                ("generator_map.nu1", self.generator_map.c1, True),
                ("generator_map.nu2_per_mw", self.generator_map.c2, False)):
            coef = float(np.asarray(raw))
            if not math.isfinite(coef):
                bad(key, coef, "must be finite")
            if positive and coef <= 0:
                bad(key, coef, "must be > 0")
            if key.endswith(("beta2_kg_s_mw2", "nu2_per_mw")) and coef < 0:
                bad(key, coef, "must be >= 0 (convex map)")
        if np.any(np.asarray(self.motor_map.c1) <= 0):
            bad("motor_map.kappa1", "<= 0", "must be > 0")
        if np.any(np.asarray(self.motor_map.c2) < 0):
            bad("motor_map.kappa2_per_mw", "< 0", "must be >= 0 (convex map)")
        if not 0.0 <= self.windmilling_efficiency <= 1.0:
            bad("windmilling.efficiency", self.windmilling_efficiency, "must be in [0, 1]")
        if self.battery_upper_bound not in BATTERY_UPPER_BOUNDS:
            bad("battery_upper_bound", self.battery_upper_bound,
                f"must be one of {list(BATTERY_UPPER_BOUNDS)}")
        if self.step_end_drive is not None:
            for key in ("eta2_mw_per_kg2", "eta1_mw_per_kg", "eta0_mw"):
                arr = np.asarray(getattr(self.step_end_drive, key), dtype=float)
                if arr.shape != (n,) or not np.all(np.isfinite(arr)):
                    bad(f"step_end_drive.{key}", f"length {arr.size}",
                        f"must be finite with the horizon's length {n}")
        if self.series_generator_floor not in ("monotonicity", "zero_generator_power"):
            bad("series_generator_floor", self.series_generator_floor,
                "must be 'monotonicity' or 'zero_generator_power'")
        bnd = self.bounds
        if np.any(bnd.fuel_rate_low_kg_s > bnd.fuel_rate_up_kg_s + 1e-12):
            bad("gas_turbine_power_bounds_mw", list(self.gas_turbine_power_bounds_mw),
                "upper bound lies below the gas turbine's effective minimum")
        self._validate_state()

    def _validate_state(self, demand: tuple[int, float] | None = None) -> None:
        """The rules that depend on the initial state (all a shrinking horizon can change).
        ``demand``: the demand check's (worst step, its least fuel rate) when already computed
        (program_kernel.state_bounds, for a tail)."""
        def bad(key: str, value: object, rule: str) -> None:
            raise ProgramError(f"{key}={value!r}: {rule}")

        if not (math.isfinite(self.initial_mass_kg) and self.initial_mass_kg > 0):
            bad("initial_mass_kg", self.initial_mass_kg, "must be a finite number > 0")
        if not math.isfinite(self.initial_energy_mj) or self.initial_energy_mj < 0:
            bad("initial_energy_mj", self.initial_energy_mj, "must be a finite number >= 0")
        bnd = self.bounds
        if demand is None:
            # Demand that cannot be met even with the battery flat out and the turbine at
            # maximum.
            n = self.horizon
            phi_min = self.fuel_rate(np.full(n, self.initial_mass_kg), bnd.battery_power_up_mw)
            worst = int(np.argmax(phi_min - bnd.fuel_rate_up_kg_s))
            least = float(phi_min[worst])
        else:
            worst, least = demand
        if least > bnd.fuel_rate_up_kg_s[worst] * (1 + 1e-9) + 1e-12:
            power = float(self.prior_drive_power_mw[worst])
            bad(f"drive_power[{worst}]", round(power, 6),
                "exceeds what the gas turbine and motor can deliver at their upper bounds")

    # ------------------------------------------------------------------ derived quantities

    @property
    def horizon(self) -> int:
        return len(self.drive.eta0_mw)

    @property
    def delta(self) -> float:
        return self.sample_interval_s

    @cached_property
    def prior_drive_power_mw(self) -> np.ndarray:
        """Drive power at the current mass held over the horizon (the a-priori estimate)."""
        return self.drive.power_mw(self.initial_mass_kg)

    @cached_property
    def end_drive(self) -> DrivePowerCoefficients:
        """The drive-power coefficients at the end of each step (``step_end_drive``, or the
        step's own: the drive power held over the step, as (30) models it)."""
        return self.drive if self.step_end_drive is None else self.step_end_drive

    @cached_property
    def usable_drive_power_mw(self) -> np.ndarray:
        """Per step, the most drive power the propulsor can use throughout the step at a mass
        the aircraft can reach by then (:func:`usable_drive_power_mw`), floored at 0."""
        n = self.horizon
        d, e = self.drive, self.end_drive
        phi_lo = float(self.fuel_map(self._gas_turbine_floor_mw()))
        phi_up = float(self.fuel_map(self.gas_turbine_power_bounds_mw[1]))
        step = self.n_systems * self.delta
        out = np.empty(n)
        m0 = self.initial_mass_kg
        for i in range(n):
            out[i] = max(usable_drive_power_mw(
                float(d.eta2_mw_per_kg2[i]), float(d.eta1_mw_per_kg[i]), float(d.eta0_mw[i]),
                float(e.eta2_mw_per_kg2[i]), float(e.eta1_mw_per_kg[i]), float(e.eta0_mw[i]),
                m0 - i * (step * phi_up), m0 - i * (step * phi_lo)), 0.0)
        return out

    @cached_property
    def battery_power_limit_mw(self) -> float:
        return battery.max_chemical_power_mw(self.voltage_v, self.resistance_ohm)

    def _gas_turbine_floor_mw(self) -> float:
        floor = max(self.gas_turbine_power_bounds_mw[0], float(self.fuel_map.vertex()))
        if self.architecture == "series":
            gen = self.generator_map
            if float(np.asarray(gen.c2)) > 0:
                floor = max(floor, float(gen(gen.vertex())))
            if self.series_generator_floor == "zero_generator_power":
                floor = max(floor, float(gen(0.0)))
        return floor

    @cached_property
    def bounds(self) -> ProgramBounds:
        n = self.horizon
        gt_lo = self._gas_turbine_floor_mw()
        gt_up = self.gas_turbine_power_bounds_mw[1]
        phi_lo = np.full(n, float(self.fuel_map(gt_lo)))
        phi_up = np.full(n, float(self.fuel_map(gt_up)))
        em_lo, em_up = self.motor_power_bounds_mw
        motor = self.motor_map
        prior = self.prior_drive_power_mw
        prior_pos = np.maximum(prior, 0.0)
        pc_limit = battery.max_output_power_mw(self.voltage_v, self.resistance_ohm)
        g = lambda pc: battery.chemical_power_mw(  # noqa: E731
            np.minimum(pc, pc_limit), self.voltage_v, self.resistance_ohm)
        if self.architecture == "parallel":
            lo_em = np.maximum(em_lo, motor.vertex()) * np.ones(n)
            r_max = motor.inverse(np.full(n, pc_limit))
            up_em = np.minimum(em_up, r_max)
            if self.battery_upper_bound == "drive_power_prior":
                up_em = np.minimum(up_em, prior_pos - gt_lo)
            elif self.battery_upper_bound == "propulsor":
                up_em = np.minimum(up_em, self.usable_drive_power_mw - gt_lo)
            up_em = np.maximum(up_em, lo_em)
            pb_lo = g(motor(lo_em))
            pb_up = g(motor(up_em))
        else:
            gen_lo = self.generator_map.inverse(gt_lo)
            gen_up = self.generator_map.inverse(gt_up)
            pb_lo = g(motor(np.full(n, max(em_lo, 0.0))) - gen_up)
            if self.battery_upper_bound == "drive_power_prior":
                demand = motor(np.minimum(prior_pos, em_up))
            elif self.battery_upper_bound == "propulsor":
                demand = motor(np.minimum(self.usable_drive_power_mw, em_up))
            else:
                demand = motor(np.full(n, em_up))
            pb_up = np.maximum(g(demand - gen_lo), pb_lo)
        fixed = np.zeros(n, dtype=bool)
        if self.windmilling:
            fixed = prior < 0.0
            recovered = np.maximum(self.windmilling_efficiency * prior, -em_up)
            pb_fix = g(motor(recovered))
            pb_lo = np.where(fixed, pb_fix, pb_lo)
            pb_up = np.where(fixed, pb_fix, pb_up)
        return ProgramBounds(phi_lo, phi_up, pb_lo, pb_up, fixed, ~fixed)

    # ------------------------------------------------------------------ f_phi

    def _drive(self, mass_kg: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        d = self.drive
        return drive_power_array(d.eta2_mw_per_kg2, d.eta1_mw_per_kg, d.eta0_mw,
                                 self.bounds.floor_drive_power, mass_kg)

    def fuel_rate_terms(self, mass_kg: np.ndarray, battery_power_mw: np.ndarray
                        ) -> tuple[np.ndarray, ...]:
        """f_phi(m, P_b) and its partial derivatives (f, f_m, f_mm, f_p, f_pp), per step
        (:func:`hybrid_em.fuel_rate.fuel_rate_terms_array`); convex, increasing in m and
        decreasing in P_b."""
        d, d1, d2 = self._drive(np.asarray(mass_kg, dtype=float))
        return fuel_rate_terms_array(
            self.architecture == "series", d, d1, d2, np.asarray(battery_power_mw, dtype=float),
            self.voltage_v, self.resistance_ohm, self.motor_map, self.generator_map,
            self.fuel_map)

    def fuel_rate(self, mass_kg: np.ndarray, battery_power_mw: np.ndarray) -> np.ndarray:
        return self.fuel_rate_terms(mass_kg, battery_power_mw)[0]

    # ------------------------------------------------------------------ plans

    def energy_trajectory(self, battery_power_mw: np.ndarray) -> np.ndarray:
        """E_1 ... E_N from E_0 and P_b (MJ)."""
        return self.initial_energy_mj - self.delta * np.cumsum(battery_power_mw)

    def simulate(self, battery_power_mw: np.ndarray) -> Trajectory:
        """Fly a battery plan: each step's fuel rate is the larger of f_phi and its lower bound.

        The mass recursion m = m0 - n*delta*L_strict*phi(m) is solved by fixed-point iteration,
        a strong contraction here (n*delta*sum(df/dm) << 1), which reproduces the step-by-step
        forward simulation to rounding; a sequential pass is the fallback.
        """
        b = self.bounds
        pb = np.asarray(battery_power_mw, dtype=float).copy()
        n = self.horizon
        step = self.n_systems * self.delta
        mass = np.full(n, self.initial_mass_kg)
        phi = np.maximum(self.fuel_rate(mass, pb), b.fuel_rate_low_kg_s)
        for _ in range(100):
            new_mass = self.initial_mass_kg - step * np.concatenate(([0.0], np.cumsum(phi[:-1])))
            change = float(np.max(np.abs(new_mass - mass)))
            mass = new_mass
            phi = np.maximum(self.fuel_rate(mass, pb), b.fuel_rate_low_kg_s)
            if change <= 1e-10 * self.initial_mass_kg:
                break
        else:  # pragma: no cover - only for pathological coefficient sets
            mass, phi = self._simulate_sequential(pb)
        final_mass = float(mass[-1] - step * phi[-1])
        return self.trajectory(pb, phi, mass, final_mass)

    def trajectory(self, battery_power_mw: np.ndarray, fuel_rate_kg_s: np.ndarray,
                   mass_kg: np.ndarray, final_mass_kg: float) -> Trajectory:
        """A flown plan with its energies, fuel and bound violations."""
        b = self.bounds
        pb, phi = battery_power_mw, fuel_rate_kg_s
        energy = self.energy_trajectory(pb)
        fuel = self.n_systems * self.delta * float(np.sum(phi))
        lo, up = self.energy_bounds_mj
        violations = summarise_violations((
            float(np.max(lo - energy, initial=0.0)), float(np.max(energy - up, initial=0.0)),
            float(np.max(b.battery_power_low_mw - pb, initial=0.0)),
            float(np.max(pb - b.battery_power_up_mw, initial=0.0)),
            float(np.max(phi - b.fuel_rate_up_kg_s, initial=0.0))))
        return Trajectory(pb, phi, mass_kg, final_mass_kg, energy, fuel, violations)

    def _simulate_sequential(self, pb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = self.horizon
        mass = np.empty(n)
        phi = np.empty(n)
        m = self.initial_mass_kg
        for i in range(n):
            mass[i] = m
            trial = np.full(n, m)
            phi[i] = max(float(self.fuel_rate(trial, pb)[i]),
                         float(self.bounds.fuel_rate_low_kg_s[i]))
            m -= self.n_systems * self.delta * phi[i]
        return mass, phi

    def power_split(self, mass_kg: np.ndarray,
                    battery_power_mw: np.ndarray) -> dict[str, np.ndarray]:
        """Derived powers of a plan (MW): drive, battery output, and per architecture the rest."""
        m = np.asarray(mass_kg, dtype=float)
        pb = np.asarray(battery_power_mw, dtype=float)
        drive = self._drive(m)[0]
        pc = battery.output_power_mw(pb, self.voltage_v, self.resistance_ohm)
        zeros = np.zeros_like(pb)
        if self.architecture == "parallel":
            p_em = self.motor_map.inverse(pc)
            return {"drive_power_mw": drive, "battery_output_power_mw": pc,
                    "motor_power_mw": p_em, "gas_turbine_power_mw": drive - p_em,
                    "generator_power_mw": zeros, "electrical_power_mw": zeros}
        p_el = self.motor_map(drive)
        p_gen = p_el - pc
        return {"drive_power_mw": drive, "battery_output_power_mw": pc,
                "motor_power_mw": drive, "gas_turbine_power_mw": self.generator_map(p_gen),
                "generator_power_mw": p_gen, "electrical_power_mw": p_el}

    @cached_property
    def bounds_rows(self) -> np.ndarray:
        """The bounds stacked as rows phi_lo, phi_up, P_b lo, P_b up (how the compiled ADMM
        set-up takes them); a tail's ``bounds`` are views of its rows."""
        b = self.bounds
        return np.vstack((b.fuel_rate_low_kg_s, b.fuel_rate_up_kg_s, b.battery_power_low_mw,
                          b.battery_power_up_mw))

    @cached_property
    def origin(self) -> tuple[HorizonProgram, int] | None:
        """The program this one was cut from by :meth:`tail` (the first of a chain of tails)
        and the step of that program it starts at; None for a program built whole (a tail's
        is set by :meth:`tail`)."""
        return None

    @cached_property
    def tables(self) -> MissionTables:
        """What this program shares with every shrinking-horizon program cut from it: a
        tail's are its origin's."""
        origin = self.origin
        return MissionTables(self) if origin is None else origin[0].tables

    def tail(self, k: int, initial_mass_kg: float, initial_energy_mj: float,
             stop: int | None = None, compiled: bool = True) -> HorizonProgram:
        """The program from step k on (up to ``stop``, exclusive: a window), with a new initial
        state (shrinking horizon). ``compiled=False``: the same program by NumPy alone, every
        rule checked again (slower; for a process that should not load numba, such as the
        plant, which needs one step's bounds)."""
        if not 0 <= k < self.horizon:
            raise ProgramError(f"step={k}: must be in [0, {self.horizon - 1}]")
        start, end, _ = slice(k, stop).indices(self.horizon)
        if end <= start:
            raise ProgramError(f"stop={stop}: must be > step={k} (an empty window)")
        root, offset = self.origin or (self, 0)
        tables = root.tables
        drive, motor = tables.cut(offset + start, offset + end)
        end_drive = None if root.step_end_drive is None \
            else tables.end_cut(offset + start, offset + end)
        if not compiled:
            return dataclasses.replace(self, drive=drive, motor_map=motor,
                                       step_end_drive=end_drive,
                                       initial_mass_kg=float(initial_mass_kg),
                                       initial_energy_mj=float(initial_energy_mj),
                                       step_offset=self.step_offset + k)
        from .program_kernel import K_PHI_UP, state_bounds

        # The parent passed every rule that does not depend on the state (a slice of valid
        # arrays is valid): only the state's rules are checked again, and what depends on the
        # state (the prior drive power, the battery-power bounds, the demand check) is one
        # compiled pass (program_kernel), the same numbers as .bounds and .fuel_rate give.
        child = object.__new__(HorizonProgram)
        values = {name: getattr(self, name) for name in _FIELDS}
        values.update(drive=drive, motor_map=motor, step_end_drive=end_drive,
                      initial_mass_kg=float(initial_mass_kg),
                      initial_energy_mj=float(initial_energy_mj),
                      step_offset=self.step_offset + k)
        child.__dict__.update(values)
        const, phi_lo = tables.constants
        child.__dict__.update(origin=(root, offset + start))
        m0 = child.initial_mass_kg
        if not (math.isfinite(m0) and m0 > 0):
            child._validate_state()  # raises, naming the field
        n = len(drive.eta0_mw)
        # The bounds as rows of one array (bounds_rows, which the ADMM takes whole).
        rows = np.empty((4, n))
        rows[0] = phi_lo
        rows[1] = const[K_PHI_UP]
        prior = np.empty(n)
        fixed = np.empty(n, dtype=bool)
        ends = drive if end_drive is None else end_drive
        worst, least = state_bounds(drive.eta2_mw_per_kg2, drive.eta1_mw_per_kg, drive.eta0_mw,
                                    ends.eta2_mw_per_kg2, ends.eta1_mw_per_kg, ends.eta0_mw,
                                    motor.c0, motor.c1, motor.c2, m0, const, prior, rows[2],
                                    rows[3], fixed)
        child.__dict__.update(prior_drive_power_mw=prior, bounds_rows=rows, bounds=ProgramBounds(
            rows[0], rows[1], rows[2], rows[3], fixed, ~fixed))
        child._validate_state((int(worst), float(least)))
        return child

    def step_battery_power_bounds_mw(self, k: int, initial_mass_kg: float,
                                     initial_energy_mj: float) -> tuple[float, float]:
        """Step k's battery-power bounds (low, up) from the state given: those of
        ``tail(k, initial_mass_kg, initial_energy_mj, stop=k + 1)`` (the same compiled pass,
        the same rules checked, ProgramError alike) without building that program (a plant's
        and a flight's per-step check)."""
        from .program_kernel import K_PHI_UP, state_bounds

        if not 0 <= k < self.horizon:
            raise ProgramError(f"step={k}: must be in [0, {self.horizon - 1}]")
        m0, e0 = float(initial_mass_kg), float(initial_energy_mj)
        if not (math.isfinite(m0) and m0 > 0):
            raise ProgramError(f"initial_mass_kg={m0!r}: must be a finite number > 0")
        if not math.isfinite(e0) or e0 < 0:
            raise ProgramError(f"initial_energy_mj={e0!r}: must be a finite number >= 0")
        root, offset = self.origin or (self, 0)
        tables = root.tables
        start = offset + k
        drive, motor = tables.cut(start, start + 1)
        ends = drive if root.step_end_drive is None else tables.end_cut(start, start + 1)
        const, _ = tables.constants
        out, fixed = tables.step_scratch
        worst, least = state_bounds(drive.eta2_mw_per_kg2, drive.eta1_mw_per_kg, drive.eta0_mw,
                                    ends.eta2_mw_per_kg2, ends.eta1_mw_per_kg, ends.eta0_mw,
                                    motor.c0, motor.c1, motor.c2, m0, const, out[0], out[1],
                                    out[2], fixed)
        if float(least) > const[K_PHI_UP] * (1 + 1e-9) + 1e-12:
            raise ProgramError(f"drive_power[{int(worst)}]={round(float(out[0, 0]), 6)!r}: "
                               "exceeds what the gas turbine and motor can deliver at their "
                               "upper bounds")
        return float(out[1, 0]), float(out[2, 0])


_FIELDS = tuple(f.name for f in dataclasses.fields(HorizonProgram))


class MissionTables:
    """The state-independent tables of a mission program, shared by every shrinking-horizon
    program cut from it (:meth:`HorizonProgram.tail`, which asks for the same few cuts at
    every state): the cuts of the drive-power coefficients and the motor map, the scalars
    program_kernel.state_bounds takes, and the ADMM kernel's coefficient tables per cut
    (filled by hybrid_em.solvers.admm.model.model_of)."""

    def __init__(self, program: HorizonProgram) -> None:
        self.program = program
        self._cuts: dict[tuple[int, int], tuple[DrivePowerCoefficients, QuadraticMap]] = {}
        self._end_cuts: dict[tuple[int, int], DrivePowerCoefficients] = {}
        self.kernel_models: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        """The ADMM kernel's (coefficients, scalars) of steps [start, end), by (start, end)."""
        self.linear_model: tuple[np.ndarray, np.ndarray] | None = None
        """The whole program's, once built, when its maps are linear (every cut of it is the
        cut's own model)."""

    @cached_property
    def step_scratch(self) -> tuple[np.ndarray, np.ndarray]:
        """HorizonProgram.step_battery_power_bounds_mw's prior drive power and bounds (3 x 1)
        and windmilling flag (1)."""
        return np.empty((3, 1)), np.empty(1, dtype=bool)

    def cut(self, start: int, end: int) -> tuple[DrivePowerCoefficients, QuadraticMap]:
        """Steps [start, end) of the drive-power coefficients and the motor map (views)."""
        cut = self._cuts.get((start, end))
        if cut is None:
            p = self.program
            m = p.motor_map
            cut = self._cuts[start, end] = (p.drive[start:end], QuadraticMap(
                np.asarray(m.c0)[start:end], np.asarray(m.c1)[start:end],
                np.asarray(m.c2)[start:end]))
        return cut

    def end_cut(self, start: int, end: int) -> DrivePowerCoefficients:
        """Steps [start, end) of the drive-power coefficients at each step's end (views)."""
        cut = self._end_cuts.get((start, end))
        if cut is None:
            cut = self._end_cuts[start, end] = self.program.end_drive[start:end]
        return cut

    def refuelled(self, program: HorizonProgram) -> tuple[np.ndarray, float] | None:
        """The :attr:`constants` of ``program``, a program that differs from this one's only
        in its drive-power coefficients, its step-end drive and its fuel map (a model
        factor's root, hybrid_em.estimation.ModelBasis): these constants where they do not
        depend on the fuel map, the fuel map's computed again (the same operations); None
        where the gas turbine's floor moves (then all of them are computed again)."""
        from . import program_kernel as pk

        const, _ = self.constants
        gt_lo = program._gas_turbine_floor_mw()
        if gt_lo != const[pk.K_GT_LO]:
            return None
        p = program
        fuel = p.fuel_map
        if np.ndim(fuel.c0) or np.ndim(fuel.c1) or np.ndim(fuel.c2):
            return None
        # QuadraticMap's operations on floats (the same IEEE products and sums).
        c0, c1, c2 = float(fuel.c0), float(fuel.c1), float(fuel.c2)
        gt_up = float(p.gas_turbine_power_bounds_mw[1])
        phi_up = c0 + (c1 + c2 * gt_up) * gt_up
        phi_lo = c0 + (c1 + c2 * gt_lo) * gt_lo
        mine = const.copy()
        mine[pk.K_PHI_UP] = phi_up
        mine[pk.K_F0], mine[pk.K_F1], mine[pk.K_F2] = c0, c1, c2
        mine[pk.K_FV] = -c1 / (2.0 * c2) if c2 > 0.0 else -np.inf
        mine[pk.K_STEP_FUEL_LO] = p.n_systems * p.delta * phi_lo
        mine[pk.K_STEP_FUEL_UP] = p.n_systems * p.delta * phi_up
        return mine, phi_lo

    @cached_property
    def constants(self) -> tuple[np.ndarray, float]:
        """The state-independent scalars program_kernel.state_bounds takes, and the fuel-rate
        lower bound."""
        from . import program_kernel as pk

        p = self.program
        gt_lo = p._gas_turbine_floor_mw()
        gt_up = p.gas_turbine_power_bounds_mw[1]
        const = np.empty(pk.N_CONSTANTS)
        fuel, gen = p.fuel_map, p.generator_map
        for key, value in (
                (pk.K_GT_LO, gt_lo), (pk.K_PHI_UP, fuel(gt_up)),
                (pk.K_EM_LO, p.motor_power_bounds_mw[0]),
                (pk.K_EM_UP, p.motor_power_bounds_mw[1]),
                (pk.K_PC_LIMIT, battery.max_output_power_mw(p.voltage_v, p.resistance_ohm)),
                (pk.K_U2R, p.voltage_v**2 / p.resistance_ohm * 1e-6),
                (pk.K_GEN_LO, gen.inverse(gt_lo)), (pk.K_GEN_UP, gen.inverse(gt_up)),
                (pk.K_F0, fuel.c0), (pk.K_F1, fuel.c1), (pk.K_F2, fuel.c2),
                (pk.K_FV, fuel.vertex()), (pk.K_N0, gen.c0), (pk.K_N1, gen.c1),
                (pk.K_N2, gen.c2), (pk.K_NV, gen.vertex()),
                (pk.K_WIND_EFF, p.windmilling_efficiency),
                (pk.K_SERIES, p.architecture == "series"),
                (pk.K_PRIOR_CAP, p.battery_upper_bound == "drive_power_prior"),
                (pk.K_PROPULSOR, p.battery_upper_bound == "propulsor"),
                (pk.K_STEP_FUEL_LO, p.n_systems * p.delta * float(fuel(gt_lo))),
                (pk.K_STEP_FUEL_UP, p.n_systems * p.delta * float(fuel(gt_up))),
                (pk.K_WINDMILLING, p.windmilling)):
            const[key] = float(np.asarray(value))
        return const, float(fuel(gt_lo))
