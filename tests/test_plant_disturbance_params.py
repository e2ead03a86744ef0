"""plant_sim's disturbance and report-noise parameters: declared with units and ranges, turned
into the core's PlantSettings (SI to MW), refused out of range or without the point-mass
physics; a noisy plant publishes its true state beside the measured one."""

from __future__ import annotations

import pytest
from ros_helpers import import_or_skip, spin_until

rclpy = import_or_skip("rclpy")
import_or_skip("hybrid_em_msgs.msg")
import_or_skip("plant_sim.node")

from plant_sim.node import PlantSimNode  # noqa: E402
from rclpy.exceptions import InvalidParameterValueException  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from hybrid_em import names  # noqa: E402
from hybrid_em.mission import Mission  # noqa: E402
from hybrid_em.params import ConfigError, load_scenario  # noqa: E402
from hybrid_em.plant import PlantSettings, make_plant  # noqa: E402
from hybrid_em_msgs.msg import AircraftState  # noqa: E402
from hybrid_em_ros import interfaces  # noqa: E402

DISTURBED = {"physics": "point_mass", "integration_step": 5.0, "sample_interval": 600.0,
             "drag_error": 0.04, "fuel_map_error": -0.02, "mass_noise_std": 5.0,
             "energy_noise_std": 2e6, "fuel_rate_noise_std": 0.002,
             "drive_power_noise_std": 2e4, "battery_power_noise_std": 1e4,
             "power_disturbance_std": 0.03, "power_disturbance_time": 90.0, "seed": 3000009,
             "start_delay": 0.0}
SETTINGS = PlantSettings(physics="point_mass", integration_step_s=5.0, drag_error=0.04,
                         fuel_map_error=-0.02, mass_noise_std_kg=5.0, energy_noise_std_mj=2.0,
                         fuel_rate_noise_std_kg_s=0.002, drive_power_noise_std_mw=0.02,
                         battery_power_noise_std_mw=0.01, power_disturbance_std=0.03,
                         power_disturbance_time_s=90.0, seed=3000009)


def _node(context, **values):  # noqa: ANN001, ANN202
    return PlantSimNode(context=context, parameter_overrides=[
        Parameter(k, value=v) for k, v in values.items()])


def test_parameters_become_the_cores_settings(ros_context) -> None:  # noqa: ANN001
    node = _node(ros_context, **DISTURBED)
    try:
        assert node.config.plant == SETTINGS
        for name, unit in (("fuel_rate_noise_std", "(kg/s)"), ("drive_power_noise_std", "(W)"),
                           ("battery_power_noise_std", "(W)"), ("power_disturbance_std", "(1)"),
                           ("power_disturbance_time", "(s)")):
            d = node.describe_parameter(name)
            assert d.description.endswith(unit) and d.read_only, name
            assert d.floating_point_range and d.floating_point_range[0].from_value >= 0.0, name
    finally:
        node.destroy_node()


@pytest.mark.parametrize("name, value, error", [
    ("power_disturbance_std", 0.9, InvalidParameterValueException),
    ("power_disturbance_std", -0.01, InvalidParameterValueException),
    ("power_disturbance_time", 0.0, InvalidParameterValueException),
    ("fuel_rate_noise_std", -1.0, InvalidParameterValueException),
    ("drive_power_noise_std", float("nan"), InvalidParameterValueException),
    ("battery_power_noise_std", float("inf"), InvalidParameterValueException),
])
def test_out_of_range_values_are_refused(ros_context, name: str, value: float,  # noqa: ANN001
                                         error: type) -> None:
    with pytest.raises(error, match=name):
        _node(ros_context, **{**DISTURBED, name: value})


def test_power_disturbance_needs_the_point_mass(ros_context) -> None:  # noqa: ANN001
    with pytest.raises(ConfigError, match="power_disturbance_std"):
        _node(ros_context, power_disturbance_std=0.03)


def test_a_noisy_plant_publishes_its_true_state(ros_context, ros_executor) -> None:  # noqa: ANN001
    probe = rclpy.create_node("probe", context=ros_context)
    measured: list[AircraftState] = []
    true: list[AircraftState] = []
    qos = interfaces.qos("history")
    probe.create_subscription(AircraftState, interfaces.STATE_TOPIC, measured.append, qos)
    probe.create_subscription(AircraftState, names.TRUE_STATE_TOPIC, true.append, qos)
    node = _node(ros_context, **DISTURBED)
    ros_executor.add_node(probe)
    ros_executor.add_node(node)
    assert spin_until(ros_executor, lambda: measured and true, 10.0)
    core = make_plant(Mission(load_scenario("paper", sample_interval_s=600.0)), SETTINGS)
    core.reset()
    t, m = true[0], measured[0]
    assert t.step == m.step == 0 and t.flight_id == m.flight_id
    assert t.mass == core.true_state.mass_kg and m.mass == pytest.approx(core.state.mass_kg)
    assert t.battery_energy == pytest.approx(core.true_state.energy_mj * 1e6)
    assert m.battery_energy != t.battery_energy  # the measured one carries the noise
    quiet = _node(ros_context, physics="point_mass")
    try:
        assert quiet.count_publishers(names.TRUE_STATE_TOPIC) == 1  # only the noisy one's
    finally:
        quiet.destroy_node()
