"""An MPC control session: the rules an energy manager answers measured states by (ROS-free).

:class:`MpcSession` wraps :class:`ShrinkingHorizonMPC` for a stream of measured states in which
a step may come more than once (a plant in lockstep re-sends while it waits) and a new flight
starts at a lower step:

- one solve per step: the same step again gets the same answer, without a new solve;
- a step below the last one answered, or another ``flight_id``, is a new flight: the controller
  is reset;
- a state that cannot be used is refused with a reason naming the field, before any solve: one
  of another mission (architecture, n_systems, step range, its time against the sample
  interval, the scenario fingerprint: :class:`hybrid_em.plant.consistency.MissionIdentity`), an
  implausible one (:func:`implausible_state`: a non-finite value, a mass outside [empty mass,
  maximum take-off mass], a fuel mass outside [0, fuel capacity], an energy outside
  [0, capacity]), or one whose solve raises. The last valid plan's element for that step is
  held, if there is one; a refused step is not answered, so a later valid state for it is
  solved;
- the output guard (:func:`hybrid_em.mpc.output_problem`): an answer's setpoint is finite and
  within the program's bounds, or it is the safe default (battery idle, status ERROR, source
  IDLE, the guard's reason), or nothing at all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from .estimation import Reported
from .mission import Mission
from .mpc import MpcDecision, MpcSettings, ShrinkingHorizonMPC, check_settings
from .plant.consistency import MissionIdentity, reason_key
from .result import PlanSource, SolveResult, SolverStatus
from .setpoint import Setpoint

if TYPE_CHECKING:
    import numpy as np

MASS_SENSOR_MARGIN = 0.005
"""Fraction of the maximum take-off mass a measured mass (and fuel mass) may lie above its
physical maximum: sensor noise on the take-off state, which sits on that maximum. The lower
limits (empty mass, empty tank, flat battery) have no margin: no flight reaches them."""


def implausible_state(mission: Mission, mass_kg: float, energy_mj: float,
                      fuel_mass_kg: float | None = None) -> str | None:
    """Why a measured state is physically implausible for the mission (the field and the rule),
    or None: mass within [empty, MTOW], fuel mass within [0, fuel capacity] (both with the
    sensor margin above), battery energy within [0, capacity]."""
    s = mission.scenario
    mtow = s.aircraft.initial_mass_kg
    fuel_capacity = s.aircraft.fuel_mass_kg
    empty = mtow - fuel_capacity
    margin = MASS_SENSOR_MARGIN * mtow
    capacity = s.battery.capacity_mj
    values = {"mass_kg": mass_kg, "energy_mj": energy_mj}
    if fuel_mass_kg is not None:
        values["fuel_mass_kg"] = fuel_mass_kg
    for key, value in values.items():
        if not math.isfinite(value):
            return f"{key}={value!r}: must be finite"
    if not empty <= mass_kg <= mtow + margin:
        return (f"mass_kg={mass_kg!r}: must lie within the empty mass {empty:g} kg and the "
                f"maximum take-off mass {mtow:g} kg (+{margin:g} kg for sensor noise)")
    if fuel_mass_kg is not None and not 0.0 <= fuel_mass_kg <= fuel_capacity + margin:
        return (f"fuel_mass_kg={fuel_mass_kg!r}: must lie within 0 and the fuel capacity "
                f"{fuel_capacity:g} kg (+{margin:g} kg for sensor noise)")
    if not 0.0 <= energy_mj <= capacity:
        return f"energy_mj={energy_mj!r}: must lie within 0 and the capacity {capacity:g} MJ"
    return None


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

    @property
    def kind(self) -> str:
        """What kind of answer this is, for throttling its log lines: a refusal by the field it
        names, else where its plan came from ('' for this step's own solve)."""
        if not self.solved:
            return "refused:" + reason_key(self.message)
        if self.decision is not None and self.decision.guard:
            return "guard:" + reason_key(self.decision.guard)
        if self.source is PlanSource.SOLVER:
            return ""
        return f"{self.source.label}:{self.status.label}"


class MpcSession:
    """Answers measured states step by step with a shrinking-horizon MPC."""

    def __init__(self, mpc: ShrinkingHorizonMPC) -> None:
        self.mpc = mpc
        self.identity = MissionIdentity.of(mpc.mission)
        """What a state must belong to."""
        self._flight_id: int | None = None
        """The flight of the last answer, when the states say (a new one resets)."""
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
        """New MPC settings, applied before the next solve (never in the middle of one);
        ConfigError naming the key if the mission rules them out."""
        check_settings(self.mpc.mission, settings)
        self._pending = settings

    def replace_mission(self, mission: Mission, old_steps: np.ndarray | None = None) -> None:
        """Plan on an amended mission (a new revision of the flight plan) from the next state
        on (ShrinkingHorizonMPC.replace_mission, ``old_steps`` from
        hybrid_em.retiming.step_correspondence); states of the old revision are refused from
        then on."""
        self.mpc.replace_mission(mission, old_steps)
        self.identity = MissionIdentity.of(mission)
        self._refused = None

    def reset(self) -> None:
        """A new flight: forget every answer and the controller's warm state."""
        self.mpc.reset()
        self._answer = self._refused = None

    def handle(self, step: int, mass_kg: float, energy_mj: float,
               architecture: str | None = None, *, fuel_mass_kg: float | None = None,
               n_systems: int | None = None, time_s: float | None = None,
               fingerprint: int | None = None, flight_id: int | None = None,
               reported: Reported | None = None, plan_id: str | None = None,
               plan_revision: int | None = None) -> Answer:
        """Answer the measured state at ``step`` (mass in kg, battery energy per system in MJ;
        what else the state says, when known: the plant's architecture, n_systems, its time,
        scenario fingerprint and flight, and what it reports of the step just flown, which
        the MPC's estimator fuses when it is on)."""
        if flight_id is not None:
            if self._flight_id is not None and flight_id != self._flight_id:
                self.reset()  # a restarted plant: a new flight, whatever its step
            self._flight_id = flight_id
        answered = self._answered(step)
        if answered is not None:
            return answered
        why = self.identity.state_mismatch(step, time_s, architecture, n_systems, fingerprint,
                                           plan_id, plan_revision) \
            or implausible_state(self.mpc.mission, mass_kg, energy_mj, fuel_mass_kg)
        if why is not None:
            return self.refuse(step, why)
        if self._pending is not None:
            self.mpc.settings, self._pending = self._pending, None
        try:
            decision = self.mpc.step(step, mass_kg, energy_mj) if reported is None \
                else self.mpc.step(step, mass_kg, energy_mj, reported)
        except ValueError as exc:  # ProgramError and ConfigError are ValueErrors
            return self.refuse(step, str(exc))
        except Exception as exc:  # noqa: BLE001 - a failing solve must not stop the answers
            return self.refuse(step, f"solve failed: {type(exc).__name__}: {exc}")
        self.solves += 1
        if decision.withheld:
            # Not even the safe default passes the output guard: nothing is published.
            return self.refuse(step, f"output guard: {decision.fallback_reason}")
        self._refused = None
        status = SolverStatus.ERROR if decision.guard else decision.primary.status
        message = f"output guard: {decision.guard}" if decision.guard \
            else decision.primary.message
        self._answer = Answer(step, decision.setpoint, decision.result, decision.source,
                              status, message, decision.fallback_reason, decision)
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
        held = None if plan is None else Setpoint.from_result(plan, step)
        if held is not None and not all(math.isfinite(getattr(held, f)) for f in _GUARDED):
            plan = None  # the output guard: never a non-finite setpoint
        if plan is None or held is None:
            answer = Answer(step, None, None, PlanSource.NONE, SolverStatus.ERROR, why,
                            "no valid plan to hold: no setpoint sent")
        else:
            answer = Answer(step, held, plan, PlanSource.HELD, SolverStatus.ERROR, why,
                            "holding the last valid plan")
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


_GUARDED = ("battery_power_mw", "battery_output_power_mw", "gas_turbine_power_mw",
            "motor_power_mw", "generator_power_mw", "fuel_rate_kg_s")
"""The setpoint fields published (drive_power_mw is not)."""


def _again(answer: Answer) -> Answer:
    return answer if answer.repeated else replace(answer, repeated=True)
