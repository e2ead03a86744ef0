"""Conversions between hybrid_em_msgs messages and the core's types: the only place where
units change (core: MW, MJ, kg/s per system; messages: SI, W and J).

Functions take a message instance to fill (or read) so that this module imports no rclpy and
can be tested with the generated message classes alone. Every inbound value is checked: a NaN or
infinite field raises :class:`MessageError` naming the field.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from hybrid_em.params import FlightPlan, PlanChange
from hybrid_em.plant import PlantState
from hybrid_em.plant.stepping import SetpointOrigin
from hybrid_em.result import PlanSource, SolveResult, SolverStatus
from hybrid_em.setpoint import Setpoint
from hybrid_em.units import J_PER_MJ, W_PER_MW

if TYPE_CHECKING:  # the session pulls in the solver (numba): not for the plant's node
    from hybrid_em.estimation import Reported
    from hybrid_em.session import Answer

ARCHITECTURE_CODES = {"parallel": 0, "series": 1}
ARCHITECTURE_NAMES = {v: k for k, v in ARCHITECTURE_CODES.items()}


class MessageError(ValueError):
    """An inbound message that cannot be used; the message names the field and the rule."""


def _finite(msg_name: str, field: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise MessageError(f"{msg_name}.{field}={value!r}: must be finite")
    return v


def architecture_code(name: str) -> int:
    try:
        return ARCHITECTURE_CODES[name]
    except KeyError:
        raise MessageError(f"architecture={name!r}: must be 'parallel' or 'series'") from None


def architecture_name(code: int) -> str:
    try:
        return ARCHITECTURE_NAMES[int(code)]
    except KeyError:
        raise MessageError(f"architecture={code!r}: must be 0 (parallel) or 1 (series)") from None


# ------------------------------------------------------------------------ aircraft state


def state_to_msg(state: PlantState, msg: Any, architecture: str, n_systems: int,
                 flight_id: int = 0, scenario_fingerprint: int = 0, plan_id: str = "",
                 plan_revision: int = 0) -> Any:
    """Fill an AircraftState message from the plant's state (header left to the caller); the
    flight, the scenario's fingerprint and the flight plan's id and revision as the plant
    knows them (0, '': not given)."""
    msg.plan_id = str(plan_id)
    msg.plan_revision = int(plan_revision)
    msg.step = int(state.step)
    msg.time = float(state.time_s)
    msg.mass = float(state.mass_kg)
    msg.fuel_mass = float(state.fuel_mass_kg)
    msg.battery_energy = float(state.energy_mj) * J_PER_MJ
    msg.airspeed = float(state.airspeed_m_s)
    msg.flight_path_angle = float(state.flight_path_angle_rad)
    msg.altitude = float(state.altitude_m)
    msg.drive_power = float(state.drive_power_mw) * W_PER_MW
    msg.gas_turbine_power = float(state.gas_turbine_power_mw) * W_PER_MW
    msg.motor_power = float(state.motor_power_mw) * W_PER_MW
    msg.generator_power = float(state.generator_power_mw) * W_PER_MW
    msg.battery_power = float(state.battery_power_mw) * W_PER_MW
    msg.fuel_rate = float(state.fuel_rate_kg_s)
    msg.architecture = architecture_code(architecture)
    msg.n_systems = int(n_systems)
    msg.final = bool(state.final)
    msg.battery_deficit = float(state.battery_deficit_mw) * W_PER_MW
    msg.limits = int(state.limits)
    msg.excursions = int(state.excursions)
    msg.limited_steps = int(state.limited_steps)
    msg.excursion_steps = int(state.excursion_steps)
    msg.demand_shortfall = float(state.demand_shortfall_mw) * W_PER_MW
    msg.flight_id = int(flight_id)
    msg.scenario_fingerprint = int(scenario_fingerprint)
    return msg


def answer_state(session: Any, msg: Any) -> Any:
    """The session's Answer to an AircraftState message (hybrid_em.session.MpcSession): a
    message whose fields cannot be decoded is refused (the last valid plan held), others are
    handled with everything the state says about its mission and flight, and what it reports
    of the step just flown (:func:`reported_from_state`) for the MPC's estimator."""
    step = int(msg.step)
    try:
        state = state_from_msg(msg)
        architecture = architecture_name(msg.architecture)
    except MessageError as exc:
        return session.refuse(step, f"rejected AircraftState at step {step}: {exc}")
    return session.handle(step, state.mass_kg, state.energy_mj, architecture,
                          fuel_mass_kg=state.fuel_mass_kg, n_systems=int(msg.n_systems),
                          time_s=state.time_s, fingerprint=int(msg.scenario_fingerprint),
                          flight_id=int(msg.flight_id) or None,
                          reported=reported_from_state(state),
                          **plan_identity(msg))


def reported_from_state(state: PlantState) -> Reported | None:
    """What a state reports of the step before it (battery power, fuel flow, drive and
    gas-turbine power, per system, in the core's units); None for step 0, which follows no
    step (as the offline loop passes it)."""
    from hybrid_em.estimation import Reported

    if state.step == 0:
        return None
    return Reported(state.battery_power_mw, state.fuel_rate_kg_s, state.drive_power_mw,
                    state.gas_turbine_power_mw)


def plan_identity(msg: Any) -> dict[str, Any]:
    """The flight plan a state or setpoint says it belongs to, as the core's MissionIdentity
    checks it: an empty plan_id means the sender gave none (neither field checked)."""
    plan_id = str(msg.plan_id)
    if not plan_id:
        return {"plan_id": None, "plan_revision": None}
    return {"plan_id": plan_id, "plan_revision": int(msg.plan_revision)}


def state_from_msg(msg: Any) -> PlantState:
    """The core's view of an AircraftState message; rejects non-finite fields."""
    name = "AircraftState"
    f = lambda field: _finite(name, field, getattr(msg, field))  # noqa: E731
    return PlantState(
        step=int(msg.step), time_s=f("time"), mass_kg=f("mass"), fuel_mass_kg=f("fuel_mass"),
        energy_mj=f("battery_energy") / J_PER_MJ, airspeed_m_s=f("airspeed"),
        flight_path_angle_rad=f("flight_path_angle"), altitude_m=f("altitude"),
        drive_power_mw=f("drive_power") / W_PER_MW,
        gas_turbine_power_mw=f("gas_turbine_power") / W_PER_MW,
        motor_power_mw=f("motor_power") / W_PER_MW,
        generator_power_mw=f("generator_power") / W_PER_MW,
        battery_power_mw=f("battery_power") / W_PER_MW,
        battery_output_power_mw=0.0,
        fuel_rate_kg_s=f("fuel_rate"), final=bool(msg.final),
        demand_shortfall_mw=f("demand_shortfall") / W_PER_MW,
        battery_deficit_mw=f("battery_deficit") / W_PER_MW, limits=int(msg.limits),
        excursions=int(msg.excursions), limited_steps=int(msg.limited_steps),
        excursion_steps=int(msg.excursion_steps))


# ------------------------------------------------------------------------ setpoint


def setpoint_to_msg(setpoint: Setpoint, plan: SolveResult, msg: Any,
                    sample_interval_s: float, scenario_fingerprint: int = 0,
                    flight_id: int = 0, plan_id: str = "", plan_revision: int = 0) -> Any:
    """Fill a PowerSplitSetpoint message: the first step and the remaining plan, with what the
    plant checks it against (the planner's sample interval and scenario, the flight answered)."""
    msg.step = int(setpoint.step)
    msg.architecture = architecture_code(setpoint.architecture)
    msg.battery_power = setpoint.battery_power_mw * W_PER_MW
    msg.gas_turbine_power = setpoint.gas_turbine_power_mw * W_PER_MW
    msg.motor_power = setpoint.motor_power_mw * W_PER_MW
    msg.generator_power = setpoint.generator_power_mw * W_PER_MW
    msg.battery_output_power = setpoint.battery_output_power_mw * W_PER_MW
    msg.fuel_rate = setpoint.fuel_rate_kg_s
    msg.fuel_rate_plan = _floats(plan.fuel_rate_kg_s)
    msg.battery_power_plan = _floats(np.asarray(plan.battery_power_mw) * W_PER_MW)
    msg.mass_plan = _floats(plan.mass_kg)
    msg.battery_energy_plan = _floats(np.asarray(plan.energy_mj) * J_PER_MJ)
    msg.sample_interval = float(sample_interval_s)
    msg.scenario_fingerprint = int(scenario_fingerprint)
    msg.flight_id = int(flight_id)
    msg.plan_id = str(plan_id)
    msg.plan_revision = int(plan_revision)
    return msg


def setpoint_origin(msg: Any) -> SetpointOrigin:
    """What a PowerSplitSetpoint says about the mission and flight it was planned for."""
    return SetpointOrigin(sample_interval_s=float(msg.sample_interval),
                          scenario_fingerprint=int(msg.scenario_fingerprint),
                          flight_id=int(msg.flight_id), **plan_identity(msg))


def setpoint_from_msg(msg: Any) -> Setpoint:
    """The core's Setpoint from a PowerSplitSetpoint message; rejects non-finite fields."""
    name = "PowerSplitSetpoint"
    f = lambda field: _finite(name, field, getattr(msg, field))  # noqa: E731
    return Setpoint(
        step=int(msg.step), architecture=architecture_name(msg.architecture),
        battery_power_mw=f("battery_power") / W_PER_MW,
        battery_output_power_mw=f("battery_output_power") / W_PER_MW,
        gas_turbine_power_mw=f("gas_turbine_power") / W_PER_MW,
        motor_power_mw=f("motor_power") / W_PER_MW,
        generator_power_mw=f("generator_power") / W_PER_MW,
        fuel_rate_kg_s=f("fuel_rate"), drive_power_mw=float("nan"))


# ------------------------------------------------------------------------ diagnostics

#: DiagnosticStatus.name of the energy manager's per-step status.
DIAGNOSTIC_NAME = "energy_manager: solver"


def diagnostics_to_msg(answer: Answer, msg: Any, flight_id: int = 0) -> Any:
    """Fill a SolverDiagnostics message from a session's answer (header left to the caller):
    the primary solve's outcome, the applied plan's horizon and predicted fuel, the flight
    answered."""
    none = SolveResult("", answer.status, answer.message)  # no solve / no plan: zeros
    solve = answer.decision.primary if answer.decision is not None else none
    plan = answer.plan if answer.plan is not None else none
    msg.step, msg.solver, msg.message = int(answer.step), solve.solver, answer.message
    msg.status, msg.source = int(answer.status), int(answer.source)
    msg.iterations = int(max(solve.iterations, 0))
    msg.primal_residual = _nan_to_zero(solve.primal_residual)
    msg.dual_residual = _nan_to_zero(solve.dual_residual)
    msg.solve_time = float(solve.solve_time_s)
    msg.horizon_length = int(plan.horizon)
    msg.predicted_fuel = _nan_to_zero(plan.fuel_kg)
    # The bound certifies this step's own plan only; without one, 0 kg is the (trivially
    # valid) bound and the gap is the whole fuel.
    own = answer.source is PlanSource.SOLVER
    msg.lower_bound = _nan_to_zero(solve.lower_bound_kg) if own else 0.0
    msg.duality_gap = msg.predicted_fuel - msg.lower_bound
    msg.fallback, msg.fallback_reason = not own, answer.reason
    msg.flight_id = int(flight_id)
    for field, value in estimate_fields(answer).items():
        setattr(msg, field, value)
    return msg


#: SolverDiagnostics estimate fields: (field, Estimate attribute, factor to the message's unit).
ESTIMATE_FIELDS = (("estimated_battery_energy", "energy_mj", J_PER_MJ),
                   ("estimated_battery_energy_std", "energy_std_mj", J_PER_MJ),
                   ("estimated_mass", "mass_kg", 1.0),
                   ("estimated_mass_std", "mass_std_kg", 1.0),
                   ("drag_factor", "drag_factor", 1.0),
                   ("drag_factor_std", "drag_factor_std", 1.0),
                   ("fuel_map_factor", "fuel_factor", 1.0),
                   ("fuel_map_factor_std", "fuel_factor_std", 1.0))


def estimate_fields(answer: Answer) -> dict[str, float]:
    """The SolverDiagnostics estimate fields of an answer (SI units): its decision's state
    estimate, NaN throughout when there is none (no estimator, a refused state)."""
    estimate = None if answer.decision is None else answer.decision.estimate
    return {field: math.nan if estimate is None else float(getattr(estimate, attr)) * factor
            for field, attr, factor in ESTIMATE_FIELDS}


def diagnostic_level(status: SolverStatus, source: PlanSource) -> int:
    """DiagnosticStatus level: OK (0) for this step's converged solve; WARN (1) for a plan of
    unproven accuracy or not this step's (held, fallback); ERROR (2) for idle or none."""
    if source in (PlanSource.IDLE, PlanSource.NONE):
        return 2
    ok = source is PlanSource.SOLVER and status in (SolverStatus.OPTIMAL, SolverStatus.TRIVIAL)
    return 0 if ok else 1


def diagnostic_status(answer: Answer, diagnostics: Any, msg: Any, key_value: Any,
                      energy_bounds_mj: tuple[float, float]) -> Any:
    """Fill a diagnostic_msgs/DiagnosticStatus (``key_value``: the KeyValue class) from an
    answer and its SolverDiagnostics; key-values in SI units, named in the key."""
    d = diagnostics
    values = {"step": answer.step, "status": answer.status.label,
              "source": answer.source.label, "solver": d.solver, "iterations": d.iterations,
              "solve_time_s": d.solve_time, "duality_gap_kg": d.duality_gap,
              "predicted_fuel_kg": d.predicted_fuel, "fallback_reason": answer.reason,
              "flight_id": int(d.flight_id)}
    if answer.decision is not None and answer.decision.estimate is not None:
        for field, unit in (("estimated_battery_energy", "_j"),
                            ("estimated_battery_energy_std", "_j"), ("estimated_mass", "_kg"),
                            ("estimated_mass_std", "_kg"), ("drag_factor", ""),
                            ("drag_factor_std", ""), ("fuel_map_factor", ""),
                            ("fuel_map_factor_std", "")):
            values[field + unit] = float(getattr(d, field))
    if answer.plan is not None and answer.plan.horizon:
        e = np.asarray(answer.plan.energy_mj, dtype=float)
        values["min_margin_to_energy_low_j"] = float(np.min(e - energy_bounds_mj[0])) * J_PER_MJ
        values["min_margin_to_energy_up_j"] = float(np.min(energy_bounds_mj[1] - e)) * J_PER_MJ
    msg.level = bytes([diagnostic_level(answer.status, answer.source)])
    msg.name = DIAGNOSTIC_NAME
    msg.message = f"step {answer.step}: {answer.status.label}, plan from {answer.source.label}" \
        + (f" ({answer.reason})" if answer.reason else "")
    msg.values = [key_value(key=k, value=f"{v:.6g}" if isinstance(v, float) else str(v))
                  for k, v in values.items()]
    return msg


def _nan_to_zero(x: float) -> float:
    """Residuals a solver does not compute are NaN in the core; the message carries 0."""
    x = float(x)
    return x if math.isfinite(x) else 0.0


def _floats(values: Sequence[float] | np.ndarray) -> list[float]:
    return [float(v) for v in np.asarray(values, dtype=float).ravel()]


# ------------------------------------------------------------------------ guidance


def guidance_fields(profile: Any, start_s: float | None = None,
                    end_s: float | None = None) -> dict[str, list[float]]:
    """Arrays of a sampled profile (hybrid_em.profile.SampledProfile) within [start, end]."""
    t = np.asarray(profile.time_s)
    keep = np.ones(t.shape, dtype=bool)
    if start_s is not None:
        keep &= t >= start_s - 1e-9
    if end_s is not None:
        keep &= t <= end_s + 1e-9
    return {
        "time": _floats(t[keep]),
        "airspeed": _floats(np.asarray(profile.airspeed_m_s)[keep]),
        "flight_path_angle": _floats(np.asarray(profile.flight_path_angle_rad)[keep]),
        "altitude": _floats(np.asarray(profile.altitude_m)[keep]),
        "airspeed_rate": _floats(np.asarray(profile.airspeed_rate_m_s2)[keep]),
        "flight_path_angle_rate": _floats(
            np.asarray(profile.flight_path_angle_rate_rad_s)[keep]),
        "climb_rate": _floats(np.asarray(profile.climb_rate_m_s)[keep]),
    }


def fill_guidance(msg: Any, fields: dict[str, list[float]]) -> Any:
    """Copy guidance arrays into a GuidanceProfile message or GetGuidance response."""
    for key, values in fields.items():
        setattr(msg, key, values)
    return msg


# ------------------------------------------------------------------------ flight plan

#: PlanChange.kind codes (hybrid_em_msgs/PlanChange constants) of the core's change kinds.
CHANGE_CODES = {"hold": 0, "cruise_altitude": 1, "cruise_airspeed": 2, "cut": 3}
CHANGE_KINDS = {v: k for k, v in CHANGE_CODES.items()}


#: AmendFlightPlan.Response.refusal codes of the core's refusal kinds (AmendmentRefused.kind).
REFUSAL_CODES = {"past": 1, "malformed": 2, "unflyable": 3}
REFUSAL_KINDS = {v: k for k, v in REFUSAL_CODES.items()}


def amend_request_fields(amendment: Any, at_time_s: float) -> dict[str, Any]:
    """An AmendFlightPlan request's fields for the core's ``amendment`` (hybrid_em.amendments)
    started at ``at_time_s``; the request's kinds are PlanChange's (CHANGE_CODES)."""
    from hybrid_em.amendments import CruiseAirspeed, CruiseAltitude, Cut, Hold

    if isinstance(amendment, Hold):
        kind, value, rate = "hold", amendment.hold_s, 0.0
    elif isinstance(amendment, Cut):
        kind, value, rate = "cut", amendment.cut_s, 0.0
    elif isinstance(amendment, CruiseAltitude):
        kind, value, rate = ("cruise_altitude", amendment.cruise_altitude_m,
                             amendment.vertical_rate_m_s)
    elif isinstance(amendment, CruiseAirspeed):
        kind, value, rate = ("cruise_airspeed", amendment.cruise_airspeed_m_s,
                             amendment.acceleration_m_s2)
    else:
        raise TypeError(f"amendment={amendment!r}: not an amendment")
    return {"kind": CHANGE_CODES[kind], "at_time": float(at_time_s), "value": float(value),
            "rate": float(rate)}


def amendment_from_request(request: Any) -> Any:
    """The core's amendment an AmendFlightPlan request asks for (rate 0: the default);
    AmendmentRefused('malformed') naming the field and the rule."""
    from hybrid_em.amendments import (
        AmendmentRefused,
        CruiseAirspeed,
        CruiseAltitude,
        Cut,
        Hold,
    )

    kind, at_s, value, rate = (int(request.kind), float(request.at_time),
                               float(request.value), float(request.rate))
    try:
        if kind == CHANGE_CODES["hold"]:
            return Hold(at_s, value)
        if kind == CHANGE_CODES["cut"]:
            return Cut(at_s, value)
        if kind == CHANGE_CODES["cruise_altitude"]:
            return CruiseAltitude(at_s, value, rate) if rate else CruiseAltitude(at_s, value)
        if kind == CHANGE_CODES["cruise_airspeed"]:
            return CruiseAirspeed(at_s, value, rate) if rate else CruiseAirspeed(at_s, value)
    except ValueError as exc:
        raise AmendmentRefused("malformed", str(exc)) from None
    raise AmendmentRefused("malformed", f"kind={kind}: must be HOLD (0), CRUISE_ALTITUDE (1), "
                           "CRUISE_AIRSPEED (2) or CUT (3)")


def fill_plan(msg: Any, plan: FlightPlan, change_cls: Any) -> Any:
    """Fill a GuidanceProfile's definition of ``plan`` (its id, revision, duration, the filed
    waypoints and the accepted changes as ``change_cls`` messages, PlanChange)."""
    msg.plan_id = plan.plan_id
    msg.revision = int(plan.revision)
    msg.duration = float(plan.duration_s)
    msg.speed_waypoint_time = [float(t) for t, _ in plan.speed_waypoints]
    msg.speed_waypoint_value = [float(v) for _, v in plan.speed_waypoints]
    msg.altitude_waypoint_time = [float(t) for t, _ in plan.altitude_waypoints]
    msg.altitude_waypoint_value = [float(v) for _, v in plan.altitude_waypoints]
    msg.changes = [change_cls(kind=CHANGE_CODES[c.kind], start_time=float(c.start_s),
                              value=float(c.value), rate=float(c.rate)) for c in plan.changes]
    return msg


def plan_from_msg(msg: Any) -> FlightPlan:
    """The FlightPlan a GuidanceProfile defines, identical (to the bit) to the one it was
    filled from; MessageError naming the field when it defines none."""
    name = "GuidanceProfile"
    if not msg.plan_id:
        raise MessageError(f"{name}.plan_id='': no flight plan defined (a profile without its "
                           "plan's definition)")
    pairs = {}
    for key in ("speed", "altitude"):
        times = [float(t) for t in getattr(msg, f"{key}_waypoint_time")]
        values = [float(v) for v in getattr(msg, f"{key}_waypoint_value")]
        if len(times) != len(values):
            raise MessageError(f"{name}.{key}_waypoint_value: {len(values)} values for "
                               f"{len(times)} times (must be as many)")
        pairs[key] = tuple((t, v) for t, v in zip(times, values, strict=True))
    changes = []
    for i, c in enumerate(msg.changes):
        kind = CHANGE_KINDS.get(int(c.kind))
        if kind is None:
            raise MessageError(f"{name}.changes[{i}].kind={int(c.kind)}: must be one of "
                               f"{sorted(CHANGE_KINDS)}")
        changes.append((kind, float(c.start_time), float(c.value), float(c.rate)))
    try:
        plan = FlightPlan(duration_s=float(msg.duration), speed_waypoints=pairs["speed"],
                          altitude_waypoints=pairs["altitude"], plan_id=str(msg.plan_id),
                          changes=tuple(PlanChange(*c) for c in changes))
    except ValueError as exc:
        raise MessageError(f"{name}: {exc}") from None
    if plan.revision != int(msg.revision):
        raise MessageError(f"{name}.revision={int(msg.revision)}: must be the number of its "
                           f"changes ({plan.revision})")
    return plan
