"""Point-mass plant: the continuous aircraft dynamics of Section II-A with an inner flight loop.

Where the prediction model (:class:`hybrid_em.plant.PredictionModelPlant`) holds the drive power
of eq. (26) at the start-of-step mass over a whole sample interval, this plant integrates

    m dv/dt + m g sin(gamma)       = T cos(alpha) - D,     D = 1/2 rho S v^2 C_D(alpha)
    m v dgamma/dt + m g cos(gamma) = T sin(alpha) + L,     L = 1/2 rho S v^2 C_L(alpha)
    dh/dt = v sin(gamma),   dm/dt = -n phi,   dE/dt = -P_b

with fixed RK4 sub-steps. An inner loop makes airspeed and flight-path angle follow the guidance
(the flight profile's PCHIP v(t) and gamma(t) = asin(hdot/v)) by feedback linearisation: it asks
for the accelerations

    dv/dt = vdot_ref + k_v (v_ref - v),   dgamma/dt = gammadot_ref + k_gamma (gamma_ref - gamma),

takes alpha from the lift balance and the thrust (drive power P_drv = T cos(alpha) v) from the
drag balance. The step's held inputs (:func:`hybrid_em.plant.inputs.step_inputs`, as for the
prediction model: the setpoint's battery output power P_c and the maps of step k) are held
over the step; the gas turbine
supplies the balance within its limits (parallel: P_gt = P_drv - h^-1(P_c); series: through
motor and generator), exactly as the prediction model splits power. Should the gas turbine
saturate, the aircraft gets the power available and falls behind the guidance; a negative
thrust demand (descent) is met by drag devices, as the prediction model's floor at zero assumes.

Model mismatch (:class:`hybrid_em.plant.PlantSettings`): the atmosphere (the faithful ISA
instead of the authors' single cruise density), the thrust's normal component T sin(alpha) in the
lift balance, and fractional biases on C_D and on the fuel flow. A power-demand disturbance
(:class:`PowerDisturbance`, a seeded Ornstein-Uhlenbeck process w(t) held over each sub-step)
makes the aircraft need P_drv (1 + w): extra drag (gusts, trim, bleed) that the thrust balances,
the flight path unchanged. The angle of attack is not
clipped to the aerodynamic range (the paper checks it a posteriori); the time spent outside the
range is counted in :attr:`PointMassPlant.alpha_excursion_s`. The plant is noise-free; sensor
noise is :class:`hybrid_em.plant.noise.MeasuredPlant`'s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Any

import numpy as np

from ..atmosphere import isa_density_kg_m3, troposphere_density_kg_m3
from ..mission import Mission
from ..powertrain import QuadraticMap
from ..profile import FlightProfile
from ..setpoint import Setpoint
from ..units import W_PER_MW
from .inputs import StepInputs, physical_energy, step_inputs
from .limits import LIMIT_GAS_TURBINE_MAX, LIMIT_MOTOR_RATING, counted, excursions
from .settings import PlantSettings
from .state import NoiseFree, PlantState


@dataclass(frozen=True)
class GuidanceSample:
    """The guidance at an array of times: references and their rates."""

    airspeed_m_s: np.ndarray
    airspeed_rate_m_s2: np.ndarray
    altitude_m: np.ndarray
    flight_path_angle_rad: np.ndarray
    flight_path_angle_rate_rad_s: np.ndarray


class GuidanceReference:
    """Continuous v(t), h(t) and gamma(t) = asin(hdot/v), with rates, from a flight profile.

    The profile's own interpolants, with their derivatives; beyond the mission's end the guidance
    holds its final values with zero rates (FlightProfile clips the time).
    """

    def __init__(self, profile: FlightProfile) -> None:
        self.duration_s = profile.duration_s
        self._v = profile.airspeed_curve
        self._h = profile.altitude_curve
        self._dv = self._v.derivative()
        self._dh = self._h.derivative()
        self._ddh = self._h.derivative(2)
        self._steps: dict[tuple[float, int], np.ndarray] = {}

    @cached_property
    def take_off(self) -> tuple[float, float, float]:
        """Airspeed, flight-path angle and altitude at t = 0 (the plant's initial state)."""
        g0 = self.sample(np.array([0.0]))
        return (float(g0.airspeed_m_s[0]), float(g0.flight_path_angle_rad[0]),
                float(g0.altitude_m[0]))

    def step_references(self, k: int, delta_s: float, n_substeps: int) -> np.ndarray:
        """The references of step k's RK4 sub-steps: rows (v, vdot, gamma, gammadot) at the
        2 n + 1 half sub-steps k delta + j delta / (2 n), j = 0..2n; the same numbers as
        :meth:`sample` at those times, sampled for every step of the mission at once on the
        first call (one vectorised pass instead of one per step)."""
        table = self._steps.get((delta_s, n_substeps))
        if table is None:
            n_rows = math.ceil(self.duration_s / delta_s - 1e-9) + 1
            dt = delta_s / n_substeps
            t = (np.arange(n_rows)[:, None] * delta_s
                 + 0.5 * dt * np.arange(2 * n_substeps + 1)[None, :])
            ref = self.sample(t)
            table = np.stack((ref.airspeed_m_s, ref.airspeed_rate_m_s2,
                              ref.flight_path_angle_rad, ref.flight_path_angle_rate_rad_s),
                             axis=-1)
            self._steps[delta_s, n_substeps] = table
        if k < table.shape[0]:
            return table[k]
        dt = delta_s / n_substeps
        ref = self.sample(k * delta_s + 0.5 * dt * np.arange(2 * n_substeps + 1))
        return np.column_stack((ref.airspeed_m_s, ref.airspeed_rate_m_s2,
                                ref.flight_path_angle_rad, ref.flight_path_angle_rate_rad_s))

    def sample(self, t_s: np.ndarray) -> GuidanceSample:
        t = np.asarray(t_s, dtype=float)
        inside = (t >= 0.0) & (t <= self.duration_s)
        tc = np.clip(t, 0.0, self.duration_s)
        v = self._v(tc)
        dv = np.where(inside, self._dv(tc), 0.0)
        dh = np.where(inside, self._dh(tc), 0.0)
        ddh = np.where(inside, self._ddh(tc), 0.0)
        s = np.clip(dh / v, -1.0, 1.0)
        gamma = np.arcsin(s)
        s_rate = (ddh * v - dh * dv) / (v * v)
        gamma_rate = s_rate / np.sqrt(np.maximum(1.0 - s * s, 1e-12))
        return GuidanceSample(v, dv, self._h(tc), gamma, gamma_rate)


_GUIDANCE: dict[int, tuple[FlightProfile, GuidanceReference]] = {}
"""The guidance of the last few flight profiles (by identity; each entry holds its profile)."""


def guidance_of(profile: FlightProfile) -> GuidanceReference:
    """The profile's guidance, shared by the plants that fly it (it holds no state of a flight:
    the interpolants and the table of the steps' references, sampled once)."""
    entry = _GUIDANCE.get(id(profile))
    if entry is None or entry[0] is not profile:
        if len(_GUIDANCE) >= 8:
            _GUIDANCE.pop(next(iter(_GUIDANCE)))
        entry = _GUIDANCE[id(profile)] = (profile, GuidanceReference(profile))
    return entry[1]


class PowerDisturbance:
    """A seeded Ornstein-Uhlenbeck process w on the relative drive power: stationary standard
    deviation ``std``, correlation time ``time_s``; sampled exactly at each sub-step,
    w_{j+1} = a w_j + std sqrt(1 - a^2) xi_j with a = exp(-dt / time_s), w_0 drawn from the
    stationary law. reset() restarts the sequence (the same seed, the same w)."""

    def __init__(self, std: float, time_s: float, seed: int) -> None:
        self.std = float(std)
        self.time_s = float(time_s)
        self.seed = int(seed)
        self.reset()

    def reset(self) -> None:
        # Its own stream, so that the sensor noise of the same seed is not correlated with it.
        self._rng = np.random.default_rng([self.seed, 0x0D15])
        self._block = np.zeros(0)
        self._next = 0
        self._step: tuple[float, float, float] | None = None
        self.value = float(self.std * self._normals(1)[0]) if self.std > 0.0 else 0.0

    def _normals(self, n: int) -> np.ndarray:
        """The next ``n`` normals of the stream, drawn a block at a time (the generator's
        normals are the same drawn in one call or many)."""
        if self._next + n > len(self._block):
            self._block = np.concatenate((self._block[self._next:], self._rng.standard_normal(
                max(DISTURBANCE_BLOCK, n))))
            self._next = 0
        out = self._block[self._next:self._next + n]
        self._next += n
        return out

    def _coefficients(self, dt_s: float) -> tuple[float, float]:
        """a = exp(-dt / time_s) and the kick std sqrt(1 - a^2) of a sub-step of ``dt_s``."""
        if self._step is None or self._step[0] != dt_s:
            a = math.exp(-dt_s / self.time_s)
            self._step = (dt_s, a, self.std * math.sqrt(1.0 - a * a))
        return self._step[1], self._step[2]

    def draw(self, n: int, dt_s: float) -> list[float]:
        """The values held over the next ``n`` sub-steps of ``dt_s`` each (zeros when off)."""
        if self.std == 0.0:
            return [0.0] * n
        a, kick = self._coefficients(dt_s)
        out = [0.0] * n
        w = self.value
        for j, xi in enumerate(self._normals(n).tolist()):
            out[j] = w
            w = a * w + kick * xi
        self.value = w
        return out

    def draw_array(self, n: int, dt_s: float, kernel: Any) -> np.ndarray:
        """:meth:`draw` as an array, the recursion by the compiled ``kernel`` (the plant's
        point_mass_kernel: the same operations)."""
        if self.std == 0.0:
            return np.zeros(n)
        a, kick = self._coefficients(dt_s)
        out = np.empty(n)
        self.value = float(kernel.ou_path(self.value, a, kick, self._normals(n), out))
        return out


DISTURBANCE_BLOCK = 1024
"""Normals PowerDisturbance draws from its generator at a time."""


class PointMassPlant(NoiseFree):
    """Flies a mission with the continuous point-mass dynamics (see the module docstring).

    Same interface as :class:`hybrid_em.plant.PredictionModelPlant` (noise-free: ``true_state``
    is ``state``). Powers in a state are the averages over the step that led to it.
    """

    def __init__(self, mission: Mission, settings: PlantSettings | None = None) -> None:
        settings = settings or PlantSettings(physics="point_mass")
        if settings.physics != "point_mass":
            raise ValueError(f"plant.physics={settings.physics!r}: PointMassPlant needs "
                             "'point_mass' (use make_plant)")
        if settings.noisy:
            raise ValueError("plant.*_noise_std_*: PointMassPlant is "
                             "noise-free; make_plant adds the sensor noise")
        self.mission = mission
        self.settings = settings
        s = mission.scenario
        self.guidance = guidance_of(mission.flight_profile)
        self.n_substeps = max(1, math.ceil(mission.delta / settings.integration_step_s - 1e-9))
        atmosphere = settings.atmosphere or s.options.atmosphere
        self._isa = atmosphere == "isa"
        self._rho_const = float(troposphere_density_kg_m3(s.options.reference_altitude_m))
        prog = mission.program
        self._parallel = prog.architecture == "parallel"
        self._fuel = _coefficients(prog.fuel_map)
        self._gen = _coefficients(prog.generator_map)
        self._gt_bounds = (float(prog.gas_turbine_power_bounds_mw[0]),
                           float(prog.gas_turbine_power_bounds_mw[1]))
        self._motor_up = float(prog.motor_power_bounds_mw[1])
        self._motor_saturated = False
        """Whether the series drive motor was held at its rating during the current step."""
        self.disturbance = PowerDisturbance(settings.power_disturbance_std,
                                            settings.power_disturbance_time_s, settings.seed)
        self._kernel = None
        self._params: tuple[Mission, np.ndarray] | None = None
        if settings.compiled and self._parallel and not self._isa and not settings.thrust_term:
            # Imported here: only a compiled plant loads numba (plant_sim never does).
            import hybrid_em.plant.point_mass_kernel as point_mass_kernel

            self._kernel = point_mass_kernel
        self.reset()

    # ------------------------------------------------------------------ interface

    def reset(self) -> PlantState:
        v0, gamma0, h0 = self.guidance.take_off
        self.state = PlantState.at_take_off(self.mission, v0, gamma0, h0)
        self.disturbance.reset()
        self.alpha_deg = float("nan")
        """Angle of attack at the end of the last step (deg)."""
        self.alpha_excursion_s = 0.0
        """Time flown so far with alpha outside the aircraft's range (s)."""
        self.max_tracking_error = (0.0, 0.0)
        """Largest |v - v_ref| (m/s) and |gamma - gamma_ref| (rad) at the sub-steps so far."""
        return self.state

    def advance(self, setpoint: Setpoint | None) -> PlantState:
        """Fly one sample interval holding the setpoint's battery output power.

        None means no battery power (gas turbine alone), as for the prediction model.
        """
        st = self.state
        if st.final:
            raise RuntimeError("the mission is over: no step left to fly")
        k = st.step
        inputs = step_inputs(self.mission, st, setpoint)
        self._motor_saturated = False
        delta = self.mission.delta
        n_sub = self.n_substeps
        dt = delta / n_sub
        ref = self.guidance.step_references(k, delta, n_sub)
        if self._kernel is not None:
            return self._advance_compiled(st, inputs, ref, dt)
        refs = ref.tolist()
        x: tuple[float, ...] = (st.airspeed_m_s, st.flight_path_angle_rad, st.altitude_m,
                                st.mass_kg)
        # Integrals over the step of: drive, gas turbine, motor, generator power, shortfall.
        acc = [0.0] * 5
        err_v, err_g = self.max_tracking_error
        alpha_lo, alpha_up = self.mission.scenario.aircraft.alpha_range_deg
        rhs = self._rhs
        disturbance = self.disturbance.draw(n_sub, dt)
        for j in range(n_sub):
            r0, r1, r2 = refs[2 * j], refs[2 * j + 1], refs[2 * j + 2]
            w = disturbance[j]
            d1, p1 = rhs(x, r0, inputs, w)
            xa = tuple(xi + 0.5 * dt * di for xi, di in zip(x, d1, strict=True))
            d2, p2 = rhs(xa, r1, inputs, w)
            xb = tuple(xi + 0.5 * dt * di for xi, di in zip(x, d2, strict=True))
            d3, p3 = rhs(xb, r1, inputs, w)
            xc = tuple(xi + dt * di for xi, di in zip(x, d3, strict=True))
            d4, p4 = rhs(xc, r2, inputs, w)
            x = tuple(xi + dt / 6.0 * (a + 2.0 * b + 2.0 * c + d)
                      for xi, a, b, c, d in zip(x, d1, d2, d3, d4, strict=True))
            for i in range(5):
                acc[i] += dt / 6.0 * (p1[i] + 2.0 * p2[i] + 2.0 * p3[i] + p4[i])
            alpha = p4[5]
            if not alpha_lo <= p1[5] <= alpha_up:
                self.alpha_excursion_s += dt
            err_v = max(err_v, abs(x[0] - r2[0]))
            err_g = max(err_g, abs(x[1] - r2[2]))
        self.alpha_deg = alpha
        self.max_tracking_error = (err_v, err_g)
        return self._finish(st, inputs, x, acc)

    def _finish(self, st: PlantState, inputs: StepInputs, x: tuple[float, ...],
                acc: list[float]) -> PlantState:
        """The state after a step from its integrated (v, gamma, h, m) and integrals."""
        k = st.step
        delta = self.mission.delta
        v, gamma, h, m = x
        burnt = st.mass_kg - m
        nxt = k + 1
        n_sys = self.mission.scenario.aircraft.n_systems
        energy = physical_energy(self.mission, st.energy_mj - delta * inputs.battery_power_mw)
        shortfall = acc[4] / delta
        limits = inputs.limits | (LIMIT_GAS_TURBINE_MAX if shortfall > 0.0 else 0) \
            | (LIMIT_MOTOR_RATING if self._motor_saturated else 0)
        motor = inputs.motor_power_mw if self._parallel else acc[2] / delta
        excursion = excursions(self.mission, st.mass_kg, k, energy, inputs.battery_power_mw,
                               motor, shortfall, compiled=self._kernel is not None)
        self.state = PlantState(
            step=nxt, time_s=nxt * delta, mass_kg=m, fuel_mass_kg=st.fuel_mass_kg - burnt,
            energy_mj=energy, airspeed_m_s=v,
            flight_path_angle_rad=gamma, altitude_m=h,
            drive_power_mw=acc[0] / delta, gas_turbine_power_mw=acc[1] / delta,
            motor_power_mw=acc[2] / delta, generator_power_mw=acc[3] / delta,
            battery_power_mw=inputs.battery_power_mw,
            battery_output_power_mw=inputs.battery_output_power_mw,
            fuel_rate_kg_s=burnt / (n_sys * delta), final=nxt >= self.mission.n_steps,
            demand_shortfall_mw=shortfall,
            **counted(st, inputs.battery_deficit_mw, limits, excursion))
        return self.state

    def _advance_compiled(self, st: PlantState, inputs: StepInputs, refs: np.ndarray,
                          dt: float) -> PlantState:
        """advance() by the compiled kernel (the same operations, see point_mass_kernel)."""
        pk = self._kernel
        assert pk is not None
        p = self._kernel_parameters()
        p[pk.P_MOTOR] = inputs.motor_power_mw
        p[pk.P_FLOORED] = float(inputs.floored)
        p[pk.P_PHI_LO] = inputs.fuel_rate_low_kg_s
        w = self.disturbance.draw_array(self.n_substeps, dt, pk)
        err = np.array([*self.max_tracking_error, self.alpha_excursion_s])
        x0 = np.array([st.airspeed_m_s, st.flight_path_angle_rad, st.altitude_m, st.mass_kg])
        x, acc, alpha = pk.integrate(x0, refs, w, dt, p, err)
        self.alpha_deg = float(alpha)
        self.alpha_excursion_s = float(err[2])  # summed sub-step by sub-step, as advance()
        self.max_tracking_error = (float(err[0]), float(err[1]))
        return self._finish(st, inputs, tuple(float(v) for v in x),
                            [float(v) for v in acc])

    def _kernel_parameters(self) -> np.ndarray:
        """The compiled kernel's parameter vector: the mission's and the plant's numbers, set
        once per mission; the step's (motor power, floor, fuel-rate floor) are the caller's."""
        pk = self._kernel
        assert pk is not None
        if self._params is not None and self._params[0] is self.mission:
            return self._params[1]
        ac = self.mission.scenario.aircraft
        p = np.empty(pk.N_PARAMS)
        p[[pk.P_G, pk.P_NSYS, pk.P_DRAG, pk.P_KV, pk.P_KG, pk.P_RHO, pk.P_S, pk.P_B0, pk.P_B1,
           pk.P_A0, pk.P_A1, pk.P_A2]] = (
            ac.gravity_m_s2, ac.n_systems, 1.0 + self.settings.drag_error,
            self.settings.speed_gain_per_s, self.settings.path_angle_gain_per_s,
            self._rho_const, ac.wing_area_m2, ac.lift_b0, ac.lift_b1_per_deg, ac.drag_a0,
            ac.drag_a1_per_deg, ac.drag_a2_per_deg2)
        p[[pk.P_GT_LO, pk.P_GT_UP, pk.P_F0, pk.P_F1, pk.P_F2, pk.P_FUEL_ERR, pk.P_ALPHA_LO,
           pk.P_ALPHA_UP]] = (self._gt_bounds[0], self._gt_bounds[1], *self._fuel,
                              self.settings.fuel_map_error, *ac.alpha_range_deg)
        self._params = (self.mission, p)
        return p

    # ------------------------------------------------------------------ physics

    def _density(self, altitude_m: float) -> float:
        if self._isa:
            return float(isa_density_kg_m3(altitude_m))
        return self._rho_const

    def _powertrain(self, drive_mw: float, inp: StepInputs
                    ) -> tuple[float, float, float, float, float, float]:
        """Split a drive-power demand (MW per system): (P_gt, motor, P_gen, deficit, shortfall,
        phi). ``deficit`` is the drive power that cannot be delivered (gas turbine saturated);
        ``shortfall`` is the gas-turbine power missing, as the prediction model reports it."""
        gt_lo, gt_up = self._gt_bounds
        demand = inp.demand_mw(drive_mw)
        pc = inp.battery_output_power_mw
        deficit = 0.0
        if self._parallel:
            p_gt = demand - inp.motor_power_mw
            shortfall = max(p_gt - gt_up, 0.0)
            deficit = shortfall
            motor = inp.motor_power_mw
            p_gen = 0.0
        else:
            k0, k1, k2 = inp.motor_coefficients
            # The drive motor delivers at most its rating; the rest is a deficit.
            motor = min(demand, self._motor_up)
            if motor < demand:
                self._motor_saturated = True
            p_gen = k0 + (k1 + k2 * motor) * motor - pc
            p_gt = _monotone(self._gen, p_gen)
            shortfall = max(p_gt - gt_up, 0.0) + demand - motor
            deficit = demand - motor
            if p_gt > gt_up:
                # The generator at the gas turbine's maximum, the motor at what that feeds it.
                p_gen = _inverse(self._gen, gt_up)
                motor = _inverse(inp.motor_coefficients, p_gen + pc)
                deficit = demand - motor
        p_gt = min(max(p_gt, gt_lo), gt_up)
        phi = max(_monotone(self._fuel, p_gt), inp.fuel_rate_low_kg_s)
        phi *= 1.0 + self.settings.fuel_map_error
        return p_gt, motor, p_gen, deficit, shortfall, phi

    def _rhs(self, x: tuple[float, ...], ref: tuple[float, float, float, float],
             inp: StepInputs, disturbance: float = 0.0
             ) -> tuple[tuple[float, float, float, float], tuple[float, ...]]:
        """Closed-loop derivatives (v, gamma, h, m) and the step integrands
        (P_drv, P_gt, motor, P_gen, shortfall; MW per system) plus alpha (deg); the drive
        power needed is scaled by 1 + ``disturbance`` (extra drag the thrust balances)."""
        v, gamma, h, m = x
        v_ref, v_rate, g_ref, g_rate = ref
        s = self.mission.scenario
        ac = s.aircraft
        g = ac.gravity_m_s2
        n_sys = ac.n_systems
        drag_scale = 1.0 + self.settings.drag_error
        a_v = v_rate + self.settings.speed_gain_per_s * (v_ref - v)
        a_g = g_rate + self.settings.path_angle_gain_per_s * (g_ref - gamma)
        q_s = 0.5 * self._density(h) * ac.wing_area_m2 * v * v
        sin_g, cos_g = math.sin(gamma), math.cos(gamma)
        normal = m * (v * a_g + g * cos_g)      # lift (+ thrust's normal part) needed, N
        tangential = m * (a_v + g * sin_g)       # thrust along v needed, less the drag, N
        b0, b1 = ac.lift_b0, ac.lift_b1_per_deg
        a0, a1, a2 = ac.drag_a0, ac.drag_a1_per_deg, ac.drag_a2_per_deg2
        alpha = (normal / q_s - b0) / b1
        if self.settings.thrust_term:
            # Fixed point on alpha: T sin(alpha) = F tan(alpha) with F the thrust along v; the
            # normal thrust is a few per cent of the lift, so this contracts fast.
            for _ in range(50):
                drag = q_s * drag_scale * (a0 + (a1 + a2 * alpha) * alpha)
                thrust_normal = max(tangential + drag, 0.0) * math.tan(math.radians(alpha))
                new = ((normal - thrust_normal) / q_s - b0) / b1
                if abs(new - alpha) <= 1e-12 * (1.0 + abs(alpha)):
                    alpha = new
                    break
                alpha = new
        drag = q_s * drag_scale * (a0 + (a1 + a2 * alpha) * alpha)
        force = tangential + drag                # thrust (or drag devices, < 0) along v, N
        drive_mw = force * v * (1.0 + disturbance) / (n_sys * W_PER_MW)
        p_gt, motor, p_gen, deficit, shortfall, phi = self._powertrain(drive_mw, inp)
        if deficit > 0.0:
            force -= deficit * n_sys * W_PER_MW / v
        lift = q_s * (b0 + b1 * alpha)
        if self.settings.thrust_term:
            lift += max(force, 0.0) * math.tan(math.radians(alpha))
        derivatives = ((force - drag) / m - g * sin_g, (lift - m * g * cos_g) / (m * v),
                       v * sin_g, -n_sys * phi)
        return derivatives, (drive_mw, p_gt, motor, p_gen, shortfall, alpha)

    def with_state(self, state: PlantState) -> PointMassPlant:
        """Continue from a given state, e.g. to fly the second half of a mission."""
        self.state = replace(state)
        return self


def _coefficients(qmap: QuadraticMap) -> tuple[float, float, float]:
    """A constant map's (c0, c1, c2) as floats."""
    return (float(np.asarray(qmap.c0)), float(np.asarray(qmap.c1)), float(np.asarray(qmap.c2)))


def _monotone(c: tuple[float, float, float], x: float) -> float:
    """c0 + c1 x + c2 x^2 on its non-decreasing extension (scalar QuadraticMap.monotone)."""
    c0, c1, c2 = c
    if c2 > 0.0:
        x = max(x, -c1 / (2.0 * c2))
    return c0 + (c1 + c2 * x) * x


def _inverse(c: tuple[float, float, float], y: float) -> float:
    """The x on the monotone branch with c0 + c1 x + c2 x^2 = y (scalar QuadraticMap.inverse)."""
    return float(QuadraticMap(*c).inverse(y))
