"""The power-split setpoint an energy manager hands to the plant for one step."""

from __future__ import annotations

from dataclasses import dataclass

from .result import SolveResult


@dataclass(frozen=True)
class Setpoint:
    """First step of a plan, per propulsion system (MW, kg/s)."""

    step: int
    architecture: str
    battery_power_mw: float
    """Chemical power P_b drawn from the battery (negative: charging)."""
    battery_output_power_mw: float
    """Electrical power P_c delivered by the battery."""
    gas_turbine_power_mw: float
    motor_power_mw: float
    """Parallel: electric motor shaft power P_em; series: the drive motor's power P_drv."""
    generator_power_mw: float
    fuel_rate_kg_s: float
    drive_power_mw: float

    @classmethod
    def from_result(cls, result: SolveResult, step: int) -> Setpoint:
        """The first element of a solved plan."""
        return cls(
            step=step,
            architecture=result.architecture,
            battery_power_mw=float(result.battery_power_mw[0]),
            battery_output_power_mw=float(result.battery_output_power_mw[0]),
            gas_turbine_power_mw=float(result.gas_turbine_power_mw[0]),
            motor_power_mw=float(result.motor_power_mw[0]),
            generator_power_mw=float(result.generator_power_mw[0]),
            fuel_rate_kg_s=float(result.fuel_rate_kg_s[0]),
            drive_power_mw=float(result.drive_power_mw[0]),
        )
