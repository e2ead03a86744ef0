"""One case of a study or campaign: a JSON spec turned into a scenario, solved, and recorded.

A spec is a plain mapping (so that it hashes, pickles and round-trips through a result file):

- ``params``: parameter set name or YAML path; ``architecture``; ``delta`` (s, optional);
- ``set``: dotted overrides of the scenario (``battery.mass_kg``, ``options.windmilling``, ...),
  plus two derived keys that scale the flight plan: ``flight_plan.max_altitude_m`` (altitude
  waypoints scaled, and the reference altitude of the one-density atmosphere moved with them)
  and ``flight_plan.max_airspeed_m_s`` (every speed waypoint scaled);
- ``battery_moves_aircraft``: the take-off mass changes by n times the battery's change of mass
  (a bigger battery is carried, not traded against payload);
- ``strategy``: admm, oracle, constant_mass, cdcs, conventional or nlp; ``mode``: open_loop
  (one whole-flight solve) or closed_loop (the shrinking-horizon MPC flown on the prediction
  model, :func:`hybrid_em.studies.closed_loop.fly`);
- ``admm``: AdmmSettings fields; ``oracle``: the backend's options (Clarabel tolerances);
- ``plant``: PlantSettings fields of the closed loop's plant (physics, model mismatch, sensor
  noise; default: the prediction model); ``mpc``: MpcSettings fields (e.g. energy_reserve_mj);
- ``label``: the study's own tags for the case (the swept value), carried into the record.

:func:`run_case` returns a JSON-ready record: the outcome's figures and the time series.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..params import PARAMETER_SETS, ConfigError, Scenario, from_mapping, load_scenario

STRATEGIES = ("admm", "oracle", "constant_mass", "cdcs", "conventional", "nlp")
MODES = ("open_loop", "closed_loop")
SPEC_KEYS = ("params", "architecture", "delta", "set", "battery_moves_aircraft", "strategy",
             "mode", "admm", "oracle", "plant", "mpc", "label")
DERIVED_KEYS = ("flight_plan.max_altitude_m", "flight_plan.max_airspeed_m_s")

_warm: set[str] = set()
"""Solvers warmed up in this process (kernel compiled, CVXPY loaded), so no timing pays it."""


class CaseError(ValueError):
    """A spec that cannot be run; the message names the key and the rule."""


def check_spec(spec: Mapping[str, Any]) -> None:
    """Reject unknown keys and values outside their choices (before anything is run)."""
    unknown = sorted(set(spec) - set(SPEC_KEYS))
    if unknown:
        raise CaseError(f"{unknown[0]}: unknown case key (allowed: {', '.join(SPEC_KEYS)})")
    if spec.get("strategy", "admm") not in STRATEGIES:
        raise CaseError(f"strategy={spec.get('strategy')!r}: must be one of {list(STRATEGIES)}")
    if spec.get("mode", "open_loop") not in MODES:
        raise CaseError(f"mode={spec.get('mode')!r}: must be one of {list(MODES)}")
    if spec.get("mode") == "closed_loop" and spec.get("strategy") == "nlp":
        raise CaseError("strategy='nlp': open_loop only (the MPC plans with convex solvers)")
    if not isinstance(spec.get("set", {}), Mapping):
        raise CaseError(f"set={spec.get('set')!r}: must be a mapping of dotted keys to values")


def apply_overrides(scenario: Scenario, overrides: Mapping[str, Any]) -> Scenario:
    """The scenario with dotted keys replaced; values are checked like a YAML file's."""
    data = dataclasses.asdict(scenario)
    for key, value in overrides.items():
        if key in DERIVED_KEYS:
            continue
        node = data
        parts = key.split(".")
        for part in parts[:-1]:
            if not isinstance(node.get(part), dict):
                raise ConfigError(f"{key}: unknown key ({part} holds no nested keys)")
            node = node[part]
        if parts[-1] not in node:
            raise ConfigError(f"{key}: unknown key (allowed at this level: "
                              f"{', '.join(sorted(node))})")
        node[parts[-1]] = value
    out = from_mapping(Scenario, data)
    return _scale_flight_plan(out, overrides)


def _scale_flight_plan(scenario: Scenario, overrides: Mapping[str, Any]) -> Scenario:
    plan = scenario.flight_plan
    opts = scenario.options
    if "flight_plan.max_altitude_m" in overrides:
        top = _positive("flight_plan.max_altitude_m", overrides["flight_plan.max_altitude_m"])
        old = max(h for _, h in plan.altitude_waypoints)
        factor = top / old
        plan = dataclasses.replace(plan, altitude_waypoints=tuple(
            (t, h * factor) for t, h in plan.altitude_waypoints))
        opts = dataclasses.replace(opts, reference_altitude_m=opts.reference_altitude_m * factor)
    if "flight_plan.max_airspeed_m_s" in overrides:
        top = _positive("flight_plan.max_airspeed_m_s", overrides["flight_plan.max_airspeed_m_s"])
        old = max(v for _, v in plan.speed_waypoints)
        plan = dataclasses.replace(plan, speed_waypoints=tuple(
            (t, v * top / old) for t, v in plan.speed_waypoints))
    return scenario.replace(flight_plan=plan, options=opts)


def _positive(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
            math.isfinite(value) and value > 0):
        raise ConfigError(f"{key}={value!r}: must be a finite number > 0")
    return float(value)


_SCENARIOS: dict[str, Scenario] = {}
"""The scenarios of specs on a named parameter set, by what defines them (a campaign's cases
share a few: parsing the YAML again cost each case ~10 ms)."""


def scenario_of(spec: Mapping[str, Any]) -> Scenario:
    """The scenario a spec describes."""
    check_spec(spec)
    if str(spec.get("params", "paper")) not in PARAMETER_SETS:
        return _scenario_of(spec)  # a YAML file: read every time (it may change)
    key = json.dumps([os.environ.get("HYBRID_EM_CONFIG_DIR")] + [
        spec.get(k) for k in ("params", "architecture", "delta", "set",
                              "battery_moves_aircraft")], sort_keys=True, default=repr)
    scenario = _SCENARIOS.get(key)
    if scenario is None:
        if len(_SCENARIOS) >= 256:  # a grid of many scenarios: keep the memory bounded
            _SCENARIOS.clear()
        scenario = _SCENARIOS[key] = _scenario_of(spec)
    return scenario


_MISSIONS: dict[int, Any] = {}
"""The Mission of each scenario scenario_of gave (by the scenario's identity; each entry holds
its scenario): a campaign's flights of one scenario share its profile, programs and tables."""


def mission_of(scenario: Scenario) -> Any:
    """The scenario's Mission, built once per process for a scenario scenario_of keeps (its
    caches are functions of the scenario alone, whichever flight fills them)."""
    from ..mission import Mission

    entry = _MISSIONS.get(id(scenario))
    if entry is None or entry[0] is not scenario:
        if len(_MISSIONS) >= 16:
            _MISSIONS.clear()
        entry = _MISSIONS[id(scenario)] = (scenario, Mission(scenario))
    return entry[1]


def _scenario_of(spec: Mapping[str, Any]) -> Scenario:
    top: dict[str, Any] = {"architecture": spec.get("architecture", "parallel")}
    if spec.get("delta") is not None:
        top["sample_interval_s"] = spec["delta"]
    base = load_scenario(spec.get("params", "paper"), **top)
    overrides = dict(spec.get("set", {}))
    scenario = apply_overrides(base, overrides)
    if spec.get("battery_moves_aircraft"):
        n = scenario.aircraft.n_systems
        extra = n * (scenario.battery.mass_kg - base.battery.mass_kg)
        scenario = scenario.replace(aircraft=dataclasses.replace(
            scenario.aircraft, initial_mass_kg=scenario.aircraft.initial_mass_kg + extra))
    return scenario


# ------------------------------------------------------------------------------- running


def _warm_up(solver: str) -> None:
    """Compile or load what a solver needs once per process, before its clock starts."""
    if solver in _warm:
        return
    from ..mission import Mission
    if solver == "admm":
        from ..solvers.admm import compile_kernel
        compile_kernel()
    elif solver == "oracle":
        from ..solvers.oracle import solve_oracle
        solve_oracle(Mission(Scenario(sample_interval_s=600.0)).program)
    elif solver == "nlp":
        from ..solvers.nlp import load_nlp
        load_nlp()
    _warm.add(solver)


def _admm_settings(spec: Mapping[str, Any]) -> Any:
    from ..solvers.admm import AdmmSettings
    fields = dict(spec.get("admm") or {})
    if "penalty_weights" in fields and fields["penalty_weights"] is not None:
        fields["penalty_weights"] = tuple(fields["penalty_weights"])
    try:
        return AdmmSettings(**fields)
    except TypeError as exc:
        raise CaseError(f"admm: {exc}") from None


def _solve_open_loop(spec: Mapping[str, Any], scenario: Scenario) -> Any:
    from ..mission import Mission
    from ..mpc import constant_mass_program
    from ..solvers.baselines import cdcs_plan, conventional_plan
    from ..solvers.plan import make_result

    strategy = spec.get("strategy", "admm")
    mission = Mission(scenario)
    program = mission.program
    if strategy in ("admm", "constant_mass"):
        from ..solvers.admm import solve_admm
        _warm_up("admm")
        planned = constant_mass_program(program) if strategy == "constant_mass" else program
        res = solve_admm(planned, _admm_settings(spec))
        if strategy == "constant_mass" and res.success:
            # The constant-mass plan flown on the true (variable-mass) model.
            res = make_result(program, "constant_mass", res.status, res.message,
                              res.battery_power_mw, iterations=res.iterations,
                              solve_time_s=res.solve_time_s)
        return res
    if strategy == "oracle":
        from ..solvers.oracle import solve_oracle
        _warm_up("oracle")
        return solve_oracle(program, **dict(spec.get("oracle") or {}))
    if strategy == "nlp":
        from ..solvers.nlp import solve_nlp
        _warm_up("nlp")
        return solve_nlp(mission)
    return (cdcs_plan if strategy == "cdcs" else conventional_plan)(program)


def _numbers(x: Any) -> list[float | None]:
    return [v if math.isfinite(v) else None for v in np.asarray(x, dtype=float).tolist()]


def _finite(x: Any) -> float | None:
    v = float(x)
    return v if math.isfinite(v) else None


def run_case(spec: Mapping[str, Any]) -> dict[str, Any]:
    """Run one case; the record's ``series`` has one entry per decision step.

    ``energy_mj`` is the energy at the start of each step (E_0 ... E_{N-1}) and
    ``final_energy_mj`` the energy at the end of the flight.
    """
    scenario = scenario_of(spec)
    mode = spec.get("mode", "open_loop")
    cap = scenario.battery.capacity_mj
    out: dict[str, Any] = {"label": dict(spec.get("label") or {}),
                           "initial_mass_kg": scenario.aircraft.initial_mass_kg,
                           "battery_mass_kg": scenario.battery.mass_kg, "capacity_mj": cap,
                           "energy_bounds_mj": list(scenario.battery.energy_bounds_mj)}
    if mode == "closed_loop":
        from ..mpc import MpcSettings
        from .closed_loop import fly
        strategy = spec.get("strategy", "admm")
        if strategy in ("admm", "constant_mass"):
            _warm_up("admm")
        from ..plant import PlantSettings, make_plant
        try:
            settings = MpcSettings(admm=_admm_settings(spec), **dict(spec.get("mpc") or {}))
            plant_settings = PlantSettings(**dict(spec.get("plant") or {}))
        except TypeError as exc:
            raise CaseError(f"mpc/plant: {exc}") from None
        cpu = time.process_time()
        flown = fly(scenario, strategy, settings, make_plant(mission_of(scenario),
                                                             plant_settings))
        cpu = time.process_time() - cpu
        rows = flown.records()
        series = {k: _numbers([r[k] for r in rows]) for k in (
            "time_s", "mass_kg", "energy_mj", "drive_power_mw", "battery_power_mw",
            "battery_output_power_mw", "gas_turbine_power_mw", "motor_power_mw",
            "generator_power_mw", "fuel_rate_kg_s")}
        final_e = flown.final_state.energy_mj
        statuses = sorted({r["status"] for r in rows})
        out.update(outcome="ok" if not flown.summary()["fallbacks"] else "fallback",
                   solver_status=",".join(statuses), fuel_kg=flown.fuel_kg,
                   iterations=int(sum(r["iterations"] for r in rows)),
                   solve_time_s=float(sum(r["solve_time_s"] for r in rows)),
                   backend_time_s=None, duality_gap_kg=None, message="closed loop",
                   final_energy_mj=final_e, fallbacks=flown.summary()["fallbacks"],
                   min_energy_margin_mj=flown.min_energy_margin_mj,
                   min_energy_above_low_mj=flown.lowest_energy_mj
                   - scenario.battery.energy_bounds_mj[0],
                   idle_steps=sum(r["source"] == "idle" for r in rows), cpu_time_s=cpu)
        estimates = flown.estimates
        if estimates:
            last = estimates[-1]
            out["estimate"] = {k: last[k] for k in (
                "mass_kg", "energy_mj", "mass_std_kg", "energy_std_mj", "drag_factor",
                "drag_factor_std", "fuel_factor", "fuel_factor_std", "true_mass_kg",
                "true_energy_mj")}
    else:
        res = _solve_open_loop(spec, scenario)
        mission_times = np.arange(res.horizon) * scenario.sample_interval_s
        e0 = scenario.battery.initial_energy_mj
        energy_start = np.concatenate(([e0], res.energy_mj[:-1])) if res.horizon else \
            np.zeros(0)
        series = {
            "time_s": _numbers(mission_times), "mass_kg": _numbers(res.mass_kg),
            "energy_mj": _numbers(energy_start), "drive_power_mw": _numbers(res.drive_power_mw),
            "battery_power_mw": _numbers(res.battery_power_mw),
            "battery_output_power_mw": _numbers(res.battery_output_power_mw),
            "gas_turbine_power_mw": _numbers(res.gas_turbine_power_mw),
            "motor_power_mw": _numbers(res.motor_power_mw),
            "generator_power_mw": _numbers(res.generator_power_mw),
            "fuel_rate_kg_s": _numbers(res.fuel_rate_kg_s)}
        final_e = float(res.energy_mj[-1]) if res.horizon else float("nan")
        out.update(outcome="ok" if res.success else res.status.label,
                   solver_status=res.status.label, fuel_kg=_finite(res.fuel_kg),
                   iterations=int(res.iterations), solve_time_s=float(res.solve_time_s),
                   backend_time_s=_finite(res.backend_time_s),
                   duality_gap_kg=_finite(res.duality_gap_kg), message=res.message,
                   final_energy_mj=_finite(final_e), fallbacks=0)
    out["final_soc"] = _finite(final_e / cap) if math.isfinite(final_e) else None
    out["horizon"] = len(series["time_s"])
    out["series"] = series
    return out
