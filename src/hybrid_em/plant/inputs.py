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
    program = mission.program
    k = state.step
    motor = program.motor_map
    k0, k1, k2 = (float(np.asarray(c)[k]) for c in (motor.c0, motor.c1, motor.c2))
    h = QuadraticMap(k0, k1, k2)
    u, r = program.voltage_v, program.resistance_ohm
    parallel = program.architecture == "parallel"
    idle = k0 if parallel else 0.0
    limits = 0
    if setpoint is None:
        request = idle
    else:
        request = float(setpoint.battery_output_power_mw)
        if not math.isfinite(request):
            request, limits = idle, LIMIT_REQUEST_NOT_FINITE
    floored = bool(program.bounds.floor_drive_power[k])
    lo, up = _output_limits(mission, state, h, floored)
    # The binding limit on each side; should the two conflict, the upper one (the energy held,
    # the circuit, the rating) wins.
    floor, floor_bit = max(lo)
    ceiling, ceiling_bit = min(up)
    pc = request
    if pc < floor:
        pc, limits = floor, limits | floor_bit
    if pc > ceiling:
        pc, limits = ceiling, (limits & ~floor_bit) | ceiling_bit
    pb = float(battery.chemical_power_mw(pc, u, r))
    energy = min(max(state.energy_mj, 0.0), mission.scenario.battery.capacity_mj)
    delta = mission.delta
    # Rounding of g(g^-1(E/delta)) must not take the energy past its physical range either.
    if limits & LIMIT_BATTERY_EMPTY:
        pb = min(pb, energy / delta)
    if limits & LIMIT_BATTERY_FULL:
        pb = max(pb, (energy - mission.scenario.battery.capacity_mj) / delta)
    return StepInputs(
        battery_output_power_mw=pc, battery_power_mw=pb,
        motor_power_mw=float(h.inverse(pc)) if parallel else 0.0,
        motor_coefficients=(k0, k1, k2), floored=floored,
        fuel_rate_low_kg_s=float(program.bounds.fuel_rate_low_kg_s[k]),
        requested_output_power_mw=0.0 if limits & LIMIT_REQUEST_NOT_FINITE else request,
        limits=limits)


def physical_energy(mission: Mission, energy_mj: float) -> float:
    """An energy after a step within [0, capacity]: the limits on P_c keep it there but for
    rounding, which this removes."""
    return min(max(energy_mj, 0.0), mission.scenario.battery.capacity_mj)


def _output_limits(mission: Mission, state: PlantState, h: QuadraticMap, floored: bool
                   ) -> tuple[list[tuple[float, int]], list[tuple[float, int]]]:
    """The physical lower and upper limits on P_c over the step, each with its LIMIT_* bit."""
    program = mission.program
    s = mission.scenario
    u, r = program.voltage_v, program.resistance_ohm
    k = state.step
    delta = mission.delta
    capacity = s.battery.capacity_mj
    energy = min(max(state.energy_mj, 0.0), capacity)
    pb_peak = battery.max_chemical_power_mw(u, r)
    upper = [(battery.max_output_power_mw(u, r), LIMIT_CIRCUIT_MAX)]
    # The energy held: P_b <= E / delta (g^-1 is increasing up to the circuit's peak).
    if energy / delta < pb_peak:
        upper.append((float(battery.output_power_mw(energy / delta, u, r)), LIMIT_BATTERY_EMPTY))
    # Room left: P_b >= (E - capacity) / delta (a charge, g^-1 increasing there).
    lower = [(float(battery.output_power_mw((energy - capacity) / delta, u, r)),
              LIMIT_BATTERY_FULL)]
    gt_up = program.gas_turbine_power_bounds_mw[1]
    em_up = program.motor_power_bounds_mw[1]
    c = program.drive
    mass = state.mass_kg
    drive = float(c.eta2_mw_per_kg2[k]) * mass * mass + float(c.eta1_mw_per_kg[k]) * mass \
        + float(c.eta0_mw[k])
    demand = max(drive, 0.0) if floored else drive
    if program.architecture == "parallel":
        vertex = float(h.vertex())
        upper.append((float(h(em_up)), LIMIT_MOTOR_RATING))
        lower.append((float(h(max(-em_up, vertex))), LIMIT_MOTOR_RATING))
        if math.isfinite(demand):
            # A charge through the motor is the gas turbine's: at most gt_up beside the drive.
            lower.append((float(h(max(min(demand - gt_up, 0.0), vertex))),
                          LIMIT_GAS_TURBINE_MAX))
    elif math.isfinite(demand):
        # Series: the generator feeds the motor first; only its headroom can charge.
        gen_up = float(program.generator_map.inverse(gt_up))
        d = min(demand, em_up)
        motor_demand = float(h.c0 + (h.c1 + h.c2 * d) * d)
        lower.append((min(motor_demand - gen_up, 0.0), LIMIT_GAS_TURBINE_MAX))
    return lower, upper
