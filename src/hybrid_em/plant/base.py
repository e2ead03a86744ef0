"""The plant: aircraft mass and battery energy flown one sample interval at a time.

The default physics is the MPC's prediction model: the drive power of step k, at the mass at the
start of the step, held over [k delta, (k+1) delta), the battery supplying what the setpoint asks
and the gas turbine the balance within its limits (series: through generator and motor). With it
a closed loop reproduces the planner's own predictions exactly.

The alternative physics, :class:`hybrid_em.plant.point_mass.PointMassPlant`, integrates the
continuous point-mass dynamics of Section II-A with an inner flight loop, optionally with model
mismatch.
:class:`PlantSettings` chooses between them and :func:`make_plant` builds either; sensor noise on
the measured mass and energy (:class:`MeasuredPlant`) can be added to both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal, Protocol

import numpy as np

from .. import battery
from ..mission import Mission
from ..params import ConfigError
from ..powertrain import QuadraticMap
from ..setpoint import Setpoint

Physics = Literal["prediction_model", "point_mass"]
PHYSICS = ("prediction_model", "point_mass")
ATMOSPHERES = ("cruise_reference", "isa")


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

    @classmethod
    def at_take_off(cls, mission: "Mission", airspeed_m_s: float, flight_path_angle_rad: float,
                    altitude_m: float) -> "PlantState":
        """Step 0 of a mission: take-off mass, full fuel, initial battery energy."""
        s = mission.scenario
        return cls(step=0, time_s=0.0, mass_kg=s.aircraft.initial_mass_kg,
                   fuel_mass_kg=s.aircraft.fuel_mass_kg, energy_mj=s.battery.initial_energy_mj,
                   airspeed_m_s=airspeed_m_s, flight_path_angle_rad=flight_path_angle_rad,
                   altitude_m=altitude_m, final=mission.n_steps == 0)


class PredictionModelPlant:
    """Steps the mission with the prediction model's physics (see module docstring)."""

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
        s = self.mission.scenario
        pt = s.powertrain
        u, r = prog.voltage_v, prog.resistance_ohm
        drive = float(prog.drive.power_mw(st.mass_kg)[k])
        floored = bool(prog.bounds.floor_drive_power[k])
        demand = max(drive, 0.0) if floored else drive
        motor = prog.motor_map
        k0, k1, k2 = (float(np.asarray(c)[k]) for c in (motor.c0, motor.c1, motor.c2))
        gt_lo, gt_up = pt.gas_turbine_power_bounds_mw
        pc_max = battery.max_output_power_mw(u, r)
        if setpoint is None:
            pc_request = 0.0 if prog.architecture == "series" else k0
        else:
            pc_request = float(setpoint.battery_output_power_mw)
        pc = min(pc_request, pc_max)
        if prog.architecture == "parallel":
            p_em = float(QuadraticMap(k0, k1, k2).inverse(pc))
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


# ---------------------------------------------------------------------------- settings, factory


@dataclass(frozen=True)
class PlantSettings:
    """How the plant flies a mission: its physics, model mismatch and sensor noise.

    The defaults are the prediction model without noise (a perfect-model plant). The mismatch
    options (``atmosphere``, ``thrust_term``, ``drag_error``, ``fuel_map_error``) exist only for
    the point-mass physics; setting one with ``physics='prediction_model'`` is an error.
    """

    physics: Physics = "prediction_model"
    """'prediction_model': the MPC's own discrete model; 'point_mass': Section II-A integrated."""
    integration_step_s: float = 1.0
    """Fixed sub-step of the point-mass integration (s); each sample interval is split into
    ceil(delta / integration_step_s) equal sub-steps."""
    atmosphere: str | None = None
    """Air density of the point-mass plant: None for the scenario's own model, or an override,
    'cruise_reference' (one density, the authors') or 'isa' (rho(h), the faithful atmosphere)."""
    thrust_term: bool = False
    """Include the thrust's normal component T sin(alpha) in the lift balance (the prediction
    model neglects it, Section IV-B)."""
    drag_error: float = 0.0
    """Fractional bias on the drag coefficient: the plant flies C_D * (1 + drag_error)."""
    fuel_map_error: float = 0.0
    """Fractional bias on the fuel flow: the plant burns phi * (1 + fuel_map_error)."""
    mass_noise_std_kg: float = 0.0
    """Standard deviation of the Gaussian noise on the measured mass (and fuel mass), kg."""
    energy_noise_std_mj: float = 0.0
    """Standard deviation of the Gaussian noise on the measured battery energy, MJ per system."""
    seed: int = 0
    """Seed of the sensor noise (numpy default_rng); reset() restarts the sequence."""
    speed_gain_per_s: float = 0.1
    """Inner loop: proportional correction of the airspeed error (1/s)."""
    path_angle_gain_per_s: float = 0.2
    """Inner loop: proportional correction of the flight-path-angle error (1/s)."""

    def __post_init__(self) -> None:
        def bad(key: str, value: object, rule: str) -> None:
            raise ConfigError(f"plant.{key}={value!r}: {rule}")

        def finite(key: str, value: object) -> float:
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                bad(key, value, "must be a finite number")
            return float(value)  # type: ignore[arg-type]

        if self.physics not in PHYSICS:
            bad("physics", self.physics, f"must be one of {list(PHYSICS)}")
        if finite("integration_step_s", self.integration_step_s) <= 0.0:
            bad("integration_step_s", self.integration_step_s, "must be > 0")
        if self.atmosphere is not None and self.atmosphere not in ATMOSPHERES:
            bad("atmosphere", self.atmosphere, f"must be None or one of {list(ATMOSPHERES)}")
        if not isinstance(self.thrust_term, bool):
            bad("thrust_term", self.thrust_term, "must be true or false")
        for key in ("drag_error", "fuel_map_error"):
            if not -1.0 < finite(key, getattr(self, key)) < 1.0:
                bad(key, getattr(self, key), "must lie in (-1, 1) (a fractional bias)")
        for key in ("mass_noise_std_kg", "energy_noise_std_mj"):
            if finite(key, getattr(self, key)) < 0.0:
                bad(key, getattr(self, key), "must be >= 0")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            bad("seed", self.seed, "must be an integer >= 0")
        for key in ("speed_gain_per_s", "path_angle_gain_per_s"):
            gain = finite(key, getattr(self, key))
            if gain <= 0.0:
                bad(key, gain, "must be > 0")
            if gain * self.integration_step_s > 1.0:
                bad(key, gain, f"times integration_step_s ({self.integration_step_s} s) must "
                    "not exceed 1 (the inner loop would be under-resolved)")
        if self.physics == "prediction_model":
            defaults = {"atmosphere": None, "thrust_term": False, "drag_error": 0.0,
                        "fuel_map_error": 0.0}
            for key, default in defaults.items():
                if getattr(self, key) != default:
                    bad(key, getattr(self, key),
                        "model mismatch needs physics='point_mass' (the prediction model is the "
                        "MPC's own model)")

    @property
    def noisy(self) -> bool:
        return self.mass_noise_std_kg > 0.0 or self.energy_noise_std_mj > 0.0


class Plant(Protocol):
    """What every plant offers: a measured state, a reset and one step per setpoint."""

    mission: Mission
    state: PlantState

    def reset(self) -> PlantState: ...

    def advance(self, setpoint: Setpoint | None) -> PlantState: ...


class SensorNoise:
    """Seeded Gaussian noise on the measured mass (also fuel mass) and battery energy."""

    def __init__(self, mass_std_kg: float, energy_std_mj: float, seed: int) -> None:
        self.mass_std_kg = float(mass_std_kg)
        self.energy_std_mj = float(energy_std_mj)
        self.seed = int(seed)
        self.reset()

    def reset(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    def measure(self, true: PlantState) -> PlantState:
        """The state as measured: the fuel gauge's error shows in both mass and fuel mass."""
        if self.mass_std_kg == 0.0 and self.energy_std_mj == 0.0:
            return true
        dm, de = self._rng.standard_normal(2)
        dm *= self.mass_std_kg
        de *= self.energy_std_mj
        return replace(true, mass_kg=true.mass_kg + dm, fuel_mass_kg=true.fuel_mass_kg + dm,
                       energy_mj=true.energy_mj + de)


class MeasuredPlant:
    """Any plant seen through noisy sensors: ``state`` is measured, ``true_state`` is not."""

    def __init__(self, plant: Plant, noise: SensorNoise) -> None:
        self.plant = plant
        self.mission = plant.mission
        self.noise = noise
        self.reset()

    @property
    def true_state(self) -> PlantState:
        return self.plant.state

    def reset(self) -> PlantState:
        self.noise.reset()
        self.state = self.noise.measure(self.plant.reset())
        return self.state

    def advance(self, setpoint: Setpoint | None) -> PlantState:
        self.state = self.noise.measure(self.plant.advance(setpoint))
        return self.state


def make_plant(mission: Mission, settings: PlantSettings | None = None) -> Plant:
    """The plant that ``settings`` describe, reset to the start of the mission."""
    settings = settings or PlantSettings()
    if settings.physics == "point_mass":
        from .point_mass import PointMassPlant  # imports this module: import here

        return PointMassPlant(mission, settings)
    plant: Plant = PredictionModelPlant(mission)
    if settings.noisy:
        plant = MeasuredPlant(plant, SensorNoise(
            settings.mass_noise_std_kg, settings.energy_noise_std_mj, settings.seed))
    return plant
