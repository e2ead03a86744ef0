"""energy_manager with the state estimator (solver_config's ``estimator`` section): each state's
report of the step before goes to the core's session, the estimates and their sigma go out on
SolverDiagnostics and /diagnostics (the offline MPC's, fed the same states), and a state whose
report is NaN is refused naming the field, the last valid plan held."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml
from ros_helpers import import_or_skip, spin_until

rclpy = import_or_skip("rclpy")
import_or_skip("hybrid_em_msgs.msg")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from hybrid_em_node.energy_manager import EnergyManagerNode  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from hybrid_em.mission import Mission  # noqa: E402
from hybrid_em.mpc import ShrinkingHorizonMPC, load_mpc_settings  # noqa: E402
from hybrid_em.params import config_dir, load_scenario  # noqa: E402
from hybrid_em.plant import PlantSettings, make_plant  # noqa: E402
from hybrid_em.session import MpcSession  # noqa: E402
from hybrid_em.setpoint import Setpoint  # noqa: E402
from hybrid_em_msgs.msg import AircraftState, PowerSplitSetpoint, SolverDiagnostics  # noqa: E402
from hybrid_em_ros import conversions, interfaces  # noqa: E402

DELTA = 600.0
STEPS = 3
PLANT = PlantSettings(physics="point_mass", integration_step_s=5.0, drag_error=0.05,
                      fuel_map_error=-0.04, mass_noise_std_kg=5.0, energy_noise_std_mj=2.0,
                      fuel_rate_noise_std_kg_s=0.002, drive_power_noise_std_mw=0.02,
                      battery_power_noise_std_mw=0.01, power_disturbance_std=0.03, seed=7)


@pytest.fixture(scope="module")
def solver_config(tmp_path_factory: pytest.TempPathFactory) -> Path:
    data = yaml.safe_load((config_dir() / "solver.yaml").read_text(encoding="utf-8"))
    data["estimator"] = {"enabled": True, "mass_noise_std_kg": 5.0, "energy_noise_std_mj": 2.0,
                         "fuel_rate_noise_std_kg_s": 0.002, "drive_power_noise_std_mw": 0.02,
                         "battery_power_noise_std_mw": 0.01, "disturbance": 0.03}
    path = tmp_path_factory.mktemp("estimator") / "solver.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


class FakePlant:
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


def _setup(context, executor, solver_config: Path):  # noqa: ANN001, ANN202
    node = EnergyManagerNode(context=context, parameter_overrides=[
        Parameter("sample_interval", value=DELTA), Parameter("autostart", value=True),
        Parameter("solver_config", value=str(solver_config))])
    plant = FakePlant(context)
    executor.add_node(node)
    executor.add_node(plant.node)
    assert spin_until(executor, plant.connected, timeout_s=10.0)
    return node, plant


def test_estimates_published_are_the_core_sessions(ros_context, ros_executor,  # noqa: ANN001
                                                   solver_config: Path) -> None:
    _, fake = _setup(ros_context, ros_executor, solver_config)
    mission = Mission(load_scenario("paper", sample_interval_s=DELTA))
    reference = MpcSession(ShrinkingHorizonMPC(mission, load_mpc_settings(solver_config)))
    plant = make_plant(mission, PLANT)
    state = plant.reset()
    for k in range(STEPS):
        msg = conversions.state_to_msg(state, AircraftState(), "parallel", 4)
        fake.pub.publish(msg)
        assert spin_until(ros_executor, lambda k=k: len(fake.diagnostics) > k
                          and len(fake.setpoints) > k and len(fake.arrays) > k, 30.0)
        expected = conversions.answer_state(reference, msg)
        est = expected.decision.estimate
        d = fake.diagnostics[k]
        assert d.step == k and d.source == SolverDiagnostics.SOURCE_SOLVER
        fields = [getattr(d, f) for f, _, _ in conversions.ESTIMATE_FIELDS]
        assert all(math.isfinite(v) for v in fields)
        assert d.estimated_battery_energy == pytest.approx(est.energy_mj * 1e6, rel=1e-12)
        assert d.estimated_mass == pytest.approx(est.mass_kg, rel=1e-12)
        assert d.drag_factor == pytest.approx(est.drag_factor, rel=1e-12)
        assert d.fuel_map_factor == pytest.approx(est.fuel_factor, rel=1e-12)
        assert 0 < d.estimated_battery_energy_std <= 2e6 and 0 < d.estimated_mass_std <= 5.0
        if k > 0:  # the report of the step before has been fused: the factors moved
            assert d.drag_factor_std < 0.1 and d.fuel_map_factor_std < 0.1
        values = {kv.key: kv.value for kv in fake.arrays[k].status[0].values}
        assert float(values["estimated_battery_energy_std_j"]) == pytest.approx(
            d.estimated_battery_energy_std, rel=1e-5)
        assert float(values["drag_factor"]) == pytest.approx(d.drag_factor, rel=1e-5)
        assert fake.setpoints[k].battery_power == pytest.approx(
            expected.setpoint.battery_power_mw * 1e6, rel=1e-9, abs=1e-3)
        state = plant.advance(conversions.setpoint_from_msg(fake.setpoints[k]))


@pytest.mark.parametrize("field", ["battery_power", "fuel_rate", "drive_power",
                                   "gas_turbine_power"])
def test_nan_report_refused_naming_the_field(ros_context, ros_executor,  # noqa: ANN001
                                             solver_config: Path, field: str) -> None:
    node, fake = _setup(ros_context, ros_executor, solver_config)
    mission = Mission(load_scenario("paper", sample_interval_s=DELTA))
    plant = make_plant(mission, PLANT)
    fake.pub.publish(conversions.state_to_msg(plant.reset(), AircraftState(), "parallel", 4))
    assert spin_until(ros_executor, lambda: fake.setpoints and fake.diagnostics, 30.0)
    first = fake.setpoints[0]
    state1 = plant.advance(conversions.setpoint_from_msg(first))
    bad = conversions.state_to_msg(state1, AircraftState(), "parallel", 4)
    setattr(bad, field, math.nan)
    fake.pub.publish(bad)
    assert spin_until(ros_executor, lambda: len(fake.diagnostics) >= 2
                      and len(fake.setpoints) >= 2, 10.0)
    d, held = fake.diagnostics[1], fake.setpoints[1]
    assert d.step == 1 and d.status == SolverDiagnostics.STATUS_ERROR
    assert d.source == SolverDiagnostics.SOURCE_HELD
    assert f"AircraftState.{field}=nan" in d.message
    assert all(math.isnan(getattr(d, f)) for f, _, _ in conversions.ESTIMATE_FIELDS)
    # The last valid plan's element for step 1, finite.
    expected = Setpoint.from_result(node.session.mpc.plan_for(1), 1)
    assert held.step == 1 and math.isfinite(held.battery_power)
    assert held.battery_power == pytest.approx(expected.battery_power_mw * 1e6)
    assert list(first.battery_power_plan)[1] == pytest.approx(held.battery_power)
    # The same step's state, valid, is solved afterwards with a finite estimate.
    fake.pub.publish(conversions.state_to_msg(state1, AircraftState(), "parallel", 4))
    assert spin_until(ros_executor, lambda: len(fake.diagnostics) >= 3, 30.0)
    assert fake.diagnostics[2].source == SolverDiagnostics.SOURCE_SOLVER
    assert math.isfinite(fake.diagnostics[2].estimated_battery_energy)
