"""A whole lockstep flight in one process: PlantSimNode and EnergyManagerNode in one executor.

The plant (prediction-model physics) waits for each step's setpoint, so the flight is the offline
closed loop of hybrid_em.studies.closed_loop.fly over ROS: the fuel must agree to 0.1 %, every
state must keep the battery energy within [E_low, E_up] and every applied power within its bounds.
"""

from __future__ import annotations

import itertools

import pytest
from ros_helpers import import_or_skip, spin_until

rclpy = import_or_skip("rclpy")
import_or_skip("hybrid_em_msgs.msg")
plant_node = import_or_skip("plant_sim.node")

from hybrid_em_node.energy_manager import EnergyManagerNode  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from hybrid_em.mission import Mission  # noqa: E402
from hybrid_em.params import load_scenario  # noqa: E402
from hybrid_em.studies.closed_loop import fly  # noqa: E402
from hybrid_em_msgs.msg import SolverDiagnostics  # noqa: E402
from hybrid_em_ros import interfaces  # noqa: E402

DELTA = 60.0
TOL_MW = 1e-6  # power bounds, per system


@pytest.mark.parametrize("architecture", ["parallel", "series"])
def test_lockstep_flight_matches_offline_closed_loop(ros_context, ros_executor,
                                                     architecture) -> None:
    common = [Parameter("architecture", value=architecture),
              Parameter("sample_interval", value=DELTA)]
    plant = plant_node.PlantSimNode(context=ros_context, parameter_overrides=common + [
        Parameter("lockstep", value=True), Parameter("start_delay", value=0.3),
        Parameter("republish_period", value=0.2), Parameter("setpoint_timeout", value=30.0)])
    manager = EnergyManagerNode(context=ros_context, parameter_overrides=common + [
        Parameter("autostart", value=True)])
    listener = rclpy.create_node("diagnostics_listener", context=ros_context)
    diagnostics: list[SolverDiagnostics] = []
    listener.create_subscription(SolverDiagnostics, interfaces.DIAGNOSTICS_TOPIC,
                                 diagnostics.append, interfaces.qos("stream"))
    for node in (plant, manager, listener):
        ros_executor.add_node(node)

    assert spin_until(ros_executor, lambda: plant.phase is plant_node.Phase.DONE, 120.0), \
        f"flight stuck at step {plant.state.step} ({plant.phase})"
    assert spin_until(ros_executor, lambda: len(diagnostics) >= manager.solves, 5.0)

    scenario = load_scenario("paper", architecture=architecture, sample_interval_s=DELTA)
    mission = Mission(scenario)
    offline = fly(scenario, "admm")
    summary = plant.summary()
    states = plant.states
    n = mission.n_steps
    assert summary["steps"] == n == 60 and states[-1].final and states[-1].step == n
    assert [s.step for s in states] == list(range(n + 1))
    assert summary["timeouts"] == summary["rejected"] == summary["held"] == 0
    assert summary["setpoints_applied"] == n == manager.solves
    assert manager.rejections == 0
    assert not any(d.fallback for d in diagnostics)
    assert summary["fuel_burnt_kg"] == pytest.approx(offline.fuel_kg, rel=1e-3)
    assert states[-1].energy_mj == pytest.approx(offline.final_state.energy_mj, rel=1e-3,
                                                 abs=1e-3)

    lo, up = scenario.battery.energy_bounds_mj
    pt = scenario.powertrain
    for s in states:
        assert lo - 1e-6 <= s.energy_mj <= up + 1e-6, s
    for prev, nxt in itertools.pairwise(states):
        b = mission.program_at(prev.step, prev.mass_kg, prev.energy_mj).bounds
        assert b.battery_power_low_mw[0] - TOL_MW <= nxt.battery_power_mw \
            <= b.battery_power_up_mw[0] + TOL_MW, (prev.step, nxt.battery_power_mw)
        assert pt.gas_turbine_power_bounds_mw[0] - TOL_MW <= nxt.gas_turbine_power_mw \
            <= pt.gas_turbine_power_bounds_mw[1] + TOL_MW
        assert pt.motor_power_bounds_mw[0] - TOL_MW <= nxt.motor_power_mw \
            <= pt.motor_power_bounds_mw[1] + TOL_MW
        assert nxt.demand_shortfall_mw <= TOL_MW
