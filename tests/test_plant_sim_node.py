"""plant_sim node: publishes state 0 and /clock, advances once per setpoint in lockstep, applies
the timeout policy, rejects NaN setpoints holding the last valid one, takes its parameters from
config/plant_sim.yaml and refuses bad ones, free-runs on sim time, flies a whole short mission
exactly as the prediction-model plant does, and ends cleanly on SIGTERM. The stepping policy in
detail (every timeout policy, the free-running schedule, setpoint edge cases) is tested without
DDS in tests/test_plant_stepping.py."""

from __future__ import annotations

import math
import os
import selectors
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml
from ros_helpers import REQUIRE_ROS_ENV, import_or_skip, spin_until

rclpy = import_or_skip("rclpy")
import_or_skip("hybrid_em_msgs.msg")
import_or_skip("plant_sim.node")

from plant_sim.node import PARAMETERS, Phase, PlantSimNode  # noqa: E402
from rclpy.exceptions import InvalidParameterValueException  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from hybrid_em import battery  # noqa: E402
from hybrid_em.mission import Mission  # noqa: E402
from hybrid_em.params import ConfigError, load_scenario  # noqa: E402
from hybrid_em.plant import PlantSettings, PredictionModelPlant, make_plant  # noqa: E402
from hybrid_em.plant.stepping import SteppingSettings  # noqa: E402
from hybrid_em.result import SolveResult, SolverStatus  # noqa: E402
from hybrid_em.setpoint import Setpoint  # noqa: E402
from hybrid_em.solvers.baselines import cdcs_plan  # noqa: E402
from hybrid_em_msgs.msg import AircraftState, PowerSplitSetpoint  # noqa: E402
from hybrid_em_ros import conversions, interfaces  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
CONFIG = REPO / "config" / "plant_sim.yaml"
EXECUTABLE = REPO / "install" / "plant_sim" / "lib" / "plant_sim" / "plant_sim"
DELTA = 300.0  # 12 steps: a whole mission in a fraction of a second
U, R = 1500.0, 0.035


def _setpoint_msg(step: int, battery_output_power_mw: float,
                  architecture: str = "parallel") -> PowerSplitSetpoint:
    """A setpoint asking for a battery output power (the other fields are for show)."""
    sp = Setpoint(step=step, architecture=architecture,
                  battery_power_mw=float(battery.chemical_power_mw(battery_output_power_mw, U, R)),
                  battery_output_power_mw=battery_output_power_mw, gas_turbine_power_mw=0.0,
                  motor_power_mw=battery_output_power_mw, generator_power_mw=0.0,
                  fuel_rate_kg_s=0.0, drive_power_mw=0.0)
    plan = SolveResult("test", SolverStatus.OPTIMAL, "", architecture)
    return conversions.setpoint_to_msg(sp, plan, PowerSplitSetpoint(), DELTA)


class FakeManager:
    """Stands in for the energy manager: collects states and /clock, answers when told to."""

    def __init__(self, context, answer: Callable[[AircraftState], PowerSplitSetpoint | None]
                 | None = None) -> None:  # noqa: ANN001
        self.node = rclpy.create_node("fake_energy_manager", context=context)
        stream = interfaces.qos("stream")
        self.pub = self.node.create_publisher(PowerSplitSetpoint, interfaces.SETPOINT_TOPIC,
                                              stream)
        self.states: list[AircraftState] = []
        self.received_at: dict[int, float] = {}
        self.clocks: list[float] = []
        self.sent: list[PowerSplitSetpoint] = []
        self.answer = answer
        self._answered: set[int] = set()
        self.node.create_subscription(AircraftState, interfaces.STATE_TOPIC, self._on_state,
                                      stream)
        self.node.create_subscription(
            Clock, interfaces.CLOCK_TOPIC,
            lambda m: self.clocks.append(m.clock.sec + 1e-9 * m.clock.nanosec),
            QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))

    def _on_state(self, msg: AircraftState) -> None:
        self.states.append(msg)
        self.received_at.setdefault(msg.step, time.monotonic())
        if self.answer is None or msg.final or msg.step in self._answered:
            return  # de-duplicate re-published states by step, as the energy manager does
        reply = self.answer(msg)
        if reply is not None:
            self._answered.add(msg.step)
            self.send(reply)

    def send(self, msg: PowerSplitSetpoint) -> None:
        """Publish a setpoint; one that does not say its flight and scenario gets those of the
        last state received (what the energy manager sends)."""
        if self.states and msg.flight_id == 0:
            msg.flight_id = self.states[-1].flight_id
        if self.states and msg.scenario_fingerprint == 0:
            msg.scenario_fingerprint = self.states[-1].scenario_fingerprint
        self.sent.append(msg)
        self.pub.publish(msg)

    def steps(self) -> list[int]:
        """Distinct steps received, in order of first arrival."""
        return list(dict.fromkeys(m.step for m in self.states))

    def has(self, step: int) -> bool:
        return step in self.received_at

    def final(self) -> AircraftState | None:
        return next((m for m in self.states if m.final), None)


def _setup(context, executor, answer=None, **overrides):  # noqa: ANN001, ANN202
    values = {"sample_interval": DELTA, "start_delay": 0.0, "republish_period": 0.05,
              "setpoint_timeout": 30.0, **overrides}
    node = PlantSimNode(context=context,
                        parameter_overrides=[Parameter(k, value=v) for k, v in values.items()])
    manager = FakeManager(context, answer)
    executor.add_node(node)
    executor.add_node(manager.node)
    return node, manager


def _cdcs_answer(mission: Mission) -> Callable[[AircraftState], PowerSplitSetpoint]:
    """Answers a state with the CDCS planner's first step, planned from the measured state."""
    def answer(msg: AircraftState) -> PowerSplitSetpoint:
        state = conversions.state_from_msg(msg)
        plan = cdcs_plan(mission.program_at(state.step, state.mass_kg, state.energy_mj))
        return conversions.setpoint_to_msg(Setpoint.from_result(plan, state.step), plan,
                                           PowerSplitSetpoint(), mission.delta)
    return answer


def _stamp_s(msg: AircraftState) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


# ---------------------------------------------------------------------------- publishing


def test_publishes_state_zero_and_clock_then_waits(ros_context, ros_executor) -> None:
    node, manager = _setup(ros_context, ros_executor)
    assert spin_until(ros_executor, lambda: manager.has(0) and manager.clocks, 10.0)
    msg = manager.states[0]
    expected = make_plant(Mission(load_scenario("paper", sample_interval_s=DELTA))).reset()
    assert conversions.state_from_msg(msg) == expected
    assert msg.step == 0 and not msg.final and _stamp_s(msg) == 0.0
    assert msg.architecture == AircraftState.ARCH_PARALLEL and msg.n_systems == 4
    assert manager.clocks[0] == 0.0
    # Lockstep: no setpoint, no step; the state waited on is re-published meanwhile.
    assert not spin_until(ros_executor, lambda: manager.has(1), 0.4)
    assert len(manager.states) >= 3 and manager.steps() == [0]
    assert node.phase is Phase.WAITING and node.stats.steps == 0


def test_first_state_waits_for_its_subscribers(ros_context, ros_executor) -> None:
    """wait_for_subscribers: no state before that many readers of the state are matched."""
    node = PlantSimNode(context=ros_context, parameter_overrides=[
        Parameter("sample_interval", value=DELTA), Parameter("start_delay", value=0.0),
        Parameter("wait_for_subscribers", value=2)])
    heard: list[list[AircraftState]] = [[], []]
    listeners = [rclpy.create_node(f"listener_{i}", context=ros_context) for i in range(2)]
    subs = [listeners[0].create_subscription(AircraftState, interfaces.STATE_TOPIC,
                                             heard[0].append, interfaces.qos("stream"))]
    ros_executor.add_node(node)
    ros_executor.add_node(listeners[0])
    assert spin_until(ros_executor, lambda: subs[0].get_publisher_count() == 1, 10.0)
    # One reader of two: the plant holds its first state (an observation window).
    assert not spin_until(ros_executor, lambda: heard[0], 0.3)
    assert node.phase is Phase.STARTING
    subs.append(listeners[1].create_subscription(AircraftState, interfaces.STATE_TOPIC,
                                                 heard[1].append, interfaces.qos("stream")))
    ros_executor.add_node(listeners[1])
    assert spin_until(ros_executor, lambda: heard[0] and heard[1], 10.0)
    assert heard[0][0].step == heard[1][0].step == 0  # both heard the first state
    for listener in listeners:
        ros_executor.remove_node(listener)
        listener.destroy_node()


def test_a_held_plant_publishes_once_released(ros_context, ros_executor) -> None:
    """hold_start: the node is up and matched, but no state goes out until it is cleared."""
    node = PlantSimNode(context=ros_context, parameter_overrides=[
        Parameter("sample_interval", value=DELTA), Parameter("start_delay", value=0.0),
        Parameter("hold_start", value=True)])
    heard: list[AircraftState] = []
    listener = rclpy.create_node("held_listener", context=ros_context)
    sub = listener.create_subscription(AircraftState, interfaces.STATE_TOPIC, heard.append,
                                       interfaces.qos("stream"))
    ros_executor.add_node(node)
    ros_executor.add_node(listener)
    assert spin_until(ros_executor, lambda: sub.get_publisher_count() == 1, 10.0)
    assert not spin_until(ros_executor, lambda: heard, 0.3)  # an observation window
    assert node.phase is Phase.STARTING
    assert node.set_parameters([Parameter("hold_start", value=False)])[0].successful
    assert spin_until(ros_executor, lambda: heard, 10.0)
    assert heard[0].step == 0
    ros_executor.remove_node(listener)
    listener.destroy_node()


# ---------------------------------------------------------------------------- lockstep


def test_lockstep_advances_exactly_once_per_setpoint(ros_context, ros_executor) -> None:
    node, manager = _setup(ros_context, ros_executor)
    assert spin_until(ros_executor, lambda: manager.has(0), 10.0)
    manager.send(_setpoint_msg(0, 1.0))
    manager.send(_setpoint_msg(0, 2.0))       # a duplicate for the step already flown
    assert spin_until(ros_executor, lambda: manager.has(1), 5.0)
    manager.send(_setpoint_msg(0, 2.0))       # stale: ignored
    manager.send(_setpoint_msg(5, 2.0))       # ahead of the plant: ignored
    assert not spin_until(ros_executor, lambda: manager.has(2), 0.3)
    manager.send(_setpoint_msg(1, 0.5))
    assert spin_until(ros_executor, lambda: manager.has(2), 5.0)
    assert not spin_until(ros_executor, lambda: manager.has(3), 0.2)
    assert node.stats.steps == 2 and node.stats.setpoints_applied == 2
    assert [s.step for s in node.states] == [0, 1, 2]
    first = {m.step: m for m in reversed(manager.states)}
    # The first setpoint of each step was applied: P_b = g(P_c).
    assert first[1].battery_power == pytest.approx(battery.chemical_power_mw(1.0, U, R) * 1e6)
    assert first[2].battery_power == pytest.approx(battery.chemical_power_mw(0.5, U, R) * 1e6)
    assert [_stamp_s(first[k]) for k in (0, 1, 2)] == [0.0, DELTA, 2 * DELTA]
    assert DELTA in manager.clocks and 2 * DELTA in manager.clocks


def test_whole_lockstep_flight_matches_the_prediction_model(ros_context, ros_executor) -> None:
    mission = Mission(load_scenario("paper", sample_interval_s=DELTA))
    node, manager = _setup(ros_context, ros_executor, answer=_cdcs_answer(mission))
    assert spin_until(ros_executor, lambda: manager.final() is not None, 20.0)
    final = manager.final()
    assert final.step == mission.n_steps and manager.steps() == list(range(mission.n_steps + 1))
    assert node.phase is Phase.DONE and node.stats.steps == mission.n_steps
    assert node.stats.timeouts == 0 and node.stats.rejected == 0
    # The same setpoints (as the plant decoded them) flown by the core's plant.
    reference = PredictionModelPlant(mission)
    reference.reset()
    for msg in manager.sent:
        reference.advance(conversions.setpoint_from_msg(msg))
    assert final.mass == pytest.approx(reference.state.mass_kg, rel=1e-9)
    assert final.battery_energy == pytest.approx(reference.state.energy_mj * 1e6, rel=1e-9)
    assert node.summary()["fuel_burnt_kg"] == pytest.approx(
        mission.scenario.aircraft.initial_mass_kg - reference.state.mass_kg, rel=1e-9)
    # After the final state the plant stays up but steps no more.
    count = len(manager.states)
    assert not spin_until(ros_executor, lambda: len(manager.states) > count, 0.3)


def test_timeout_policy_applies_after_setpoint_timeout(ros_context, ros_executor) -> None:
    """Over DDS with one policy; both policies are tests/test_plant_stepping.py's."""
    timeout, policy, held_power_mw = 0.3, "hold_last", 1.0
    node, manager = _setup(ros_context, ros_executor, setpoint_timeout=timeout,
                           timeout_policy=policy)
    assert spin_until(ros_executor, lambda: manager.has(0), 10.0)
    manager.send(_setpoint_msg(0, 1.0))
    assert spin_until(ros_executor, lambda: manager.has(1), 5.0)
    assert spin_until(ros_executor, lambda: manager.has(2), 5.0)     # nobody answered step 1
    waited = manager.received_at[2] - manager.received_at[1]
    assert waited >= timeout - 0.05
    state2 = next(m for m in manager.states if m.step == 2)
    assert state2.battery_power == pytest.approx(
        battery.chemical_power_mw(held_power_mw, U, R) * 1e6)
    assert node.stats.timeouts >= 1 and node.stats.setpoints_applied == 1


def test_nan_setpoint_rejected_and_last_valid_held(ros_context, ros_executor) -> None:
    node, manager = _setup(ros_context, ros_executor)
    assert spin_until(ros_executor, lambda: manager.has(0), 10.0)
    manager.send(_setpoint_msg(0, 1.0))
    assert spin_until(ros_executor, lambda: manager.has(1), 5.0)
    bad = _setpoint_msg(1, 2.0)
    bad.battery_output_power = math.nan
    manager.send(bad)
    assert spin_until(ros_executor, lambda: manager.has(2), 5.0)     # long before the timeout
    wrong = _setpoint_msg(2, 2.0, architecture="series")
    manager.send(wrong)
    assert spin_until(ros_executor, lambda: manager.has(3), 5.0)
    held = battery.chemical_power_mw(1.0, U, R) * 1e6
    for step in (2, 3):
        state = next(m for m in manager.states if m.step == step)
        assert state.battery_power == pytest.approx(held)
    assert node.stats.rejected == 2 and node.stats.held == 2
    assert node.stats.setpoints_applied == 1 and node.stats.timeouts == 0


# ---------------------------------------------------------------------------- parameters


def test_parameters_from_the_config_file(ros_context) -> None:
    values = yaml.safe_load(CONFIG.read_text())["plant_sim"]["ros__parameters"]
    assert set(values) == {s.name for s in PARAMETERS}
    assert values == {s.name: s.default for s in PARAMETERS}   # the file holds the defaults
    node = PlantSimNode(context=ros_context, cli_args=[
        "--ros-args", "--params-file", str(CONFIG), "-p", "sample_interval:=120.0",
        "-p", "physics:=point_mass", "-p", "drag_error:=0.03", "-p", "seed:=7"])
    try:
        for name, value in values.items():
            if name not in ("sample_interval", "physics", "drag_error", "seed"):
                assert node.get_parameter(name).value == value, name
        assert node.config.sample_interval_s == 120.0 and node.mission.n_steps == 30
        assert node.config.plant == PlantSettings(physics="point_mass", drag_error=0.03, seed=7)
        assert node.config.stepping == SteppingSettings()          # the file's are the defaults
        assert type(node.plant).__name__ == "PointMassPlant"
        descriptor = node.describe_parameter("setpoint_timeout")
        assert "(s)" in descriptor.description and descriptor.floating_point_range
        assert node.describe_parameter("physics").read_only
        assert node.describe_parameter("energy_noise_std").description.endswith("(J)")
    finally:
        node.destroy_node()


def test_out_of_range_and_read_only_values_are_refused(ros_context) -> None:
    node = PlantSimNode(context=ros_context)
    try:
        for name, value in (("setpoint_timeout", -1.0), ("setpoint_timeout", math.inf),
                            ("republish_period", 0.0), ("timeout_policy", "retry"),
                            ("physics", "point_mass"), ("max_steps", 3)):
            result = node.set_parameters([Parameter(name, value=value)])[0]
            assert not result.successful, (name, value)
        assert node.config.stepping.setpoint_timeout_s == 10.0
        result = node.set_parameters([Parameter("setpoint_timeout", value=2.5),
                                      Parameter("timeout_policy", value="battery_idle")])
        assert all(r.successful for r in result)
        assert node.config.stepping.setpoint_timeout_s == 2.5
        assert node.config.stepping.timeout_policy == "battery_idle"
        assert node.stepper.settings == node.config.stepping        # the stepper follows
    finally:
        node.destroy_node()


@pytest.mark.parametrize("name, value, error, match", [
    ("sample_interval", -5.0, InvalidParameterValueException, "sample_interval"),
    ("drag_error", 0.9, InvalidParameterValueException, "drag_error"),
    ("seed", -1, InvalidParameterValueException, "seed"),
    ("timeout_policy", "retry", InvalidParameterValueException, "timeout_policy"),
    ("physics", "rigid_body", InvalidParameterValueException, "physics"),  # choices
    ("drag_error", 0.03, ConfigError, "drag_error"),       # mismatch needs point_mass
    ("params_set", "/nonexistent/set.yaml", ConfigError, "file not found"),
])
def test_bad_overrides_raise_at_declaration(ros_context, name: str, value: object,
                                            error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        PlantSimNode(context=ros_context, parameter_overrides=[Parameter(name, value=value)])


# ---------------------------------------------------------------------------- physics, modes


def test_point_mass_with_noise_publishes_the_cores_measured_states(
        ros_context, ros_executor) -> None:
    overrides = {"physics": "point_mass", "drag_error": 0.03, "mass_noise_std": 5.0,
                 "energy_noise_std": 1e6, "seed": 11, "max_steps": 3}
    node, manager = _setup(ros_context, ros_executor,
                           answer=lambda m: _setpoint_msg(m.step, 1.0), **overrides)
    assert spin_until(ros_executor, lambda: manager.final() is not None, 10.0)
    assert manager.final().step == 3 and manager.steps() == [0, 1, 2, 3]
    mission = Mission(load_scenario("paper", sample_interval_s=DELTA))
    core = make_plant(mission, PlantSettings(physics="point_mass", drag_error=0.03,
                                             mass_noise_std_kg=5.0, energy_noise_std_mj=1.0,
                                             seed=11))
    expected = [core.reset()] + [
        core.advance(conversions.setpoint_from_msg(_setpoint_msg(k, 1.0))) for k in range(3)]
    first = {m.step: m for m in reversed(manager.states)}
    for state in expected:
        got = conversions.state_from_msg(first[state.step])
        assert got.mass_kg == state.mass_kg and got.energy_mj == pytest.approx(state.energy_mj)
        assert got.altitude_m == state.altitude_m
    assert node.summary()["final_mass_kg"] == core.true_state.mass_kg


def test_free_running_follows_sim_time(ros_context, ros_executor) -> None:
    rtf = 3000.0   # 300 s steps in 0.1 s of wall time
    node, manager = _setup(ros_context, ros_executor, answer=lambda m: _setpoint_msg(m.step, 0.5),
                           lockstep=False, real_time_factor=rtf, max_steps=4, start_delay=0.3)
    assert spin_until(ros_executor, lambda: manager.final() is not None, 10.0)
    assert manager.steps() == [0, 1, 2, 3, 4] and node.phase is Phase.DONE
    flown = manager.received_at[4] - manager.received_at[0]   # 4 steps on the wall schedule
    assert 0.75 * 4 * DELTA / rtf < flown < 2.0
    clocks = manager.clocks
    assert spin_until(ros_executor, lambda: clocks[-1] == 4 * DELTA, 2.0)
    assert clocks == sorted(clocks)
    assert any(c % DELTA > 0.0 for c in clocks)            # sim time between the states too
    assert node.stats.setpoints_applied + node.stats.timeouts == 4


# ---------------------------------------------------------------------------- process


def test_executable_ends_cleanly_on_sigterm() -> None:
    if not EXECUTABLE.exists():
        if os.environ.get(REQUIRE_ROS_ENV) == "1":
            pytest.fail(f"{EXECUTABLE} missing: run `make build`")
        pytest.skip("plant_sim is not built")
    proc = subprocess.Popen(
        [str(EXECUTABLE), "--ros-args", "--params-file", str(CONFIG),
         "-p", "start_delay:=0.0", "-p", f"sample_interval:={DELTA}"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 20.0
        with selectors.DefaultSelector() as selector:      # wait for the start-up log line
            selector.register(proc.stdout, selectors.EVENT_READ)
            line = ""
            while "steps, physics" not in line and time.monotonic() < deadline:
                if selector.select(timeout=max(deadline - time.monotonic(), 0.0)):
                    line = proc.stdout.readline()
                    if not line:
                        break                              # the process ended
        assert "lockstep" in line
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=10.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=5.0)
    assert proc.returncode == 0, out
    assert "SIGTERM: shutting down" in out
