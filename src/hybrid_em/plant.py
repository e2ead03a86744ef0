"""The plant: aircraft mass and battery energy flown one sample interval at a time.

The default physics is the MPC's prediction model: the drive power of step k, at the mass at the
start of the step, held over [k delta, (k+1) delta), the battery supplying what the setpoint asks
and the gas turbine the balance within its limits (series: through generator and motor). With it
a closed loop reproduces the planner's own predictions exactly.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from . import battery
from .mission import Mission
from .setpoint import Setpoint


@dataclass(frozen=True)
class PlantState:
    """State at the start of a step (per system for powers/energy; aircraft for mass)."""

    step: int
    time_s: float
    mass_kg: float
    fuel_mass_kg: float
    energy_mj: float
    airspeed_m_s: float
    flight_path_angle_rad: float
    altitude_m: float
    drive_power_mw: float = 0.0
    """The powers applied over the previous step (zeros at the start)."""
    gas_turbine_power_mw: float = 0.0
    motor_power_mw: float = 0.0
    generator_power_mw: float = 0.0
    battery_power_mw: float = 0.0
    battery_output_power_mw: float = 0.0
    fuel_rate_kg_s: float = 0.0
    final: bool = False
    demand_shortfall_mw: float = 0.0
    """Drive power the gas turbine could not supply over the previous step (saturation)."""


class PredictionModelPlant:
    """Steps the mission with the prediction model's physics (see module docstring)."""

    def __init__(self, mission: Mission) -> None:
        self.mission = mission
        self.reset()

    def reset(self) -> PlantState:
        s = self.mission.scenario
        prof = self.mission.profile
        self.state = PlantState(
            step=0, time_s=0.0, mass_kg=s.aircraft.initial_mass_kg,
            fuel_mass_kg=s.aircraft.fuel_mass_kg, energy_mj=s.battery.initial_energy_mj,
            airspeed_m_s=float(prof.airspeed_m_s[0]),
            flight_path_angle_rad=float(prof.flight_path_angle_rad[0]),
            altitude_m=float(prof.altitude_m[0]), final=self.mission.n_steps == 0)
        return self.state

    def advance(self, setpoint: Setpoint | None) -> PlantState:
        """Apply a setpoint over one step; None means no battery power (gas turbine alone)."""
        st = self.state
        if st.final:
            raise RuntimeError("the mission is over: no step left to fly")
        k = st.step
        prog = self.mission.program
        s = self.mission.scenario
        pt = s.powertrain
        u, r = prog.voltage_v, prog.resistance_ohm
        drive = float(prog.drive.power_mw(st.mass_kg)[k])
        floored = bool(prog.bounds.floor_drive_power[k])
        demand = max(drive, 0.0) if floored else drive
        motor = prog.motor_map
        k0, k1, k2 = float(motor.c0[k]), float(motor.c1[k]), float(motor.c2[k])
        gt_lo, gt_up = pt.gas_turbine_power_bounds_mw
        pc_max = battery.max_output_power_mw(u, r)
        if setpoint is None:
            pc_request = 0.0 if prog.architecture == "series" else k0
        else:
            pc_request = float(setpoint.battery_output_power_mw)
        pc = min(pc_request, pc_max)
        if prog.architecture == "parallel":
            p_em = float(motor.inverse(np.array([pc]))[0]) if k2 > 0 else (pc - k0) / k1
            p_gt = demand - p_em
            p_gen = 0.0
            shortfall = max(p_gt - gt_up, 0.0)
            p_gt = min(max(p_gt, gt_lo), gt_up)
            motor_power = p_em
        else:
            p_el = k0 + k1 * demand + k2 * demand * demand
            p_gen = p_el - pc
            p_gt = float(prog.generator_map.monotone(p_gen)[0])
            shortfall = max(p_gt - gt_up, 0.0)
            p_gt = min(max(p_gt, gt_lo), gt_up)
            motor_power = demand
        phi = max(float(prog.fuel_map.monotone(p_gt)[0]), float(prog.bounds.fuel_rate_low_kg_s[k]))
        pb = float(battery.chemical_power_mw(pc, u, r))
        delta = self.mission.delta
        burnt = s.aircraft.n_systems * delta * phi
        nxt = k + 1
        prof = self.mission.profile
        idx = min(nxt, self.mission.n_steps - 1)
        t_next = nxt * delta
        self.state = PlantState(
            step=nxt, time_s=t_next, mass_kg=st.mass_kg - burnt,
            fuel_mass_kg=st.fuel_mass_kg - burnt, energy_mj=st.energy_mj - delta * pb,
            airspeed_m_s=float(self.mission.flight_profile.airspeed_m_s(t_next)),
            flight_path_angle_rad=float(prof.flight_path_angle_rad[idx]),
            altitude_m=float(self.mission.flight_profile.altitude_m(t_next)),
            drive_power_mw=drive, gas_turbine_power_mw=p_gt, motor_power_mw=motor_power,
            generator_power_mw=p_gen, battery_power_mw=pb, battery_output_power_mw=pc,
            fuel_rate_kg_s=phi, final=nxt >= self.mission.n_steps,
            demand_shortfall_mw=shortfall)
        return self.state

    def with_state(self, state: PlantState) -> "PredictionModelPlant":
        self.state = replace(state)
        return self
