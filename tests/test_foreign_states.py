"""A state of another flight never acts on a consumer: the recorder's stop-on-final and the
launcher's step watch follow one flight (flight_id and fingerprint, finite values), and the
energy manager answers no state of another flight_id mid-mission. A single
foreign ``final=True`` state (another flight_id, NaN mass) leaves a ``stop_on_final`` recorder's
bag open mid-flight."""

from __future__ import annotations

import math

from ros_helpers import import_or_skip, spin_until

from hybrid_em.flight_identity import FlightFollower, StateIdentity

FP = 0xC0FFEE


def _s(flight_id: int, step: int, final: bool = False, fingerprint: int = FP,
       mass: float = 42000.0) -> StateIdentity:
    return StateIdentity(flight_id, fingerprint, step, final, (60.0 * step, mass, 5000.0, 1e9))


def test_follower_adopts_the_first_flight_and_refuses_foreign_states() -> None:
    f = FlightFollower()
    assert f.follows(_s(7, 0)) and f.flight_id == 7 and f.fingerprint == FP
    assert f.follows(_s(7, 1))
    assert not f.follows(_s(8, 2, final=True))  # another flight mid-mission
    assert "flight_id=8 at step 2" in f.last_refusal
    assert not f.follows(_s(7, 2, final=True, mass=math.nan))
    assert f.last_refusal == "a non-finite value"
    assert not f.follows(_s(9, 0, fingerprint=FP + 1))  # another scenario, even at step 0
    assert "scenario_fingerprint" in f.last_refusal
    assert f.foreign == 3 and f.flight_id == 7
    # A restarted plant: a new flight of the same scenario at step 0 is followed from then on.
    assert f.follows(_s(11, 0)) and f.flight_id == 11
    assert not f.follows(_s(7, 3)) and f.follows(_s(11, 1, final=True))


def test_follower_with_a_given_fingerprint_refuses_a_first_foreign_state() -> None:
    f = FlightFollower(FP)
    assert not f.follows(_s(3, 0, fingerprint=FP + 1)) and f.flight_id is None
    assert f.follows(_s(4, 5)) and f.flight_id == 4  # a late joiner adopts the flight mid-way


def test_recorder_ignores_a_foreign_final_state(ros_context, ros_executor, tmp_path) -> None:
    rclpy = import_or_skip("rclpy")
    import_or_skip("hybrid_em_msgs.msg")
    from hybrid_em_node.recorder import RecorderNode
    from rclpy.parameter import Parameter

    from hybrid_em_msgs.msg import AircraftState
    from hybrid_em_ros import interfaces

    talker = rclpy.create_node("talker", context=ros_context)
    pub = talker.create_publisher(AircraftState, interfaces.STATE_TOPIC,
                                  interfaces.qos("history"))
    recorder = RecorderNode(context=ros_context, parameter_overrides=[
        Parameter("bag_path", value=str(tmp_path / "bag")), Parameter("stop_on_final", value=True),
        Parameter("stop_delay", value=0.0)])
    for node in (talker, recorder):
        ros_executor.add_node(node)
    assert spin_until(ros_executor, lambda: pub.get_subscription_count() > 0, 10.0)

    def state(flight_id: int, step: int, final: bool = False, mass: float = 42000.0,
              fingerprint: int = FP) -> AircraftState:
        return AircraftState(step=step, time=60.0 * step, mass=mass, fuel_mass=5000.0,
                             battery_energy=1e9, final=final, flight_id=flight_id,
                             scenario_fingerprint=fingerprint)

    pub.publish(state(5, 0))
    pub.publish(state(5, 1))
    pub.publish(state(6, 2, final=True, mass=math.nan))  # foreign flight, NaN mass
    pub.publish(state(5, 2, final=True, mass=math.nan))  # this flight's id, NaN mass
    pub.publish(state(5, 0, final=True, fingerprint=FP + 1))  # another scenario
    assert spin_until(ros_executor, lambda: recorder.counts["/aircraft/state"] == 5, 10.0)
    # Recorded (the bag keeps what was sent), not acted on: still recording.
    assert recorder.follower.foreign == 3 and recorder.final_recorded_at is None
    assert not recorder.done and not recorder.closed
    pub.publish(state(5, 2, final=True))
    assert spin_until(ros_executor, lambda: recorder.done, 10.0)
    assert recorder.counts["/aircraft/state"] == 6


def _manager_and_fake_plant(ros_context, ros_executor):  # noqa: ANN001, ANN202
    """An energy manager (delta 300 s, autostart) and a fake plant matched with it: the
    manager, a send(state, **kwargs) of AircraftState messages, the setpoints and diagnostics
    received, and the first state of the paper mission."""
    import_or_skip("rclpy")
    import_or_skip("hybrid_em_msgs.msg")
    from hybrid_em_node.energy_manager import EnergyManagerNode
    from rclpy.parameter import Parameter

    from hybrid_em.mission import Mission
    from hybrid_em.params import load_scenario
    from hybrid_em.plant import PredictionModelPlant
    from hybrid_em_msgs.msg import AircraftState, PowerSplitSetpoint, SolverDiagnostics
    from hybrid_em_ros import conversions, interfaces

    rclpy = import_or_skip("rclpy")
    node = EnergyManagerNode(context=ros_context, parameter_overrides=[
        Parameter("sample_interval", value=300.0), Parameter("autostart", value=True)])
    talker = rclpy.create_node("fake_plant", context=ros_context)
    pub = talker.create_publisher(AircraftState, interfaces.STATE_TOPIC,
                                  interfaces.qos("history"))
    setpoints: list[PowerSplitSetpoint] = []
    diagnostics: list[SolverDiagnostics] = []
    sub = talker.create_subscription(PowerSplitSetpoint, interfaces.SETPOINT_TOPIC,
                                     setpoints.append, interfaces.qos("stream"))
    talker.create_subscription(SolverDiagnostics, interfaces.DIAGNOSTICS_TOPIC,
                               diagnostics.append, interfaces.qos("stream"))
    for n in (node, talker):
        ros_executor.add_node(n)
    assert spin_until(ros_executor, lambda: pub.get_subscription_count() > 0
                      and sub.get_publisher_count() > 0, 10.0)
    plant = PredictionModelPlant(Mission(load_scenario("paper", sample_interval_s=300.0)))

    def send(state, **kwargs) -> None:  # noqa: ANN001, ANN003
        pub.publish(conversions.state_to_msg(state, AircraftState(), "parallel", 4, **kwargs))

    return node, send, setpoints, diagnostics, plant


def test_a_differing_state_for_an_answered_step_is_noted(ros_context, ros_executor) -> None:
    """A second, different state for a step already answered gets the answer given (the step
    is not solved twice) and is counted and logged; a re-sent copy is not."""
    import dataclasses

    node, send, setpoints, _, plant = _manager_and_fake_plant(ros_context, ros_executor)
    state0 = plant.reset()
    send(state0)
    assert spin_until(ros_executor, lambda: len(setpoints) == 1, 20.0)
    send(state0)  # a re-sent copy
    assert spin_until(ros_executor, lambda: len(setpoints) == 2, 5.0)
    assert node.differing_states == 0
    send(dataclasses.replace(state0, mass_kg=state0.mass_kg - 100.0))
    assert spin_until(ros_executor, lambda: len(setpoints) == 3, 5.0)
    assert node.differing_states == 1 and node.solves == 1
    assert setpoints[2].battery_power == setpoints[0].battery_power  # the answer given stands


def test_a_state_of_another_flight_is_refused_by_the_energy_manager(ros_context,
                                                                    ros_executor) -> None:
    """A state with another flight_id mid-mission (another aircraft's) is not answered and does
    not restart the flight's plan; a new flight at step 0 (a restarted plant) is answered."""
    from hybrid_em_ros import conversions

    node, send, setpoints, diagnostics, plant = _manager_and_fake_plant(ros_context,
                                                                        ros_executor)
    state0 = plant.reset()
    send(state0, flight_id=7)
    assert spin_until(ros_executor, lambda: len(setpoints) == 1, 20.0)
    state1 = plant.advance(conversions.setpoint_from_msg(setpoints[0]))
    send(state1, flight_id=8)  # another aircraft's state at step 1: refused
    send(state1, flight_id=7)  # delivered after it, in order
    assert spin_until(ros_executor, lambda: len(setpoints) == 2, 20.0)
    assert [(sp.flight_id, sp.step) for sp in setpoints] == [(7, 0), (7, 1)]
    assert node.foreign_states == 1 and node.solves == 2
    send(state0, flight_id=9)  # a restarted plant: a new flight from step 0
    assert spin_until(ros_executor, lambda: len(setpoints) == 3, 20.0)
    assert (setpoints[2].flight_id, setpoints[2].step) == (9, 0) and node.foreign_states == 1
    # The diagnostics carry the flight they are of, like the setpoints.
    assert spin_until(ros_executor, lambda: len(diagnostics) == 3, 10.0)
    assert [(d.flight_id, d.step) for d in diagnostics] == [(7, 0), (7, 1), (9, 0)]


def test_the_fallbacks_solver_is_loaded_at_configure(tmp_path) -> None:  # noqa: ANN001
    """The first infeasible state falls back to the oracle's program on Clarabel; its load (and
    a first solve) is done at configure, not inside a step that a fault flight's 1 s setpoint
    timeout bounds, and it needs no CVXPY (seconds to import)."""
    import subprocess
    import sys

    import_or_skip("rclpy")
    code = (
        "import sys, rclpy\n"
        "from rclpy.parameter import Parameter\n"
        "from hybrid_em_node.energy_manager import EnergyManagerNode\n"
        "rclpy.init()\n"
        "assert 'clarabel' not in sys.modules\n"
        "node = EnergyManagerNode(parameter_overrides=[Parameter('sample_interval', "
        "value=300.0), Parameter('autostart', value=True)])\n"
        "print('clarabel' in sys.modules, 'cvxpy' in sys.modules, "
        "node.solver_load_s['fallback'] > 0)\n"
        "node.destroy_node(); rclpy.try_shutdown()\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "True False True"
