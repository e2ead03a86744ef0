"""What a plant holds over one sample interval: the battery's output, the battery power it costs
and the powertrain data of that step. Both physics start every step from this one function, so
the battery side of a step is the same whichever physics flies it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import battery
from ..powertrain import QuadraticMap
from ..program import HorizonProgram
from ..setpoint import Setpoint


@dataclass(frozen=True)
class StepInputs:
    """The held inputs of step k (MW per system)."""

    battery_output_power_mw: float
    """P_c: the setpoint's, clipped at the battery's maximum output U^2/(4R)."""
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

    def demand_mw(self, drive_mw: float) -> float:
        """The drive power the powertrain must deliver for a drive-power need."""
        return max(drive_mw, 0.0) if self.floored else drive_mw

    @property
    def motor_map(self) -> QuadraticMap:
        return QuadraticMap(*self.motor_coefficients)


def step_inputs(program: HorizonProgram, k: int, setpoint: Setpoint | None) -> StepInputs:
    """The inputs held over step k; no setpoint means no battery power (gas turbine alone):
    P_c = 0 in series, P_c = h(0) (the motor idle) in parallel."""
    motor = program.motor_map
    k0, k1, k2 = (float(np.asarray(c)[k]) for c in (motor.c0, motor.c1, motor.c2))
    u, r = program.voltage_v, program.resistance_ohm
    parallel = program.architecture == "parallel"
    if setpoint is None:
        pc_request = k0 if parallel else 0.0
    else:
        pc_request = float(setpoint.battery_output_power_mw)
    pc = min(pc_request, battery.max_output_power_mw(u, r))
    return StepInputs(
        battery_output_power_mw=pc, battery_power_mw=float(battery.chemical_power_mw(pc, u, r)),
        motor_power_mw=float(QuadraticMap(k0, k1, k2).inverse(pc)) if parallel else 0.0,
        motor_coefficients=(k0, k1, k2),
        floored=bool(program.bounds.floor_drive_power[k]),
        fuel_rate_low_kg_s=float(program.bounds.fuel_rate_low_kg_s[k]))
