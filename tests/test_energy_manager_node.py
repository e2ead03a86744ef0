"""energy_manager node: answers a state with a setpoint and diagnostics (the core MPC's numbers,
/diagnostics once per step), rejects a NaN state while holding the last plan, takes its planner
settings from config/solver.yaml with ROS parameters on top, refuses bad parameters with a
reason, and follows the lifecycle (also over its services, mid-flight with the plant)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
import yaml
from ros_helpers import (
    import_or_skip,
    lifecycle_state,
    lifecycle_transition,
    spin_until,
)

rclpy = import_or_skip("rclpy")
import_or_skip("hybrid_em_msgs.msg")

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from hybrid_em_node.energy_manager import EnergyManagerNode, start  # noqa: E402
from rclpy.exceptions import (  # noqa: E402
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterUninitializedException,
)
from rclpy.lifecycle import TransitionCallbackReturn  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from hybrid_em.mission import Mission  # noqa: E402
from hybrid_em.mpc import MpcSettings, ShrinkingHorizonMPC, load_mpc_settings  # noqa: E402
from hybrid_em.params import ConfigError, config_dir, load_scenario  # noqa: E402
from hybrid_em.plant import PredictionModelPlant  # noqa: E402
from hybrid_em_msgs.msg import AircraftState, PowerSplitSetpoint, SolverDiagnostics  # noqa: E402
from hybrid_em_ros import conversions, interfaces  # noqa: E402

CONFIG = Path(__file__).resolve().parent.parent / "config" / "energy_manager.yaml"
DELTA = 300.0  # a short mission keeps each solve fast


class FakePlant:
    """Publishes AircraftState messages and collects the energy manager's answers."""

    def __init__(self, context) -> None:  # noqa: ANN001
        self.node = rclpy.create_node("fake_plant", context=context)
        stream = interfaces.qos("stream")
        self.pub = self.node.create_publisher(AircraftState, interfaces.STATE_TOPIC, stream)
        self.setpoints: list[PowerSplitSetpoint] = []
        self.diagnostics: list[SolverDiagnostics] = []
        self.arrays: list[DiagnosticArray] = []
        self.node.create_subscription(PowerSplitSetpoint, interfaces.SETPOINT_TOPIC,
                                      self.setpoints.append, stream)
        self.node.create_subscription(SolverDiagnostics, interfaces.DIAGNOSTICS_TOPIC,
                                      self.diagnostics.append, stream)
        self.node.create_subscription(DiagnosticArray, interfaces.ROS_DIAGNOSTICS_TOPIC,
                                      self.arrays.append, stream)

    def connected(self) -> bool:
        return (self.pub.get_subscription_count() > 0
                and all(s.get_publisher_count() > 0 for s in self.node.subscriptions))

    def send(self, state, architecture: str = "parallel") -> None:  # noqa: ANN001
        self.pub.publish(conversions.state_to_msg(state, AircraftState(), architecture, 4))


def _setup(context, executor, **overrides):  # noqa: ANN001, ANN202
    params = [Parameter("sample_interval", value=DELTA), Parameter("autostart", value=True)]
    params += [Parameter(k, value=v) for k, v in overrides.items()]
    node = EnergyManagerNode(context=context, parameter_overrides=params)
    plant = FakePlant(context)
    executor.add_node(node)
    executor.add_node(plant.node)
    assert spin_until(executor, plant.connected, timeout_s=10.0)
    return node, plant


def test_state_answered_with_setpoint_and_diagnostics(ros_context, ros_executor) -> None:
    node, plant = _setup(ros_context, ros_executor)
    scenario = load_scenario("paper", sample_interval_s=DELTA)
    mission = Mission(scenario)
    state0 = PredictionModelPlant(mission).reset()
    plant.send(state0)
    assert spin_until(ros_executor, lambda: plant.setpoints and plant.diagnostics, 20.0)
    sp, diag = plant.setpoints[0], plant.diagnostics[0]

    reference = ShrinkingHorizonMPC(mission, MpcSettings()).step(0, state0.mass_kg,
                                                                 state0.energy_mj)
    assert sp.step == 0 and diag.step == 0
    assert sp.architecture == AircraftState.ARCH_PARALLEL
    assert sp.battery_power == pytest.approx(reference.setpoint.battery_power_mw * 1e6,
                                             rel=1e-9, abs=1e-3)
    assert sp.fuel_rate == pytest.approx(reference.setpoint.fuel_rate_kg_s, rel=1e-9)
    assert len(sp.battery_power_plan) == mission.n_steps == 12
    assert sp.sample_interval == DELTA
    assert diag.solver == "admm" and not diag.fallback and diag.fallback_reason == ""
    assert diag.status in (SolverDiagnostics.STATUS_OPTIMAL, SolverDiagnostics.STATUS_TRIVIAL)
    assert diag.source == SolverDiagnostics.SOURCE_SOLVER
    assert diag.horizon_length == 12 and diag.predicted_fuel > 0 and diag.solve_time > 0
    # The certificate: a bound below the plan's fuel, the gap within the solver's eps_gap.
    assert 0 < diag.lower_bound <= diag.predicted_fuel
    assert diag.duality_gap == pytest.approx(diag.predicted_fuel - diag.lower_bound)
    assert diag.duality_gap <= 1e-5 * diag.lower_bound

    # The same step on /diagnostics: one status, OK, with the figures as key-values.
    assert spin_until(ros_executor, lambda: plant.arrays, 5.0)
    (status,) = plant.arrays[0].status
    assert status.name == "energy_manager: solver" and status.level == DiagnosticStatus.OK
    values = {kv.key: kv.value for kv in status.values}
    assert values["step"] == "0" and values["source"] == "solver"
    assert float(values["predicted_fuel_kg"]) == pytest.approx(diag.predicted_fuel, rel=1e-5)
    assert int(values["iterations"]) == diag.iterations
    assert float(values["min_margin_to_energy_low_j"]) >= -1.0  # J, within the tolerance
    # The solvers were loaded at configure: reported apart from the step's solve time.
    assert set(node.solver_load_s) == {"admm", "fallback"}
    assert float(values["solver_load_s"]) == pytest.approx(sum(node.solver_load_s.values()),
                                                           rel=1e-5)

    # A re-sent copy of the same step gets the same answer again, without a new solve.
    plant.send(state0)
    assert spin_until(ros_executor, lambda: len(plant.setpoints) >= 2, 5.0)
    assert plant.setpoints[1].battery_power == sp.battery_power
    assert node.solves == 1 and len(plant.diagnostics) == 1
    assert not spin_until(ros_executor, lambda: len(plant.arrays) > 1, 0.3)
    # The final state asks for nothing.
    final = dataclasses.replace(state0, step=12, final=True)
    plant.send(final)
    assert not spin_until(ros_executor, lambda: len(plant.setpoints) > 2, 0.3)


def test_failed_admm_answered_by_the_fallback_loaded_at_configure(ros_context, ros_executor,
                                                                  tmp_path) -> None:
    """ADMM stopped at its iteration limit, its plan not accepted: the fallback (the oracle's
    program on Clarabel) plans the step, loaded at configure beside the kernel, and the load
    is reported apart from the step's solve time."""
    own = tmp_path / "solver.yaml"
    own.write_text("accept_max_iterations: false\nadmm:\n  max_iterations: 10\n"
                   "  check_interval: 10\n  dual_passes: 0\n")
    node, plant = _setup(ros_context, ros_executor, solver_config=str(own))
    assert set(node.solver_load_s) == {"admm", "fallback"}
    assert all(s > 0 for s in node.solver_load_s.values())
    mission = Mission(load_scenario("paper", sample_interval_s=DELTA))
    state0 = PredictionModelPlant(mission).reset()
    plant.send(state0)
    assert spin_until(ros_executor, lambda: plant.setpoints and plant.diagnostics
                      and plant.arrays, 20.0)
    sp, diag = plant.setpoints[0], plant.diagnostics[0]
    assert diag.solver == "admm" and diag.status == SolverDiagnostics.STATUS_MAX_ITERATIONS
    assert diag.source == SolverDiagnostics.SOURCE_FALLBACK and diag.fallback
    assert "fell back to oracle-direct" in diag.fallback_reason
    reference = ShrinkingHorizonMPC(mission, load_mpc_settings(own)).step(
        0, state0.mass_kg, state0.energy_mj)
    assert reference.result.solver == "oracle-direct"
    assert sp.battery_power == pytest.approx(reference.setpoint.battery_power_mw * 1e6,
                                             rel=1e-6, abs=1e-3)
    (status,) = plant.arrays[0].status
    values = {kv.key: kv.value for kv in status.values}
    assert float(values["solver_load_s"]) == pytest.approx(sum(node.solver_load_s.values()),
                                                           rel=1e-5)


def test_nan_state_rejected_and_last_plan_held(ros_context, ros_executor) -> None:
    node, plant = _setup(ros_context, ros_executor)
    mission = Mission(load_scenario("paper", sample_interval_s=DELTA))
    sim = PredictionModelPlant(mission)
    state0 = sim.reset()
    plant.send(state0)
    assert spin_until(ros_executor, lambda: plant.setpoints, 20.0)
    plan0 = plant.setpoints[0]
    state1 = sim.advance(conversions.setpoint_from_msg(plan0))

    bad = conversions.state_to_msg(state1, AircraftState(), "parallel", 4)
    bad.mass = math.nan
    plant.pub.publish(bad)
    assert spin_until(ros_executor, lambda: len(plant.diagnostics) >= 2
                      and len(plant.setpoints) >= 2, 10.0)
    diag, held = plant.diagnostics[1], plant.setpoints[1]
    assert diag.step == 1 and diag.status == SolverDiagnostics.STATUS_ERROR
    assert "AircraftState.mass=nan" in diag.message and "finite" in diag.message
    assert diag.fallback and "holding the last valid plan" in diag.fallback_reason
    assert diag.source == SolverDiagnostics.SOURCE_HELD
    assert spin_until(ros_executor, lambda: len(plant.arrays) >= 2, 5.0)
    assert plant.arrays[1].status[0].level == DiagnosticStatus.WARN
    # The held setpoint is the previous plan's element for step 1.
    assert held.step == 1
    assert held.battery_power == pytest.approx(plan0.battery_power_plan[1])
    assert held.fuel_rate == pytest.approx(plan0.fuel_rate_plan[1])
    assert list(held.battery_power_plan) == pytest.approx(list(plan0.battery_power_plan[1:]))
    assert node.solves == 1 and node.rejections == 1

    # A valid state for the next step is planned again.
    plant.send(sim.advance(conversions.setpoint_from_msg(held)))
    assert spin_until(ros_executor, lambda: len(plant.diagnostics) >= 3, 20.0)
    assert plant.diagnostics[2].step == 2 and plant.diagnostics[2].status != \
        SolverDiagnostics.STATUS_ERROR
    assert plant.setpoints[-1].step == 2


def test_nan_state_without_plan_gets_diagnostics_only(ros_context, ros_executor) -> None:
    node, plant = _setup(ros_context, ros_executor)
    state0 = PredictionModelPlant(Mission(load_scenario("paper", sample_interval_s=DELTA))).reset()
    bad = conversions.state_to_msg(state0, AircraftState(), "parallel", 4)
    bad.battery_energy = math.inf
    plant.pub.publish(bad)
    assert spin_until(ros_executor, lambda: plant.diagnostics, 10.0)
    diag = plant.diagnostics[0]
    assert "battery_energy" in diag.message and "no valid plan" in diag.fallback_reason
    assert diag.source == SolverDiagnostics.SOURCE_NONE
    # Wrong architecture is refused too.
    plant.send(state0, "series")
    assert not spin_until(ros_executor, lambda: plant.setpoints, 0.3)
    assert node.solves == 0


def test_params_file_applied(ros_context, tmp_path) -> None:
    values = yaml.safe_load(CONFIG.read_text())["energy_manager"]["ros__parameters"]
    node = EnergyManagerNode(context=ros_context,
                             cli_args=["--ros-args", "--params-file", str(CONFIG)])
    try:
        for name, value in values.items():
            assert node.get_parameter(name).value == value, name
        assert node.session is None  # a managed node: unconfigured until told
        start(node)
        # The planner settings are solver.yaml's: no parameter overrides them.
        assert node.config.overrides == {}
        assert node.session.mpc.settings == load_mpc_settings(config_dir() / "solver.yaml")
    finally:
        node.destroy_node()

    changed = {**values, "architecture": "series", "solver": "constant_mass",
               "eps_rel": 1e-5, "max_iterations": 777, "warm_start": False,
               "sample_interval": 120.0, "energy_reserve": 2.5e6}
    path = tmp_path / "em.yaml"
    path.write_text(yaml.safe_dump({"energy_manager": {"ros__parameters": changed}}))
    node = EnergyManagerNode(context=ros_context,
                             cli_args=["--ros-args", "--params-file", str(path)])
    try:
        start(node)
        settings = node.session.mpc.settings
        assert (settings.solver, settings.warm_start) == ("constant_mass", False)
        assert node.scenario.architecture == "series"
        assert node.session.mpc.n_steps == 30
        assert settings.admm.eps_rel == 1e-5 and settings.admm.max_iterations == 777
        assert settings.energy_reserve_mj == pytest.approx(2.5)  # the parameter is in J
        # Keys without a parameter keep the file's values.
        assert settings.fallback_solver == "oracle" and settings.admm.penalty_update_interval == 10
    finally:
        node.destroy_node()


def test_time_budget_too_short_flags_the_plan(ros_context, ros_executor) -> None:
    """A budget too short to converge: the best feasible plan so far (or the safe default),
    status TIME_LIMIT on both diagnostics topics, a finite setpoint published; 0: none."""
    node, plant = _setup(ros_context, ros_executor, time_budget=1e-6, architecture="series")
    assert node.session.mpc.settings.time_budget_s == 1e-6
    mission = Mission(load_scenario("paper", architecture="series", sample_interval_s=DELTA))
    plant.send(PredictionModelPlant(mission).reset(), "series")
    assert spin_until(ros_executor, lambda: plant.setpoints and plant.arrays, 20.0)
    sp, diag = plant.setpoints[0], plant.diagnostics[0]
    assert diag.status == SolverDiagnostics.STATUS_TIME_LIMIT, diag.message
    assert diag.source in (SolverDiagnostics.SOURCE_SOLVER, SolverDiagnostics.SOURCE_IDLE)
    if diag.source == SolverDiagnostics.SOURCE_SOLVER:
        assert 0 < diag.lower_bound < diag.predicted_fuel and diag.duality_gap > 0
    assert math.isfinite(sp.battery_power) and math.isfinite(sp.fuel_rate)
    (status,) = plant.arrays[0].status
    assert status.level == DiagnosticStatus.WARN
    assert {kv.key: kv.value for kv in status.values}["status"] == "time_limit"
    off = EnergyManagerNode(context=ros_context, parameter_overrides=[
        Parameter("sample_interval", value=DELTA), Parameter("autostart", value=True),
        Parameter("time_budget", value=0.0)])
    try:
        assert off.session.mpc.settings.time_budget_s is None
    finally:
        off.destroy_node()


def test_solver_config_file_is_the_default_and_parameters_override_it(ros_context,
                                                                        tmp_path) -> None:
    own = tmp_path / "solver.yaml"
    own.write_text("fallback_solver: none\nadmm:\n  max_iterations: 1234\n  eps_rel: 1.0e-5\n")
    node = EnergyManagerNode(context=ros_context, parameter_overrides=[
        Parameter("solver_config", value=str(own)), Parameter("sample_interval", value=DELTA),
        Parameter("eps_rel", value=1e-7), Parameter("autostart", value=True)])
    try:
        settings = node.session.mpc.settings
        assert settings.fallback_solver == "none" and settings.admm.max_iterations == 1234
        assert settings.admm.eps_rel == 1e-7  # set: overrides the file
        assert settings.solver == "admm"  # in neither: MpcSettings' own default
        with pytest.raises(ParameterUninitializedException):
            node.get_parameter("max_iterations")  # unset parameters stay unset
    finally:
        node.destroy_node()
    bad = tmp_path / "bad.yaml"
    bad.write_text("admm:\n  max_iterations: 0\n")
    with pytest.raises(ConfigError, match=r"admm\.max_iterations"):
        EnergyManagerNode(context=ros_context,
                          parameter_overrides=[Parameter("solver_config", value=str(bad)),
                                               Parameter("autostart", value=True)])


def test_bad_parameters_refused_with_a_reason(ros_context) -> None:
    node = EnergyManagerNode(context=ros_context,
                             parameter_overrides=[Parameter("sample_interval", value=DELTA),
                                                  Parameter("autostart", value=True)])
    try:
        # rclpy's descriptors refuse ranges (NaN and infinities too), types and read-only;
        # the node refuses unknown string choices. Each reason names the parameter, except
        # rclpy's for a wrong type, which names the types only.
        for name, value, words in [("eps_rel", 0.5, "eps_rel"),
                                   ("eps_rel", math.nan, "eps_rel"),
                                   ("energy_reserve", -math.inf, "energy_reserve"),
                                   ("max_iterations", 0, "max_iterations"),
                                   ("max_iterations", 2.5, "Wrong parameter type"),
                                   ("penalty_update_interval", -1, "penalty_update_interval"),
                                   ("solver", "simplex", "solver='simplex': must be one of"),
                                   ("fallback_solver", "cvx", "fallback_solver='cvx'"),
                                   ("architecture", "series", "read-only"),
                                   ("sample_interval", 30.0, "read-only"),
                                   ("autostart", False, "read-only")]:
            result = node.set_parameters([Parameter(name, value=value)])[0]
            assert not result.successful, name
            assert words in result.reason, result.reason
        assert node.session.mpc.settings.admm.eps_rel == 1e-6 and node.config.overrides == {}
        # In-range run-time changes are accepted and reach the MPC before its next solve.
        result = node.set_parameters([Parameter("eps_rel", value=1e-4),
                                      Parameter("solver", value="oracle")])[0]
        assert result.successful, result.reason
        assert node.config.overrides == {"admm.eps_rel": 1e-4, "solver": "oracle"}
        assert node.solver_load_s["oracle"] > 0  # loaded when switched to, not in a step
        state0 = PredictionModelPlant(Mission(load_scenario("paper",
                                                            sample_interval_s=DELTA))).reset()
        answer = node.session.handle(0, state0.mass_kg, state0.energy_mj)
        settings = node.session.mpc.settings
        assert settings.solver == "oracle" and settings.admm.eps_rel == 1e-4
        assert answer.decision.primary.solver.startswith("oracle")
    finally:
        node.destroy_node()
    for name, value, error in [("eps_rel", 2.0, InvalidParameterValueException),
                               ("eps_rel", 1, InvalidParameterTypeException),
                               ("solver", "simplex", InvalidParameterValueException)]:
        with pytest.raises(error, match=name):
            EnergyManagerNode(context=ros_context,
                              parameter_overrides=[Parameter(name, value=value)])


# ---------------------------------------------------------------------------- lifecycle


def test_lifecycle_transitions_and_a_refused_configure(ros_context) -> None:
    node = EnergyManagerNode(context=ros_context, parameter_overrides=[
        Parameter("sample_interval", value=DELTA), Parameter("autostart", value=False)])
    try:
        assert node.session is None and not node.active
        assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert node.session is not None and not node.active
        assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS and node.active
        assert node.trigger_deactivate() == TransitionCallbackReturn.SUCCESS and not node.active
        assert node.trigger_cleanup() == TransitionCallbackReturn.SUCCESS
        assert node.session is None
        assert all(s.topic_name != "/" + interfaces.STATE_TOPIC for s in node.subscriptions)
        start(node)  # configure and activate again, in-process
        assert node.active and node.session is not None
        assert node.trigger_shutdown() == TransitionCallbackReturn.SUCCESS
        assert node.session is None and not node.active
    finally:
        node.destroy_node()

    bad = EnergyManagerNode(context=ros_context, parameter_overrides=[
        Parameter("params_set", value="/nonexistent/set.yaml"),
        Parameter("autostart", value=False)])
    try:
        assert bad.trigger_configure() == TransitionCallbackReturn.FAILURE
        assert "params_set" in bad.configure_error and "file not found" in bad.configure_error
        assert bad.session is None
    finally:
        bad.destroy_node()
    with pytest.raises(ConfigError, match="params_set"):
        EnergyManagerNode(context=ros_context,
                          parameter_overrides=[Parameter("params_set", value="/nonexistent.yaml"),
                                               Parameter("autostart", value=True)])


def test_solvers_loaded_at_the_first_spin_before_configure(ros_context, ros_executor) -> None:
    """A managed node loads its solvers at its first spin (while it is discovered); configure
    then loads nothing again, and the load stays reported apart from the steps."""
    node = EnergyManagerNode(context=ros_context, parameter_overrides=[
        Parameter("sample_interval", value=DELTA), Parameter("autostart", value=False)])
    ros_executor.add_node(node)
    try:
        assert node.session is None and node.solver_load_s == {}
        assert spin_until(ros_executor, lambda: set(node.solver_load_s) == {"admm", "fallback"},
                          20.0)
        loaded = dict(node.solver_load_s)
        assert node.session is None  # loaded, not configured
        assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert node.solver_load_s == loaded
    finally:
        ros_executor.remove_node(node)
        node.destroy_node()
    # A solver_config the core refuses is left to configure, which names it.
    bad = EnergyManagerNode(context=ros_context, parameter_overrides=[
        Parameter("solver_config", value="/nonexistent/solver.yaml")])
    ros_executor.add_node(bad)
    try:
        assert not spin_until(ros_executor, lambda: bool(bad.solver_load_s), 0.3)
        assert bad.trigger_configure() == TransitionCallbackReturn.FAILURE
        assert "solver" in bad.configure_error
    finally:
        ros_executor.remove_node(bad)
        bad.destroy_node()


def test_lifecycle_services_mid_flight_with_the_plant(ros_context, ros_executor) -> None:
    """configure -> activate -> deactivate -> activate over the standard services while a
    lockstep plant flies: the inactive steps are flown by the plant's safe default."""
    plant_node = import_or_skip("plant_sim.node")
    manager = EnergyManagerNode(context=ros_context, parameter_overrides=[
        Parameter("sample_interval", value=DELTA), Parameter("autostart", value=False)])
    client = rclpy.create_node("lifecycle_client", context=ros_context)
    setpoints: list[PowerSplitSetpoint] = []
    diagnostics: list[SolverDiagnostics] = []
    arrays: list[DiagnosticArray] = []
    stream = interfaces.qos("stream")
    client.create_subscription(PowerSplitSetpoint, interfaces.SETPOINT_TOPIC, setpoints.append,
                               stream)
    client.create_subscription(SolverDiagnostics, interfaces.DIAGNOSTICS_TOPIC,
                               diagnostics.append, stream)
    client.create_subscription(DiagnosticArray, interfaces.ROS_DIAGNOSTICS_TOPIC, arrays.append,
                               stream)
    for node in (manager, client):
        ros_executor.add_node(node)
    name = "energy_manager"
    assert lifecycle_state(ros_executor, client, name) == "unconfigured"
    assert lifecycle_transition(ros_executor, client, name, "configure")
    assert lifecycle_state(ros_executor, client, name) == "inactive"
    assert lifecycle_transition(ros_executor, client, name, "activate")
    assert lifecycle_state(ros_executor, client, name) == "active"

    plant = plant_node.PlantSimNode(context=ros_context, parameter_overrides=[
        Parameter("sample_interval", value=DELTA), Parameter("lockstep", value=True),
        Parameter("start_delay", value=0.3), Parameter("republish_period", value=0.05),
        Parameter("setpoint_timeout", value=0.2),
        Parameter("timeout_policy", value="battery_idle")])
    ros_executor.add_node(plant)
    assert spin_until(ros_executor, lambda: plant.state.step >= 3, 60.0)
    assert lifecycle_transition(ros_executor, client, name, "deactivate")
    assert lifecycle_state(ros_executor, client, name) == "inactive"
    assert spin_until(ros_executor, lambda: plant.stats.timeouts >= 2, 30.0)
    assert lifecycle_transition(ros_executor, client, name, "activate")
    assert spin_until(ros_executor, lambda: plant.phase is plant_node.Phase.DONE, 60.0), \
        f"flight stuck at step {plant.state.step} ({plant.phase})"
    assert spin_until(ros_executor, lambda: len(arrays) >= manager.solves
                      and len(diagnostics) >= manager.solves, 5.0)

    summary = plant.summary()
    n = plant.stepper.n_steps
    assert summary["steps"] == n == 12 and plant.states[-1].final
    # Every step flown either with the energy manager's setpoint or, inactive, idle.
    assert summary["timeouts"] >= 2 and summary["idle"] == summary["timeouts"]
    assert summary["setpoints_applied"] + summary["timeouts"] == n
    assert summary["rejected"] == 0 and manager.rejections == 0
    assert manager.solves == len(diagnostics) == len(arrays) >= summary["setpoints_applied"]
    answered = [d.step for d in diagnostics]
    assert len(set(answered)) == len(answered)  # one answer per step
    assert {sp.step for sp in setpoints} == set(answered)
    # /diagnostics: one array per answered step, for that step.
    assert [int({kv.key: kv.value for kv in a.status[0].values}["step"]) for a in arrays] \
        == answered
    assert all(d.source == SolverDiagnostics.SOURCE_SOLVER for d in diagnostics)
