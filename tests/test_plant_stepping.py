"""The plant's stepping policy (ROS-free): PlantStepper driven by a fake wall clock (plain floats).

Start delay, lockstep with re-publication and both timeout policies, the free-running schedule
(kept, and restarted when far behind), stale, future, invalid and duplicate setpoints, the held
and idle counts, max_steps and the final state. No DDS, no sleeps.
"""

from __future__ import annotations

import dataclasses

import pytest

from hybrid_em import battery
from hybrid_em.mission import Mission
from hybrid_em.params import ConfigError, load_scenario
from hybrid_em.plant import PlantSettings, PredictionModelPlant, make_plant
from hybrid_em.plant.stepping import (
    WARN_THROTTLE_S,
    Log,
    Phase,
    PlantStepper,
    PublishClock,
    PublishState,
    SteppingSettings,
    setpoint_problem,
)
from hybrid_em.setpoint import Setpoint

DELTA = 300.0   # 12 steps
LOCKSTEP = SteppingSettings(start_delay_s=0.5, setpoint_timeout_s=10.0, republish_period_s=1.0)
#: Free-running, one step per wall second.
FREE = SteppingSettings(lockstep=False, real_time_factor=DELTA, start_delay_s=0.0)


@pytest.fixture(scope="module")
def mission() -> Mission:
    return Mission(load_scenario("paper", sample_interval_s=DELTA))


def _setpoint(step: int, battery_output_power_mw: float,
              architecture: str = "parallel") -> Setpoint:
    return Setpoint(step=step, architecture=architecture, battery_power_mw=0.0,
                    battery_output_power_mw=battery_output_power_mw, gas_turbine_power_mw=0.0,
                    motor_power_mw=0.0, generator_power_mw=0.0, fuel_rate_kg_s=0.0,
                    drive_power_mw=0.0)


def _started(mission: Mission, settings: SteppingSettings, now: float = 0.0) -> PlantStepper:
    stepper = PlantStepper(PredictionModelPlant(mission), settings, now)
    stepper.tick(now + settings.start_delay_s)
    return stepper


def _published(actions: list) -> list:  # noqa: ANN001
    return [a.state for a in actions if isinstance(a, PublishState)]


def _warnings(actions: list) -> list[str]:  # noqa: ANN001
    return [a.text for a in actions if isinstance(a, Log) and a.warning]


def _flown(mission: Mission, setpoints: list[Setpoint | None]) -> PredictionModelPlant:
    """The reference: the plant itself flown with these setpoints."""
    plant = PredictionModelPlant(mission)
    for sp in setpoints:
        plant.advance(sp)
    return plant


def _battery_power(mission: Mission, pc: float) -> float:
    prog = mission.program
    return float(battery.chemical_power_mw(pc, prog.voltage_v, prog.resistance_ohm))


# ---------------------------------------------------------------------------- settings


@pytest.mark.parametrize("changes, field", [
    ({"lockstep": 1}, "lockstep"),
    ({"setpoint_timeout_s": 0.0}, "setpoint_timeout_s"),
    ({"real_time_factor": float("inf")}, "real_time_factor"),
    ({"republish_period_s": -1.0}, "republish_period_s"),
    ({"start_delay_s": -0.1}, "start_delay_s"),
    ({"timeout_policy": "retry"}, "timeout_policy"),
    ({"max_steps": -1}, "max_steps"),
    ({"max_steps": 2.0}, "max_steps"),
])
def test_bad_stepping_settings_are_rejected_naming_the_field(changes: dict, field: str) -> None:
    with pytest.raises(ConfigError, match=rf"stepping\.{field}="):
        SteppingSettings(**changes)


def test_setpoint_of_the_wrong_architecture_is_a_problem() -> None:
    assert setpoint_problem(_setpoint(0, 1.0), "parallel") is None
    assert "architecture='series'" in setpoint_problem(_setpoint(0, 1.0, "series"), "parallel")


# ---------------------------------------------------------------------------- lockstep


def test_nothing_before_the_start_delay_then_state_zero(mission: Mission) -> None:
    stepper = PlantStepper(PredictionModelPlant(mission), LOCKSTEP, 100.0)
    assert stepper.tick(100.2) == [] and stepper.phase is Phase.STARTING
    assert stepper.receive(0, _setpoint(0, 1.0), 100.3) == []      # too early: not flown
    actions = stepper.tick(100.5)
    assert actions == [PublishState(PredictionModelPlant(mission).state)]
    assert stepper.phase is Phase.WAITING and stepper.states == [stepper.state]
    assert stepper.stats.steps == 0 and stepper.stats.ignored == 0


def test_lockstep_flies_each_step_at_once_with_its_setpoint(mission: Mission) -> None:
    stepper = _started(mission, LOCKSTEP)
    first = stepper.receive(0, _setpoint(0, 1.0), 0.6)
    second = stepper.receive(1, _setpoint(1, 0.5), 0.7)
    expected = _flown(mission, [_setpoint(0, 1.0), _setpoint(1, 0.5)]).state
    assert _published(second) == [expected] and stepper.state == expected
    assert _published(first)[0].battery_power_mw == _battery_power(mission, 1.0)
    assert [s.step for s in stepper.states] == [0, 1, 2]
    assert stepper.stats == dataclasses.replace(stepper.stats, steps=2, setpoints_applied=2,
                                                timeouts=0, rejected=0, held=0, idle=0)


def test_lockstep_republishes_the_state_waited_on(mission: Mission) -> None:
    stepper = _started(mission, LOCKSTEP)                           # state 0 out at 0.5
    assert stepper.tick(1.4) == []
    again = stepper.tick(1.5)
    assert again == [PublishState(stepper.state, republished=True)]
    assert stepper.tick(2.4) == [] and _published(stepper.tick(2.5)) == [stepper.state]
    assert len(stepper.states) == 1                                  # re-publications aside
    stepper.receive(0, _setpoint(0, 1.0), 2.7)                       # the period restarts
    assert stepper.tick(3.6) == [] and len(_published(stepper.tick(3.7))) == 1


@pytest.mark.parametrize("policy", ["hold_last", "battery_idle"])
def test_lockstep_timeout_applies_the_policy(mission: Mission, policy: str) -> None:
    stepper = _started(mission, dataclasses.replace(LOCKSTEP, timeout_policy=policy))
    stepper.receive(0, _setpoint(0, 1.0), 1.0)                       # step 1 starts at 1.0
    assert _published(stepper.tick(10.9)) == [stepper.states[-1]]    # a re-publication only
    actions = stepper.tick(11.0)
    assert any("no setpoint for step 1 within 10 s" in w for w in _warnings(actions))
    held = _setpoint(1, 1.0) if policy == "hold_last" else None
    assert _published(actions) == [_flown(mission, [_setpoint(0, 1.0), held]).state]
    held_count, idle_count = (1, 0) if policy == "hold_last" else (0, 1)
    assert (stepper.stats.timeouts, stepper.stats.held, stepper.stats.idle) == \
        (1, held_count, idle_count)
    assert stepper.stats.setpoints_applied == 1 and stepper.phase is Phase.WAITING


def test_hold_last_without_any_valid_setpoint_idles(mission: Mission) -> None:
    stepper = _started(mission, LOCKSTEP)
    actions = stepper.tick(0.5 + LOCKSTEP.setpoint_timeout_s)
    assert _published(actions) == [_flown(mission, [None]).state]    # the safe default
    assert (stepper.stats.timeouts, stepper.stats.held, stepper.stats.idle) == (1, 0, 1)


def test_a_new_timeout_takes_effect_while_waiting(mission: Mission) -> None:
    stepper = _started(mission, LOCKSTEP)
    stepper.settings = dataclasses.replace(LOCKSTEP, setpoint_timeout_s=2.0,
                                           timeout_policy="battery_idle")
    assert stepper.stats.timeouts == 0 and stepper.tick(2.4)[0].republished
    assert _published(stepper.tick(2.5)) == [_flown(mission, [None]).state]
    assert stepper.stats.timeouts == 1 and stepper.stats.idle == 1


# ---------------------------------------------------------------------------- setpoints


def test_stale_and_future_setpoints_are_ignored(mission: Mission) -> None:
    stepper = _started(mission, LOCKSTEP)
    stepper.receive(0, _setpoint(0, 1.0), 1.0)
    assert stepper.receive(0, _setpoint(0, 2.0), 1.1) == []          # stale: silently
    ahead = stepper.receive(5, _setpoint(5, 2.0), 1.2)
    assert _published(ahead) == [] and \
        _warnings(ahead) == ["setpoint for step 5 ignored: the plant is at step 1"]
    assert stepper.state.step == 1 and stepper.stats.ignored == 2
    # The same warning again within the throttle period is not repeated; later it is.
    assert stepper.receive(6, _setpoint(6, 2.0), 1.2 + 0.5 * WARN_THROTTLE_S) == []
    assert len(_warnings(stepper.receive(6, _setpoint(6, 2.0), 1.2 + WARN_THROTTLE_S))) == 1
    assert stepper.stats.ignored == 4 and stepper.stats.steps == 1


def test_rejected_setpoints_hold_the_last_valid_one(mission: Mission) -> None:
    stepper = _started(mission, LOCKSTEP)
    stepper.receive(0, _setpoint(0, 1.0), 1.0)
    decoded_bad = stepper.receive(1, None, 1.1,
                                  error="PowerSplitSetpoint.battery_output_power=nan: must be "
                                  "finite")
    assert "rejected (PowerSplitSetpoint.battery_output_power=nan" in _warnings(decoded_bad)[0]
    wrong = stepper.receive(2, _setpoint(2, 2.0, "series"), 1.2)
    assert _published(wrong)[0].step == 3
    held = _setpoint(0, 1.0)
    assert stepper.state == _flown(mission, [held, held, held]).state
    assert stepper.states[2].battery_power_mw == _battery_power(mission, 1.0)
    s = stepper.stats
    assert (s.rejected, s.held, s.idle, s.setpoints_applied, s.timeouts) == (2, 2, 0, 1, 0)


def test_a_rejected_first_setpoint_idles_the_battery(mission: Mission) -> None:
    stepper = _started(mission, LOCKSTEP)
    actions = stepper.receive(0, _setpoint(0, 1.0, "series"), 1.0)
    assert _published(actions) == [_flown(mission, [None]).state]
    assert (stepper.stats.rejected, stepper.stats.held, stepper.stats.idle) == (1, 0, 1)


# ---------------------------------------------------------------------------- free-running


def test_free_running_sim_time_follows_the_wall_clock(mission: Mission) -> None:
    stepper = _started(mission, FREE)                                 # state 0 at 0.0
    assert stepper.phase is Phase.RUNNING
    assert stepper.tick(0.25) == [PublishClock(0.25 * DELTA)]
    assert stepper.receive(0, _setpoint(0, 1.0), 0.3) == []           # flown at the step's end
    assert stepper.receive(0, _setpoint(0, 2.0), 0.4) == []           # answered already
    assert stepper.tick(0.9) == [PublishClock(pytest.approx(0.9 * DELTA))]
    actions = stepper.tick(1.0)
    assert _published(actions) == [_flown(mission, [_setpoint(0, 1.0)]).state]
    assert stepper.stats.setpoints_applied == 1 and stepper.stats.ignored == 1
    # No answer for step 1: the timeout policy (hold_last) flies it with step 0's setpoint.
    late = stepper.tick(2.0)
    assert any("by the end of the step" in w for w in _warnings(late))
    assert _published(late) == [_flown(mission, [_setpoint(0, 1.0)] * 2).state]
    assert (stepper.stats.timeouts, stepper.stats.held) == (1, 1)


def test_free_running_keeps_to_the_schedule_and_restarts_it_when_far_behind(
        mission: Mission) -> None:
    stepper = _started(mission, FREE)
    for k, now in enumerate((1.0, 2.5)):                             # step 1 flown 0.5 s late
        stepper.receive(k, _setpoint(k, 0.5), now - 0.1)
        assert _published(stepper.tick(now))[0].step == k + 1
    # The schedule is kept: step 2 started at 2.0 (not 2.5), so 0.75 s later sim time is 675 s.
    assert stepper.tick(2.75) == [PublishClock(pytest.approx(2 * DELTA + 0.75 * DELTA))]
    # Two steps' worth behind (step 2 was due at 3.0): fly it and restart the schedule from 5.0.
    assert _published(stepper.tick(5.0))[0].step == 3
    assert stepper.tick(5.5) == [PublishClock(pytest.approx(3 * DELTA + 0.5 * DELTA))]
    assert stepper.stats.steps == 3 and stepper.stats.timeouts == 1


# ---------------------------------------------------------------------------- the end


def test_max_steps_ends_the_flight_with_a_final_state(mission: Mission) -> None:
    stepper = _started(mission, dataclasses.replace(LOCKSTEP, max_steps=2))
    stepper.receive(0, _setpoint(0, 1.0), 1.0)
    actions = stepper.receive(1, _setpoint(1, 1.0), 2.0)
    final = _published(actions)[0]
    assert final.step == 2 and final.final and not stepper.plant.state.final
    assert stepper.phase is Phase.DONE and stepper.n_steps == 2
    assert any(isinstance(a, Log) and not a.warning and "flight over after 2 steps" in a.text
               for a in actions)
    assert stepper.tick(100.0) == [] and stepper.receive(2, _setpoint(2, 1.0), 100.0) == []
    assert stepper.summary()["steps"] == 2 and stepper.summary()["final"]


def test_whole_mission_and_summary_from_the_true_state(mission: Mission) -> None:
    noisy = make_plant(mission, PlantSettings(mass_noise_std_kg=5.0, seed=3))
    stepper = PlantStepper(noisy, dataclasses.replace(FREE, timeout_policy="battery_idle"), 0.0)
    stepper.tick(0.0)
    now = 0.0
    while stepper.phase is not Phase.DONE:
        now += 1.0
        stepper.tick(now)                                            # nobody answers
    assert [s.step for s in stepper.states] == list(range(mission.n_steps + 1))
    assert stepper.state.final and stepper.stats.idle == stepper.stats.timeouts == 12
    reference = _flown(mission, [None] * mission.n_steps).state
    summary = stepper.summary()
    assert summary["final_mass_kg"] == reference.mass_kg != stepper.state.mass_kg
    assert summary["fuel_burnt_kg"] == pytest.approx(
        mission.scenario.aircraft.initial_mass_kg - reference.mass_kg, rel=1e-12)
