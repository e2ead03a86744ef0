"""The prediction-model plant: the MPC's own discrete model flown as the plant.

The drive power of step k, at the mass at the start of the step, is held over
[k delta, (k+1) delta), the battery supplying what the setpoint asks and the gas turbine the
balance within its limits (series: through generator and motor). With it a closed loop
reproduces the planner's own predictions exactly.
"""

from __future__ import annotations

from dataclasses import replace

from ..mission import Mission
from ..setpoint import Setpoint
from .inputs import physical_energy, step_inputs
from .limits import LIMIT_GAS_TURBINE_MAX, LIMIT_MOTOR_RATING, counted, excursions
from .state import NoiseFree, PlantState


class PredictionModelPlant(NoiseFree):
    """Steps the mission with the prediction model's physics (see the module docstring)."""

    def __init__(self, mission: Mission) -> None:
        self.mission = mission
        self.reset()

    def reset(self) -> PlantState:
        prof = self.mission.profile
        self.state = PlantState.at_take_off(
            self.mission, float(prof.airspeed_m_s[0]), float(prof.flight_path_angle_rad[0]),
            float(prof.altitude_m[0]))
        return self.state

    def advance(self, setpoint: Setpoint | None) -> PlantState:
        """Apply a setpoint over one step; None means no battery power (gas turbine alone)."""
        st = self.state
        if st.final:
            raise RuntimeError("the mission is over: no step left to fly")
        k = st.step
        prog = self.mission.program
        inputs = step_inputs(self.mission, st, setpoint)
        limits = inputs.limits
        drive = float(prog.drive.power_mw(st.mass_kg)[k])
        demand = inputs.demand_mw(drive)
        gt_lo, gt_up = self.mission.scenario.powertrain.gas_turbine_power_bounds_mw
        em_up = self.mission.scenario.powertrain.motor_power_bounds_mw[1]
        pc = inputs.battery_output_power_mw
        shortfall = 0.0
        if prog.architecture == "parallel":
            motor_power = inputs.motor_power_mw
            p_gt = demand - motor_power
            p_gen = 0.0
        else:
            # The drive motor delivers at most its rating; the rest of the demand is missing.
            motor_power = min(demand, em_up)
            if motor_power < demand:
                shortfall, limits = demand - motor_power, limits | LIMIT_MOTOR_RATING
            k0, k1, k2 = inputs.motor_coefficients
            p_gen = k0 + k1 * motor_power + k2 * motor_power * motor_power - pc
            p_gt = float(prog.generator_map.monotone(p_gen)[0])
        if p_gt > gt_up:
            shortfall, limits = shortfall + p_gt - gt_up, limits | LIMIT_GAS_TURBINE_MAX
        p_gt = min(max(p_gt, gt_lo), gt_up)
        phi = max(float(prog.fuel_map.monotone(p_gt)[0]), inputs.fuel_rate_low_kg_s)
        pb = inputs.battery_power_mw
        delta = self.mission.delta
        burnt = self.mission.scenario.aircraft.n_systems * delta * phi
        nxt = k + 1
        idx = min(nxt, self.mission.n_steps - 1)
        t_next = nxt * delta
        flight = self.mission.flight_profile
        energy = physical_energy(self.mission, st.energy_mj - delta * pb)
        excursion = excursions(self.mission, st.mass_kg, k, energy, pb, motor_power, shortfall)
        self.state = PlantState(
            step=nxt, time_s=t_next, mass_kg=st.mass_kg - burnt,
            fuel_mass_kg=st.fuel_mass_kg - burnt, energy_mj=energy,
            airspeed_m_s=float(flight.airspeed_m_s(t_next)),
            flight_path_angle_rad=float(self.mission.profile.flight_path_angle_rad[idx]),
            altitude_m=float(flight.altitude_m(t_next)),
            drive_power_mw=drive, gas_turbine_power_mw=p_gt, motor_power_mw=motor_power,
            generator_power_mw=p_gen, battery_power_mw=pb, battery_output_power_mw=pc,
            fuel_rate_kg_s=phi, final=nxt >= self.mission.n_steps,
            demand_shortfall_mw=shortfall,
            **counted(st, inputs.battery_deficit_mw, limits, excursion))
        return self.state

    def with_state(self, state: PlantState) -> PredictionModelPlant:
        self.state = replace(state)
        return self
