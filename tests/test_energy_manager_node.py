"""energy_manager node: answers a state with a setpoint and diagnostics (the core MPC's numbers),
rejects a NaN state while holding the last plan, applies config/energy_manager.yaml, and refuses
out-of-range parameters."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
import yaml
from ros_helpers import import_or_skip, spin_until

rclpy = import_or_skip("rclpy")
import_or_skip("hybrid_em_msgs.msg")

from hybrid_em_node.energy_manager import EnergyManagerNode  # noqa: E402
from rclpy.exceptions import InvalidParameterValueException  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from hybrid_em.mission import Mission  # noqa: E402
from hybrid_em.mpc import MpcSettings, ShrinkingHorizonMPC  # noqa: E402
from hybrid_em.params import load_scenario  # noqa: E402
from hybrid_em.plant import PredictionModelPlant  # noqa: E402
from hybrid_em_msgs.msg import AircraftState, PowerSplitSetpoint, SolverDiagnostics  # noqa: E402
from hybrid_em_node import conversions, interfaces  # noqa: E402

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
        self.node.create_subscription(PowerSplitSetpoint, interfaces.SETPOINT_TOPIC,
                                      self.setpoints.append, stream)
        self.node.create_subscription(SolverDiagnostics, interfaces.DIAGNOSTICS_TOPIC,
                                      self.diagnostics.append, stream)

    def connected(self) -> bool:
        return (self.pub.get_subscription_count() > 0
                and all(s.get_publisher_count() > 0 for s in self.node.subscriptions))

    def send(self, state, architecture: str = "parallel") -> None:  # noqa: ANN001
        self.pub.publish(conversions.state_to_msg(state, AircraftState(), architecture, 4))


def _setup(context, executor, **overrides):  # noqa: ANN001, ANN202
    params = [Parameter("sample_interval", value=DELTA)]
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
    assert diag.status in (SolverDiagnostics.STATUS_OPTIMAL, SolverDiagnostics.STATUS_TRIVIAL,
                           SolverDiagnostics.STATUS_INACCURATE)
    assert diag.horizon_length == 12 and diag.predicted_fuel > 0 and diag.solve_time > 0
    # The certificate: a bound below the plan's fuel, the gap within the solver's eps_gap.
    assert 0 < diag.lower_bound <= diag.predicted_fuel
    assert diag.duality_gap == pytest.approx(diag.predicted_fuel - diag.lower_bound)
    assert diag.duality_gap <= 1e-5 * diag.lower_bound

    # A re-sent copy of the same step gets the same answer again, without a new solve.
    plant.send(state0)
    assert spin_until(ros_executor, lambda: len(plant.setpoints) >= 2, 5.0)
    assert plant.setpoints[1].battery_power == sp.battery_power
    assert node.solves == 1 and len(plant.diagnostics) == 1
    # The final state asks for nothing.
    final = dataclasses.replace(state0, step=12, final=True)
    plant.send(final)
    assert not spin_until(ros_executor, lambda: len(plant.setpoints) > 2, 0.3)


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
    finally:
        node.destroy_node()

    changed = {**values, "architecture": "series", "solver": "constant_mass",
               "eps_rel": 1e-5, "max_iterations": 777, "warm_start": False,
               "sample_interval": 120.0}
    path = tmp_path / "em.yaml"
    path.write_text(yaml.safe_dump({"energy_manager": {"ros__parameters": changed}}))
    node = EnergyManagerNode(context=ros_context,
                             cli_args=["--ros-args", "--params-file", str(path)])
    try:
        cfg = node.config
        assert (cfg.architecture, cfg.solver, cfg.warm_start) == ("series", "constant_mass",
                                                                  False)
        assert node.scenario.architecture == "series"
        assert node.mission.n_steps == 30
        assert node.mpc.settings.admm.eps_rel == 1e-5
        assert node.mpc.settings.admm.max_iterations == 777
    finally:
        node.destroy_node()


def test_out_of_range_parameters_refused(ros_context) -> None:
    node = EnergyManagerNode(context=ros_context,
                             parameter_overrides=[Parameter("sample_interval", value=DELTA)])
    try:
        for name, value, words in [("eps_rel", 0.5, "eps_rel"),
                                   ("max_iterations", 0, "max_iterations"),
                                   ("penalty_update_interval", -1, "penalty_update_interval"),
                                   ("solver", "simplex", "must be one of"),
                                   ("fallback_solver", "cvx", "must be one of"),
                                   ("architecture", "series", "read-only"),
                                   ("sample_interval", 30.0, "read-only")]:
            result = node.set_parameters([Parameter(name, value=value)])[0]
            assert not result.successful, name
            assert words in result.reason, result.reason
        assert node.get_parameter("eps_rel").value == 1e-6
        # In-range run-time changes are accepted and reach the MPC before its next solve.
        result = node.set_parameters([Parameter("eps_rel", value=1e-4),
                                      Parameter("solver", value="oracle")])[0]
        assert result.successful, result.reason
        assert node.config.eps_rel == 1e-4 and node.config.solver == "oracle"
    finally:
        node.destroy_node()
    with pytest.raises(InvalidParameterValueException):
        EnergyManagerNode(context=ros_context,
                          parameter_overrides=[Parameter("eps_rel", value=2.0)])
    with pytest.raises(InvalidParameterValueException):
        EnergyManagerNode(context=ros_context,
                          parameter_overrides=[Parameter("solver", value="simplex")])
