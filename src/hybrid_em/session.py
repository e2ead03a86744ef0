"""An MPC control session: the rules an energy manager answers measured states by (ROS-free).

:class:`MpcSession` wraps :class:`ShrinkingHorizonMPC` for a stream of measured states in which
a step may come more than once (a plant in lockstep re-sends while it waits) and a new flight
starts at a lower step:

- one solve per step: the same step again gets the same answer, without a new solve;
- a step below the last one answered is a new flight: the controller is reset;
- a state that cannot be used (the wrong architecture, a step outside the mission, a non-finite
  value, or a solve that raises) is refused with a reason, and the last valid plan's element for
  that step is held, if there is one; a refused step is not answered, so a later valid state
  for it is solved.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from .mpc import MpcDecision, MpcSettings, ShrinkingHorizonMPC
from .result import PlanSource, SolveResult, SolverStatus
from .setpoint import Setpoint


@dataclass(frozen=True)
class Answer:
    """What the session answers a measured state with."""

    step: int
    setpoint: Setpoint | None
    """What to apply at this step (None: nothing; the plant's own safe default applies)."""
    plan: SolveResult | None
    """The plan the setpoint is the first element of."""
    source: PlanSource
    status: SolverStatus
    """The primary solve's status; ERROR for a refused state."""
    message: str
    """The primary solver's message, or why the state was refused."""
    reason: str = ""
    """Why the plan is not this step's solve ('' when it is)."""
    decision: MpcDecision | None = None
    """The controller's decision (None for a refused state)."""
    repeated: bool = False
    """An answer already given for this step (the same state again, or a refused step's copy):
    no new solve, nothing new to report."""

    @property
    def solved(self) -> bool:
        """Whether this step was solved (not refused)."""
        return self.decision is not None


class MpcSession:
    """Answers measured states step by step with a shrinking-horizon MPC."""

    def __init__(self, mpc: ShrinkingHorizonMPC) -> None:
        self.mpc = mpc
        self.solves = 0
        self.rejections = 0
        self._answer: Answer | None = None
        """The last step answered (solved)."""
        self._refused: Answer | None = None
        """The last refused state's answer, so that re-sent copies are not reported again."""
        self._pending: MpcSettings | None = None

    @property
    def architecture(self) -> str:
        return self.mpc.mission.scenario.architecture

    @property
    def last_step(self) -> int | None:
        """The last step answered, or None."""
        return None if self._answer is None else self._answer.step

    def update_settings(self, settings: MpcSettings) -> None:
        """New MPC settings, applied before the next solve (never in the middle of one)."""
        self._pending = settings

    def reset(self) -> None:
        """A new flight: forget every answer and the controller's warm state."""
        self.mpc.reset()
        self._answer = self._refused = None

    def handle(self, step: int, mass_kg: float, energy_mj: float,
               architecture: str | None = None) -> Answer:
        """Answer the measured state at ``step`` (mass in kg, battery energy per system in MJ,
        the plant's architecture if known)."""
        answered = self._answered(step)
        if answered is not None:
            return answered
        if architecture is not None and architecture != self.architecture:
            return self.refuse(step, f"architecture={architecture!r}: this energy manager plans "
                                     f"for {self.architecture!r}")
        if self._pending is not None:
            self.mpc.settings, self._pending = self._pending, None
        try:
            # The MPC checks the values (finite) and Mission.program_at the step range.
            decision = self.mpc.step(step, mass_kg, energy_mj)
        except ValueError as exc:  # ProgramError and ConfigError are ValueErrors
            return self.refuse(step, str(exc))
        except Exception as exc:  # noqa: BLE001 - a failing solve must not stop the answers
            return self.refuse(step, f"solve failed: {type(exc).__name__}: {exc}")
        self.solves += 1
        self._refused = None
        self._answer = Answer(step, decision.setpoint, decision.result, decision.source,
                              decision.primary.status, decision.primary.message,
                              decision.fallback_reason, decision)
        return self._answer

    def refuse(self, step: int, why: str) -> Answer:
        """Refuse the state at ``step`` for the reason ``why`` (a message naming the field and
        the rule): hold the last valid plan's element for that step, if there is one."""
        answered = self._answered(step)
        if answered is not None:
            return answered
        if self._refused is not None and self._refused.step == step:
            return _again(self._refused)  # a re-sent copy: reported once
        self.rejections += 1
        plan = self.mpc.plan_for(step)
        if plan is None:
            answer = Answer(step, None, None, PlanSource.NONE, SolverStatus.ERROR, why,
                            "no valid plan to hold: no setpoint sent")
        else:
            answer = Answer(step, Setpoint.from_result(plan, step), plan, PlanSource.HELD,
                            SolverStatus.ERROR, why, "holding the last valid plan")
        self._refused = answer
        return answer

    def _answered(self, step: int) -> Answer | None:
        """The answer already given for ``step``, if any; a lower step resets (a new flight)."""
        if self._answer is not None:
            if step == self._answer.step:
                return _again(self._answer)
            if step < self._answer.step:
                self.reset()
        return None


def _again(answer: Answer) -> Answer:
    return answer if answer.repeated else replace(answer, repeated=True)
