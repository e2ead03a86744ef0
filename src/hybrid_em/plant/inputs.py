"""What a plant holds over one sample interval: the battery's output, the battery power it costs
and the powertrain data of that step. Both physics start every step from this one function, so
the battery side of a step, and the physical limits on it, are the same whichever physics flies
it.

The setpoint is a request; physics decides what is delivered. The battery output P_c is held
within what the hardware can do over the step (:mod:`.limits`): the circuit's maximum U^2/4R,
the motor's rating (parallel: its shaft power within [-P_em_up, P_em_up]), no more energy out
than the battery holds (E never below 0) and none in beyond its capacity, and no more charge
than the gas turbine at its maximum can supply beside the drive power of the step (estimated at
the start-of-step mass, as the prediction model holds it). What is not delivered is the step's
deficit.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np

from .. import battery
from ..mission import Mission
from ..powertrain import QuadraticMap
from ..setpoint import Setpoint
from .limits import (
    LIMIT_BATTERY_EMPTY,
    LIMIT_BATTERY_FULL,
    LIMIT_CIRCUIT_MAX,
    LIMIT_GAS_TURBINE_MAX,
    LIMIT_MOTOR_RATING,
    LIMIT_REQUEST_NOT_FINITE,
)
from .state import PlantState


@dataclass(frozen=True)
class StepInputs:
    """The held inputs of step k (MW per system)."""

    battery_output_power_mw: float
    """P_c applied: the request held within the physical limits (see the module docstring)."""
    battery_power_mw: float
    """P_b = g(P_c), the chemical power drawn."""
    motor_power_mw: float
    """Parallel: h^-1(P_c), the motor's shaft power; series: 0 (the motor follows the demand)."""
    motor_coefficients: tuple[float, float, float]
    """(kappa0, kappa1, kappa2) of the motor map h of step k: P_el = h(P_motor)."""
    floored: bool
    """Whether the drive-power demand of step k is floored at zero (drag devices in descent)."""
    fuel_rate_low_kg_s: float
    """Floor on the fuel rate of step k."""
    requested_output_power_mw: float = 0.0
    """P_c as the setpoint asked (the idle P_c without one; 0 for a non-finite request)."""
    limits: int = 0
    """LIMIT_* bits of the physical limits that held the request back."""

    @property
    def battery_deficit_mw(self) -> float:
        """Battery output asked for but not delivered (MW; < 0: a charge not absorbed)."""
        return self.requested_output_power_mw - self.battery_output_power_mw

    def demand_mw(self, drive_mw: float) -> float:
        """The drive power the powertrain must deliver for a drive-power need."""
        return max(drive_mw, 0.0) if self.floored else drive_mw

    @property
    def motor_map(self) -> QuadraticMap:
        return QuadraticMap(*self.motor_coefficients)


def step_inputs(mission: Mission, state: PlantState, setpoint: Setpoint | None) -> StepInputs:
    """The inputs held over the step that starts at ``state``; no setpoint means no battery
    power (gas turbine alone): P_c = 0 in series, P_c = h(0) (the motor idle) in parallel."""
    table = _table(mission)
    k = state.step
    row = table.steps[k]
    k0, k1, k2 = row.motor
    parallel = table.parallel
    idle = k0 if parallel else 0.0
    limits = 0
    if setpoint is None:
        request = idle
    else:
        request = float(setpoint.battery_output_power_mw)
        if not math.isfinite(request):
            request, limits = idle, LIMIT_REQUEST_NOT_FINITE
    lo, up = _output_limits(mission, state, table, row)
    # The binding limit on each side; should the two conflict, the upper one (the energy held,
    # the circuit, the rating) wins.
    floor, floor_bit = max(lo)
    ceiling, ceiling_bit = min(up)
    pc = request
    if pc < floor:
        pc, limits = floor, limits | floor_bit
    if pc > ceiling:
        pc, limits = ceiling, (limits & ~floor_bit) | ceiling_bit
    pb = _chemical(table, pc)
    capacity = table.capacity_mj
    energy = min(max(state.energy_mj, 0.0), capacity)
    delta = mission.delta
    # Rounding of g(g^-1(E/delta)) must not take the energy past its physical range either.
    if limits & LIMIT_BATTERY_EMPTY:
        pb = min(pb, energy / delta)
    if limits & LIMIT_BATTERY_FULL:
        pb = max(pb, (energy - capacity) / delta)
    return StepInputs(
        battery_output_power_mw=pc, battery_power_mw=pb,
        motor_power_mw=_inverse(row.motor, pc) if parallel else 0.0,
        motor_coefficients=row.motor, floored=row.floored,
        fuel_rate_low_kg_s=row.fuel_rate_low_kg_s,
        requested_output_power_mw=0.0 if limits & LIMIT_REQUEST_NOT_FINITE else request,
        limits=limits)


def physical_energy(mission: Mission, energy_mj: float) -> float:
    """An energy after a step within [0, capacity]: the limits on P_c keep it there but for
    rounding, which this removes."""
    return min(max(energy_mj, 0.0), mission.scenario.battery.capacity_mj)


@dataclass(frozen=True)
class _StepRow:
    """What the inputs of one step take from the program, as floats."""

    motor: tuple[float, float, float]
    """The motor map h of the step (kappa0, kappa1, kappa2)."""
    motor_vertex_mw: float
    """h's vertex -kappa1 / (2 kappa2) (-inf for a linear h)."""
    motor_rating_output_mw: float
    """h(P_em_up): P_c at the motor's rating."""
    motor_floor_output_mw: float
    """h(max(-P_em_up, vertex)): P_c at the motor's lowest shaft power."""
    floored: bool
    fuel_rate_low_kg_s: float
    drive: tuple[float, float, float]
    """The drive power's (eta2, eta1, eta0) of the step: P_drv = eta2 m^2 + eta1 m + eta0."""


@dataclass(frozen=True)
class _ProgramTable:
    """A mission program's numbers that every step's inputs take, once per mission."""

    parallel: bool
    voltage_v: float
    resistance_ohm: float
    capacity_mj: float
    circuit_max_mw: float
    """U^2 / 4R: the largest P_c."""
    peak_chemical_mw: float
    """U^2 / 2R: the P_b at which P_c peaks."""
    circuit_mw: float
    """U^2 / R (MW), the circuit's scale in g and g^-1."""
    gas_turbine_up_mw: float
    motor_up_mw: float
    generator_up_mw: float
    """Series: the generator's output at the gas turbine's maximum (nan in parallel)."""
    steps: tuple[_StepRow, ...]


_TABLES: dict[int, tuple[weakref.ref[Mission], _ProgramTable]] = {}
"""The tables of the missions in use, by id (an entry is dropped once its mission is gone)."""


def _table(mission: Mission) -> _ProgramTable:
    """The mission program's table, built on a mission's first step."""
    entry = _TABLES.get(id(mission))
    if entry is not None and entry[0]() is mission:
        return entry[1]
    for key in [key for key, (ref, _) in _TABLES.items() if ref() is None]:
        del _TABLES[key]
    table = _build_table(mission)
    _TABLES[id(mission)] = (weakref.ref(mission), table)
    return table


def _build_table(mission: Mission) -> _ProgramTable:
    program = mission.program
    u, r = program.voltage_v, program.resistance_ohm
    parallel = program.architecture == "parallel"
    gt_up = program.gas_turbine_power_bounds_mw[1]
    em_up = program.motor_power_bounds_mw[1]
    n = program.horizon
    motor = program.motor_map
    coefficients = [np.broadcast_to(np.asarray(c, dtype=float), (n,)).tolist()
                    for c in (motor.c0, motor.c1, motor.c2)]
    drive = program.drive
    etas = [np.asarray(c, dtype=float).tolist()
            for c in (drive.eta2_mw_per_kg2, drive.eta1_mw_per_kg, drive.eta0_mw)]
    bounds = program.bounds
    floored = bounds.floor_drive_power.tolist()
    phi_lo = np.asarray(bounds.fuel_rate_low_kg_s, dtype=float).tolist()
    rows = []
    for k in range(n):
        h = (coefficients[0][k], coefficients[1][k], coefficients[2][k])
        vertex = _vertex(h)
        rows.append(_StepRow(
            motor=h, motor_vertex_mw=vertex, motor_rating_output_mw=_map(h, em_up),
            motor_floor_output_mw=_map(h, max(-em_up, vertex)), floored=bool(floored[k]),
            fuel_rate_low_kg_s=phi_lo[k], drive=(etas[0][k], etas[1][k], etas[2][k])))
    return _ProgramTable(
        parallel=parallel, voltage_v=u, resistance_ohm=r,
        capacity_mj=mission.scenario.battery.capacity_mj,
        circuit_max_mw=battery.max_output_power_mw(u, r),
        peak_chemical_mw=battery.max_chemical_power_mw(u, r),
        circuit_mw=4.0 * battery.max_output_power_mw(u, r),  # U^2/R exactly (x 4)
        gas_turbine_up_mw=gt_up,
        motor_up_mw=em_up,
        generator_up_mw=math.nan if parallel else float(program.generator_map.inverse(gt_up)),
        steps=tuple(rows))


def _chemical(table: _ProgramTable, pc: float) -> float:
    """battery.chemical_power_mw of one P_c in floats (its formula, the same rounding and the
    same ValueError)."""
    k = table.circuit_mw
    disc = 1.0 - 4.0 * pc / k
    if disc < -1e-12:
        raise ValueError(f"battery output power {pc:.6g} MW exceeds U^2/4R = {k / 4:.6g} MW")
    return 2.0 * pc / (1.0 + math.sqrt(max(disc, 0.0)))


def _output(table: _ProgramTable, pb: float) -> float:
    """battery.output_power_mw of one P_b in floats (its formula, the same rounding)."""
    a = 1.0 / table.circuit_mw
    return pb - a * pb * pb


def _map(c: tuple[float, float, float], x: float) -> float:
    """c0 + (c1 + c2 x) x in floats (QuadraticMap's formula, the same rounding)."""
    return c[0] + (c[1] + c[2] * x) * x


def _vertex(c: tuple[float, float, float]) -> float:
    """QuadraticMap.vertex of one step in floats."""
    return -c[1] / (2.0 * c[2]) if c[2] > 0.0 else -math.inf


def _inverse(c: tuple[float, float, float], y: float) -> float:
    """QuadraticMap.inverse of one step in floats (its formula, the same rounding)."""
    c0, c1, c2 = c
    if c2 > 0.0:
        disc = max(c1 * c1 - 4.0 * c2 * (c0 - y), 0.0)
        return 2.0 * (y - c0) / (c1 + math.sqrt(disc))
    return (y - c0) / c1


def _output_limits(mission: Mission, state: PlantState, table: _ProgramTable, row: _StepRow
                   ) -> tuple[list[tuple[float, int]], list[tuple[float, int]]]:
    """The physical lower and upper limits on P_c over the step, each with its LIMIT_* bit."""
    delta = mission.delta
    capacity = table.capacity_mj
    energy = min(max(state.energy_mj, 0.0), capacity)
    upper = [(table.circuit_max_mw, LIMIT_CIRCUIT_MAX)]
    # The energy held: P_b <= E / delta (g^-1 is increasing up to the circuit's peak).
    if energy / delta < table.peak_chemical_mw:
        upper.append((_output(table, energy / delta), LIMIT_BATTERY_EMPTY))
    # Room left: P_b >= (E - capacity) / delta (a charge, g^-1 increasing there).
    lower = [(_output(table, (energy - capacity) / delta), LIMIT_BATTERY_FULL)]
    gt_up = table.gas_turbine_up_mw
    eta2, eta1, eta0 = row.drive
    mass = state.mass_kg
    drive = eta2 * mass * mass + eta1 * mass + eta0
    demand = max(drive, 0.0) if row.floored else drive
    h = row.motor
    if table.parallel:
        upper.append((row.motor_rating_output_mw, LIMIT_MOTOR_RATING))
        lower.append((row.motor_floor_output_mw, LIMIT_MOTOR_RATING))
        if math.isfinite(demand):
            # A charge through the motor is the gas turbine's: at most gt_up beside the drive.
            lower.append((_map(h, max(min(demand - gt_up, 0.0), row.motor_vertex_mw)),
                          LIMIT_GAS_TURBINE_MAX))
    elif math.isfinite(demand):
        # Series: the generator feeds the motor first; only its headroom can charge.
        d = min(demand, table.motor_up_mw)
        motor_demand = _map(h, d)
        lower.append((min(motor_demand - table.generator_up_mw, 0.0), LIMIT_GAS_TURBINE_MAX))
    return lower, upper
