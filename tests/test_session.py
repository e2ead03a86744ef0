"""MpcSession (hybrid_em.session), without ROS: one solve per step, a new flight on a lower step,
refused states holding the last valid plan, and settings applied before the next solve."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hybrid_em.mission import Mission
from hybrid_em.mpc import MpcSettings, ShrinkingHorizonMPC
from hybrid_em.params import load_scenario
from hybrid_em.plant import PredictionModelPlant
from hybrid_em.result import PlanSource, SolverStatus
from hybrid_em.session import MpcSession

DELTA = 300.0  # 12 steps: each solve is fast


@pytest.fixture(scope="module")
def mission() -> Mission:
    return Mission(load_scenario("paper", sample_interval_s=DELTA))


class CountingMPC(ShrinkingHorizonMPC):
    """The MPC, counting its solves (what the session must not repeat)."""

    calls = 0

    def step(self, k, mass_kg, energy_mj):  # type: ignore[no-untyped-def]  # noqa: ANN001, ANN201
        self.calls += 1
        return super().step(k, mass_kg, energy_mj)


def _session(mission: Mission, settings: MpcSettings | None = None) -> MpcSession:
    return MpcSession(CountingMPC(mission, settings))


def test_same_step_again_gets_the_same_answer_without_a_solve(mission: Mission) -> None:
    session = _session(mission)
    s0 = PredictionModelPlant(mission).reset()
    first = session.handle(0, s0.mass_kg, s0.energy_mj, "parallel")
    assert first.solved and not first.repeated and first.source is PlanSource.SOLVER
    assert first.status in (SolverStatus.OPTIMAL, SolverStatus.TRIVIAL)
    assert first.setpoint is not None and first.reason == ""
    again = session.handle(0, s0.mass_kg + 5.0, s0.energy_mj, "parallel")
    assert again.repeated and again.setpoint == first.setpoint and again.plan is first.plan
    assert session.mpc.calls == 1 and session.solves == 1  # type: ignore[attr-defined]


def test_the_answer_is_the_mpcs(mission: Mission) -> None:
    s0 = PredictionModelPlant(mission).reset()
    answer = _session(mission).handle(0, s0.mass_kg, s0.energy_mj)
    reference = ShrinkingHorizonMPC(mission).step(0, s0.mass_kg, s0.energy_mj)
    assert answer.setpoint == reference.setpoint
    np.testing.assert_array_equal(answer.plan.battery_power_mw, reference.result.battery_power_mw)


def test_a_lower_step_starts_a_new_flight(mission: Mission) -> None:
    session = _session(mission)
    plant = PredictionModelPlant(mission)
    s0 = plant.reset()
    a0 = session.handle(0, s0.mass_kg, s0.energy_mj)
    s1 = plant.advance(a0.setpoint)
    session.handle(1, s1.mass_kg, s1.energy_mj)
    assert session.mpc.has_warm_state and session.last_step == 1
    restart = session.handle(0, s0.mass_kg, s0.energy_mj)
    assert restart.solved and not restart.repeated and session.last_step == 0
    assert session.solves == 3
    # Solved from scratch, as a fresh controller would (the old plan is not held either).
    fresh = ShrinkingHorizonMPC(mission).step(0, s0.mass_kg, s0.energy_mj)
    assert restart.setpoint == fresh.setpoint
    # A refused state follows the same rules: its answered step again is that answer, ...
    assert session.refuse(0, "bad field") == dataclasses.replace(restart, repeated=True)
    # ... a lower step than the last answered is a new flight, with no plan to hold.
    later = plant.advance(session.handle(1, s1.mass_kg, s1.energy_mj).setpoint)
    assert session.handle(later.step, later.mass_kg, later.energy_mj).solved
    refused = session.refuse(0, "bad field")
    assert refused.source is PlanSource.NONE and session.last_step is None


def test_refused_state_holds_the_last_plan_and_a_later_valid_one_is_solved(
        mission: Mission) -> None:
    session = _session(mission)
    plant = PredictionModelPlant(mission)
    s0 = plant.reset()
    a0 = session.handle(0, s0.mass_kg, s0.energy_mj)
    s1 = plant.advance(a0.setpoint)

    bad = session.handle(1, math.nan, s1.energy_mj)
    assert not bad.solved and bad.source is PlanSource.HELD and bad.status is SolverStatus.ERROR
    assert "mass_kg=nan" in bad.message and "finite" in bad.message
    assert "holding the last valid plan" in bad.reason
    # The held setpoint is the last plan's element for step 1.
    assert bad.setpoint is not None and bad.setpoint.step == 1
    assert bad.setpoint.battery_power_mw == pytest.approx(a0.plan.battery_power_mw[1])
    assert bad.setpoint.fuel_rate_kg_s == pytest.approx(a0.plan.fuel_rate_kg_s[1])
    np.testing.assert_array_equal(bad.plan.battery_power_mw, a0.plan.battery_power_mw[1:])
    # A re-sent copy is the same refusal, not a second one.
    copy = session.handle(1, math.nan, s1.energy_mj)
    assert copy.repeated and copy.setpoint == bad.setpoint and session.rejections == 1
    # The refused step is not answered: a valid state for it is solved.
    good = session.handle(1, s1.mass_kg, s1.energy_mj)
    assert good.solved and good.source is PlanSource.SOLVER and not good.repeated
    assert session.solves == 2 and session.last_step == 1


def test_refused_without_a_plan_sends_nothing(mission: Mission) -> None:
    session = _session(mission)
    s0 = PredictionModelPlant(mission).reset()
    answer = session.handle(0, s0.mass_kg, math.inf)
    assert answer.setpoint is None and answer.plan is None and answer.source is PlanSource.NONE
    assert "no valid plan" in answer.reason and "energy_mj=inf" in answer.message


def test_wrong_architecture_and_step_range_are_refused(mission: Mission) -> None:
    session = _session(mission)
    plant = PredictionModelPlant(mission)
    s0 = plant.reset()
    wrong = session.handle(0, s0.mass_kg, s0.energy_mj, "series")
    assert not wrong.solved and "architecture='series'" in wrong.message
    assert session.mpc.calls == 0  # type: ignore[attr-defined]
    a0 = session.handle(0, s0.mass_kg, s0.energy_mj, "parallel")
    n = mission.n_steps
    beyond = session.handle(n, s0.mass_kg, s0.energy_mj)
    assert not beyond.solved and f"step={n}" in beyond.message
    assert beyond.setpoint is None  # the plan does not reach that step
    # Not answered, so the flight goes on (no reset): step 1 is solved warm.
    s1 = plant.advance(a0.setpoint)
    assert session.last_step == 0
    a1 = session.handle(1, s1.mass_kg, s1.energy_mj)
    assert a1.solved and session.last_step == 1


def test_a_failing_solve_holds_the_plan(mission: Mission, monkeypatch) -> None:  # noqa: ANN001
    session = _session(mission)
    plant = PredictionModelPlant(mission)
    s0 = plant.reset()
    a0 = session.handle(0, s0.mass_kg, s0.energy_mj)
    s1 = plant.advance(a0.setpoint)

    def boom(*_args: object) -> None:
        raise RuntimeError("solver crashed")

    monkeypatch.setattr(session.mpc, "step", boom)
    answer = session.handle(1, s1.mass_kg, s1.energy_mj)
    assert answer.source is PlanSource.HELD and "RuntimeError: solver crashed" in answer.message
    assert answer.setpoint.battery_power_mw == pytest.approx(a0.plan.battery_power_mw[1])


def test_new_settings_apply_from_the_next_solve(mission: Mission) -> None:
    session = _session(mission)
    s0 = PredictionModelPlant(mission).reset()
    session.update_settings(dataclasses.replace(MpcSettings(), solver="oracle"))
    assert session.mpc.settings.solver == "admm"  # not yet
    answer = session.handle(0, s0.mass_kg, s0.energy_mj)
    assert session.mpc.settings.solver == "oracle"
    assert answer.decision.primary.solver.startswith("oracle")
