"""hybrid_em_msgs: every interface imports, constructs, keeps its constants, round-trips through
CDR serialisation, and an AircraftState travels between two nodes over (loopback) DDS."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
from ros_helpers import import_or_skip, spin_until

rclpy = import_or_skip("rclpy")
msg = import_or_skip("hybrid_em_msgs.msg")
srv = import_or_skip("hybrid_em_msgs.srv")

from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

PKG_DIR = Path(__file__).resolve().parent.parent / "hybrid_em_msgs"
MESSAGES = [msg.AircraftState, msg.PowerSplitSetpoint, msg.SolverDiagnostics, msg.GuidanceProfile]
SERVICE_PARTS = [srv.GetGuidance.Request, srv.GetGuidance.Response]
GUIDANCE_ARRAYS = [
    "time",
    "airspeed",
    "flight_path_angle",
    "altitude",
    "airspeed_rate",
    "flight_path_angle_rate",
    "climb_rate",
]


def _fill(message, seed: int):  # noqa: ANN001, ANN202 (any rosidl message)
    """Set every field of ``message`` to a distinct non-default value derived from ``seed``."""
    for i, (name, type_name) in enumerate(message.get_fields_and_field_types().items()):
        value = seed + i + 0.25
        if type_name == "std_msgs/Header":
            message.header.frame_id = f"frame{seed}"
            message.header.stamp.sec = seed
            message.header.stamp.nanosec = 1000 * seed + i
        elif type_name == "sequence<double>":
            setattr(message, name, [value, -value, value * 1e6])
        elif type_name == "double":
            setattr(message, name, value)
        elif type_name in ("uint8", "uint16", "uint32"):
            setattr(message, name, (seed + i) % 200)
        elif type_name == "boolean":
            setattr(message, name, True)
        elif type_name == "string":
            setattr(message, name, f"{name}-{seed}")
        elif type_name.startswith("sequence<hybrid_em_msgs/"):
            import hybrid_em_msgs.msg

            nested = getattr(hybrid_em_msgs.msg, type_name[len("sequence<hybrid_em_msgs/"):-1])
            setattr(message, name, [_fill(nested(), seed + i)])
        else:
            raise AssertionError(f"{type(message).__name__}.{name}: unhandled type {type_name}")
    return message


@pytest.mark.parametrize("cls", MESSAGES + SERVICE_PARTS, ids=lambda c: c.__qualname__)
def test_defaults_construct(cls) -> None:  # noqa: ANN001
    message = cls()
    for name, type_name in message.get_fields_and_field_types().items():
        value = getattr(message, name)
        if type_name == "double":
            assert value == 0.0
        elif type_name == "sequence<double>":
            assert len(value) == 0


@pytest.mark.parametrize("cls", MESSAGES, ids=lambda c: c.__name__)
def test_stamped_messages_have_header(cls) -> None:  # noqa: ANN001
    assert cls.get_fields_and_field_types()["header"] == "std_msgs/Header"


def test_architecture_constants() -> None:
    for cls in (msg.AircraftState, msg.PowerSplitSetpoint):
        assert (cls.ARCH_PARALLEL, cls.ARCH_SERIES) == (0, 1)


def test_solver_status_constants() -> None:
    expected = {
        "STATUS_OPTIMAL": 0,
        "STATUS_TRIVIAL": 1,
        "STATUS_MAX_ITERATIONS": 2,
        "STATUS_INFEASIBLE": 3,
        "STATUS_ERROR": 4,
        "STATUS_INACCURATE": 5,
    }
    assert {k: getattr(msg.SolverDiagnostics, k) for k in expected} == expected


def test_solver_status_constants_mirror_core_enum() -> None:
    """Every member of the core's SolverStatus has a STATUS_<NAME> constant of the same value."""
    result = pytest.importorskip("hybrid_em.result")
    constants = {
        name.removeprefix("STATUS_"): value
        for name, value in vars(msg.SolverDiagnostics).items()
        if name.startswith("STATUS_") and isinstance(value, int)
    }
    assert constants == {member.name: member.value for member in result.SolverStatus}


def test_plan_source_constants_mirror_core_enum() -> None:
    """Every member of the core's PlanSource has a SOURCE_<NAME> constant of the same value."""
    result = pytest.importorskip("hybrid_em.result")
    constants = {
        name.removeprefix("SOURCE_"): value
        for name, value in vars(msg.SolverDiagnostics).items()
        if name.startswith("SOURCE_") and isinstance(value, int)
    }
    assert constants == {member.name: member.value for member in result.PlanSource}
    assert msg.SolverDiagnostics.get_fields_and_field_types()["source"] == "uint8"


def test_guidance_service_matches_profile() -> None:
    request = srv.GetGuidance.Request.get_fields_and_field_types()
    assert request == {
        "start_time": "double",
        "end_time": "double",
        "sample_interval": "double",
    }
    response = srv.GetGuidance.Response.get_fields_and_field_types()
    profile = msg.GuidanceProfile.get_fields_and_field_types()
    assert response["success"] == "boolean" and response["message"] == "string"
    for name in GUIDANCE_ARRAYS:
        assert response[name] == profile[name] == "sequence<double>"


@pytest.mark.parametrize("cls", MESSAGES + SERVICE_PARTS, ids=lambda c: c.__qualname__)
def test_serialization_round_trip(cls) -> None:  # noqa: ANN001
    original = _fill(cls(), seed=7)
    data = serialize_message(original)
    assert isinstance(data, bytes) and len(data) > 0
    restored = deserialize_message(data, cls)
    assert restored == original
    assert restored is not original


def test_float64_values_survive_exactly() -> None:
    state = msg.AircraftState(mass=5.7e4, battery_energy=math.pi * 1e9, fuel_rate=1e-3)
    state.final = True
    state.architecture = msg.AircraftState.ARCH_SERIES
    restored = deserialize_message(serialize_message(state), msg.AircraftState)
    assert restored.battery_energy == math.pi * 1e9
    assert restored.final is True
    assert restored.architecture == msg.AircraftState.ARCH_SERIES


_FIELD = re.compile(
    r"^(?P<type>[\w/]+(?:\[\])?)\s+(?P<name>\w+)(?P<const>\s*=[^#]*)?\s*(?P<rest>.*)$"
)


@pytest.mark.parametrize(
    "path",
    sorted((PKG_DIR / "msg").glob("*.msg")) + sorted((PKG_DIR / "srv").glob("*.srv")),
    ids=lambda p: p.name,
)
def test_fields_state_their_unit(path: Path) -> None:
    """House style: every field carries a trailing comment ending in its unit, e.g. ``(kg)``."""
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#") or line == "---":
            continue
        match = _FIELD.match(line)
        assert match, f"{path.name}:{number}: cannot parse {line!r}"
        if match["const"] or match["type"] in ("std_msgs/Header", "bool", "string"):
            continue
        assert re.search(r"#.*\([^()]+\)\s*(;.*)?$", match["rest"]), (
            f"{path.name}:{number}: field {match['name']!r} has no '(unit)' comment"
        )


def test_aircraft_state_between_two_nodes(ros_context, ros_executor) -> None:  # noqa: ANN001
    """Publish an AircraftState from one node, receive it in another (one private context)."""
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    sender = rclpy.create_node("state_sender", context=ros_context)
    receiver = rclpy.create_node("state_receiver", context=ros_context)
    ros_executor.add_node(sender)
    ros_executor.add_node(receiver)
    received: list = []
    publisher = sender.create_publisher(msg.AircraftState, "aircraft_state", qos)
    receiver.create_subscription(msg.AircraftState, "aircraft_state", received.append, qos)

    # Wait for the match rather than sleeping: discovery time varies.
    assert spin_until(ros_executor, lambda: publisher.get_subscription_count() > 0, 10.0)
    sent = _fill(msg.AircraftState(), seed=3)
    sent.header.stamp = sender.get_clock().now().to_msg()
    publisher.publish(sent)
    assert spin_until(ros_executor, lambda: len(received) > 0, 10.0)

    assert received[0] == sent


def test_diagnostics_carry_the_estimate_in_si_units() -> None:
    """SolverDiagnostics and /diagnostics carry the session's state estimate (J, kg, factors);
    NaN and no key-values without an estimator, and for a refused state."""
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

    from hybrid_em.estimation import EstimatorSettings, Reported
    from hybrid_em.mission import Mission
    from hybrid_em.mpc import MpcSettings, ShrinkingHorizonMPC
    from hybrid_em.params import load_scenario
    from hybrid_em.session import MpcSession
    from hybrid_em_ros import conversions

    mission = Mission(load_scenario("paper", sample_interval_s=600.0))
    p = mission.program
    bounds = mission.scenario.battery.energy_bounds_mj
    settings = MpcSettings(estimator=EstimatorSettings(enabled=True, mass_noise_std_kg=5.0,
                                                       energy_noise_std_mj=2.0))
    session = MpcSession(ShrinkingHorizonMPC(mission, settings))
    first = session.handle(0, p.initial_mass_kg, p.initial_energy_mj)
    pb = first.setpoint.battery_power_mw
    answer = session.handle(1, p.initial_mass_kg - 300.0, p.initial_energy_mj - 600.0 * pb,
                            reported=Reported(pb, 0.1, 1.0, 0.8))
    est = answer.decision.estimate
    d = conversions.diagnostics_to_msg(answer, msg.SolverDiagnostics())
    assert d.estimated_battery_energy == pytest.approx(est.energy_mj * 1e6)
    assert d.estimated_battery_energy_std == pytest.approx(est.energy_std_mj * 1e6)
    assert 0 < d.estimated_battery_energy_std < 2e6  # fused: below the sensor's 2 MJ
    assert d.estimated_mass == pytest.approx(est.mass_kg)
    assert 0 < d.estimated_mass_std < 5.0
    assert (d.drag_factor, d.drag_factor_std) == (est.drag_factor, est.drag_factor_std)
    assert (d.fuel_map_factor, d.fuel_map_factor_std) == (est.fuel_factor, est.fuel_factor_std)
    status = conversions.diagnostic_status(answer, d, DiagnosticStatus(), KeyValue, bounds)
    values = {kv.key: kv.value for kv in status.values}
    assert float(values["estimated_battery_energy_j"]) == pytest.approx(
        d.estimated_battery_energy, rel=1e-5)
    assert float(values["estimated_mass_std_kg"]) == pytest.approx(d.estimated_mass_std,
                                                                   rel=1e-5)
    assert float(values["fuel_map_factor"]) == pytest.approx(d.fuel_map_factor, rel=1e-5)

    refused = session.refuse(2, "AircraftState.fuel_rate=nan: must be finite")
    plain = MpcSession(ShrinkingHorizonMPC(mission)).handle(0, p.initial_mass_kg,
                                                           p.initial_energy_mj)
    for none in (refused, plain):
        d = conversions.diagnostics_to_msg(none, msg.SolverDiagnostics())
        assert all(math.isnan(getattr(d, f)) for f, _, _ in conversions.ESTIMATE_FIELDS)
        status = conversions.diagnostic_status(none, d, DiagnosticStatus(), KeyValue, bounds)
        assert not any(kv.key.startswith(("estimated", "drag", "fuel_map"))
                       for kv in status.values)


def test_reported_is_what_a_state_says_of_the_step_before() -> None:
    from hybrid_em.plant import PlantState
    from hybrid_em_ros import conversions

    def state(step: int) -> PlantState:
        return PlantState(step=step, time_s=60.0 * step, mass_kg=1e4, fuel_mass_kg=1e3,
                          energy_mj=100.0, airspeed_m_s=100.0, flight_path_angle_rad=0.0,
                          altitude_m=1e3, drive_power_mw=1.5, gas_turbine_power_mw=1.2,
                          motor_power_mw=0.3, generator_power_mw=0.0, battery_power_mw=0.35,
                          battery_output_power_mw=0.0, fuel_rate_kg_s=0.08, final=False)

    assert conversions.reported_from_state(state(0)) is None  # no step before it
    r = conversions.reported_from_state(conversions.state_from_msg(conversions.state_to_msg(
        state(3), msg.AircraftState(), "parallel", 4)))
    assert (r.battery_power_mw, r.fuel_rate_kg_s, r.drive_power_mw,
            r.gas_turbine_power_mw) == pytest.approx((0.35, 0.08, 1.5, 1.2))


def test_amendments_round_trip_through_the_amend_request() -> None:
    """The launcher's request for each kind of amendment is what the flight-plan node reads
    back; the codes are the service's constants; a refusal code names the core's kind."""
    from hybrid_em.amendments import AmendmentRefused, CruiseAirspeed, CruiseAltitude, Cut, Hold
    from hybrid_em_ros import conversions

    req = srv.AmendFlightPlan.Request
    for amendment, kind in [(Hold(1200.0, 600.0), req.HOLD), (Cut(2100.0, 300.0), req.CUT),
                            (CruiseAltitude(1900.0, 11000.0, 5.0), req.CRUISE_ALTITUDE),
                            (CruiseAirspeed(900.0, 170.0, 0.1), req.CRUISE_AIRSPEED)]:
        request = req(**conversions.amend_request_fields(amendment, amendment.at_s))
        assert request.kind == kind
        assert conversions.amendment_from_request(request) == amendment
    with pytest.raises(AmendmentRefused, match="kind=9"):
        conversions.amendment_from_request(req(kind=9, at_time=0.0, value=1.0))
    res = srv.AmendFlightPlan.Response
    assert conversions.REFUSAL_CODES == {"past": res.REFUSAL_PAST,
                                         "malformed": res.REFUSAL_MALFORMED,
                                         "unflyable": res.REFUSAL_UNFLYABLE}
