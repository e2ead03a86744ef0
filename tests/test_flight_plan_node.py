"""flight_plan node: GetGuidance answers the core's profile numbers, refuses bad windows, and the
whole profile is latched for subscribers that join late, every revision of it."""

from __future__ import annotations

import numpy as np
import pytest
from ros_helpers import import_or_skip, spin_until

rclpy = import_or_skip("rclpy")
import_or_skip("hybrid_em_msgs.msg")

from hybrid_em_node.flight_plan import FlightPlanNode  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from hybrid_em.params import config_dir, load_flight_plan  # noqa: E402
from hybrid_em.profile import FlightProfile  # noqa: E402
from hybrid_em_msgs.msg import GuidanceProfile  # noqa: E402
from hybrid_em_msgs.srv import GetGuidance  # noqa: E402
from hybrid_em_ros import interfaces  # noqa: E402

FIELDS = {  # response field -> SampledProfile attribute
    "time": "time_s", "airspeed": "airspeed_m_s", "flight_path_angle": "flight_path_angle_rad",
    "altitude": "altitude_m", "airspeed_rate": "airspeed_rate_m_s2",
    "flight_path_angle_rate": "flight_path_angle_rate_rad_s", "climb_rate": "climb_rate_m_s",
}


@pytest.fixture
def reference() -> FlightProfile:
    return FlightProfile(load_flight_plan(config_dir() / "flight_plan.yaml"))


def _call(executor, client, start: float, end: float, interval: float = 0.0):  # noqa: ANN001
    assert client.wait_for_service(timeout_sec=5.0)
    req = GetGuidance.Request(start_time=start, end_time=end, sample_interval=interval)
    future = client.call_async(req)
    assert spin_until(executor, future.done, timeout_s=5.0)
    return future.result()


def test_service_matches_core_profile(ros_context, ros_executor, reference) -> None:
    node = FlightPlanNode(context=ros_context)
    client = node.create_client(GetGuidance, interfaces.GUIDANCE_SERVICE)
    ros_executor.add_node(node)

    # On the plan's own grid (sample_interval 0): the mission's samples 10..20.
    mission = reference.sample(60.0)
    res = _call(ros_executor, client, 600.0, 1200.0)
    assert res.success, res.message
    assert len(res.time) == 11
    for field, attr in FIELDS.items():
        np.testing.assert_allclose(getattr(res, field), getattr(mission, attr)[10:21],
                                   rtol=1e-12, atol=1e-12, err_msg=field)

    # At a requested interval of its own.
    res = _call(ros_executor, client, 100.0, 500.0, 25.0)
    assert res.success, res.message
    window = reference.sample(25.0, start_s=100.0, n_steps=17)
    assert res.time[0] == 100.0 and res.time[-1] == 500.0
    for field, attr in FIELDS.items():
        np.testing.assert_allclose(getattr(res, field), getattr(window, attr),
                                   rtol=1e-12, atol=1e-12, err_msg=field)
    # Climb: positive climb rate and flight-path angle; cruise speed 190 m/s at 500 s.
    assert all(c > 0 for c in res.climb_rate) and all(g > 0 for g in res.flight_path_angle)
    assert res.airspeed[16] == pytest.approx(190.0)


@pytest.mark.parametrize("start,end,interval,words", [
    (500.0, 100.0, 0.0, "before start_time"),
    (-10.0, 100.0, 0.0, "must be >= 0"),
    (0.0, 4000.0, 0.0, "beyond the end"),
    (0.0, 100.0, -5.0, "must be > 0"),
    (float("nan"), 100.0, 0.0, "must be finite"),
    (0.0, 3600.0, 1e-4, "more than"),
])
def test_bad_window_refused(ros_context, ros_executor, start, end, interval, words) -> None:
    node = FlightPlanNode(context=ros_context)
    client = node.create_client(GetGuidance, interfaces.GUIDANCE_SERVICE)
    ros_executor.add_node(node)
    res = _call(ros_executor, client, start, end, interval)
    assert not res.success
    assert words in res.message
    assert len(res.time) == 0


def test_latched_profile_reaches_late_subscriber(ros_context, ros_executor, reference) -> None:
    node = FlightPlanNode(context=ros_context,
                          parameter_overrides=[Parameter("sample_interval", value=120.0)])
    ros_executor.add_node(node)
    # Let the node publish before anyone listens, then subscribe from a second node.
    for _ in range(5):
        ros_executor.spin_once(timeout_sec=0.01)
    listener = rclpy.create_node("late_listener", context=ros_context)
    got: list[GuidanceProfile] = []
    listener.create_subscription(GuidanceProfile, interfaces.PROFILE_TOPIC, got.append,
                                 interfaces.qos("latched"))
    ros_executor.add_node(listener)
    assert spin_until(ros_executor, lambda: bool(got), timeout_s=10.0)
    msg = got[0]
    expected = reference.sample(120.0)
    assert msg.sample_interval == 120.0
    assert len(msg.time) == expected.n_steps == 30
    np.testing.assert_allclose(msg.altitude, expected.altitude_m, rtol=1e-12)
    np.testing.assert_allclose(msg.airspeed_rate, expected.airspeed_rate_m_s2, rtol=1e-12)


def test_every_revision_reaches_a_late_recorder(ros_context, ros_executor) -> None:
    """A subscription that matches the profile's publisher only after an amendment (the
    recorder's, late on a loaded machine) still receives revision 0, then the amended one; a
    subscription that keeps the latest (the plant's, the energy manager's) ends on it."""
    from hybrid_em_node.recorder import recorded_topics

    from hybrid_em.amendments import Hold

    node = FlightPlanNode(context=ros_context,
                          parameter_overrides=[Parameter("sample_interval", value=300.0)])
    ros_executor.add_node(node)
    new, step = node.amend(Hold(1200.0, 600.0))
    assert (new.revision, step) == (1, 4)
    for _ in range(5):
        ros_executor.spin_once(timeout_sec=0.01)
    recorder_qos = next(q for topic, _, _, q in recorded_topics()
                        if topic == interfaces.PROFILE_TOPIC)
    listener = rclpy.create_node("late_listener", context=ros_context)
    recorded: list[GuidanceProfile] = []
    latest: list[GuidanceProfile] = []
    listener.create_subscription(GuidanceProfile, interfaces.PROFILE_TOPIC, recorded.append,
                                 recorder_qos)
    listener.create_subscription(GuidanceProfile, interfaces.PROFILE_TOPIC, latest.append,
                                 interfaces.qos("latched"))
    ros_executor.add_node(listener)
    assert spin_until(ros_executor, lambda: len(recorded) >= 2 and bool(latest), timeout_s=10.0)
    assert [m.revision for m in recorded] == [0, 1]
    assert latest[-1].revision == 1


def test_structural_parameter_is_read_only(ros_context) -> None:
    node = FlightPlanNode(context=ros_context)
    try:
        result = node.set_parameters([Parameter("sample_interval", value=30.0)])[0]
        assert not result.successful and "read-only" in result.reason
        with pytest.raises(Exception, match="horizon_grid"):
            FlightPlanNode(context=ros_context, parameter_overrides=[
                Parameter("horizon_grid", value="weekly")])
    finally:
        node.destroy_node()
