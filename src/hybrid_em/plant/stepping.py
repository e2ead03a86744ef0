"""The stepping policy of a plant flown against a controller in wall time (ROS-free).

:class:`PlantStepper` decides when the plant flies a step and with what; it never reads a clock:
every call takes ``now`` (wall seconds, any origin, non-decreasing) and returns the
:data:`Action`\\ s its caller (the ``plant_sim`` node, or a test) must carry out, in order.

- **start**: nothing happens until ``start_delay_s`` has passed (subscribers can match); then
  state 0 goes out.
- **lockstep**: state k is out; the setpoint of step k flies the step at once and state k+1 goes
  out. While waiting, state k is re-published every ``republish_period_s`` (a controller that
  joins late still gets it). After ``setpoint_timeout_s`` without an answer the timeout policy
  flies the step: 'hold_last' with the last valid setpoint, 'battery_idle' with none.
- **free-running**: sim time follows wall time at ``real_time_factor`` (a clock action every
  call in between); at the end of each step it is flown with the setpoint received for it, or
  as the timeout policy says. Steps keep to the wall schedule; one more than a step behind (a
  slow machine), the schedule restarts from now.
- **setpoints**: one for another step, or another flight (its ``flight_id``), is ignored (one
  for a later step with a warning); the first one for the current step answers it. A rejected
  one (the decoder's error, or the wrong architecture) holds the last valid setpoint, and with
  none yet the battery idles (the safe default). One planned for another mission (its
  architecture, sample interval or scenario fingerprint differ: :mod:`.consistency`) is an
  error, logged and counted (``mismatched``), and the step is flown by the safe default.
- **safe default**: a held setpoint (after a rejection or a timeout) that would take the battery
  below E_low (or above E_up) is not flown: the battery idles, the gas turbine alone carries the
  step (counted as ``safe_default``). The physics itself never lets the energy leave
  [0, capacity] (:mod:`.inputs`).
- **end**: the state after the mission's last step, or after ``max_steps``, is final; then the
  stepper does nothing more.

Warnings that could repeat every step are throttled: one per kind per WARN_THROTTLE_S, a
rejection's kind being the field its reason names (a second kind is logged at once).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, Literal

from ..params import ConfigError
from ..setpoint import Setpoint
from ..throttle import Throttle
from .consistency import MissionIdentity, new_flight_id, reason_key
from .inputs import step_inputs
from .limits import TOL_MJ
from .state import Plant, PlantState

if TYPE_CHECKING:
    from ..mission import Mission

TimeoutPolicy = Literal["hold_last", "battery_idle"]
TIMEOUT_POLICIES = ("hold_last", "battery_idle")
#: A warning of one kind is emitted at most once per this many wall seconds.
WARN_THROTTLE_S = 2.0


@dataclass(frozen=True)
class SteppingSettings:
    """When the plant steps and what it flies a step with when no valid setpoint came."""

    lockstep: bool = True
    """Wait for each step's setpoint (True), or let sim time run at real_time_factor."""
    setpoint_timeout_s: float = 10.0
    """Lockstep: wall time to wait for a step's setpoint before the timeout policy (s)."""
    timeout_policy: TimeoutPolicy = "hold_last"
    """No setpoint in time: 'hold_last' (the last valid one) or 'battery_idle' (none)."""
    real_time_factor: float = 60.0
    """Free-running: sim seconds per wall second."""
    republish_period_s: float = 1.0
    """Lockstep: wall time between re-publications of the state waited on (s)."""
    start_delay_s: float = 1.0
    """Wall time before state 0 (s)."""
    max_steps: int = 0
    """Steps to fly: 0 for the whole mission; fewer end it early."""

    def __post_init__(self) -> None:
        def bad(key: str, rule: str) -> None:
            raise ConfigError(f"stepping.{key}={getattr(self, key)!r}: {rule}")

        if not isinstance(self.lockstep, bool):
            bad("lockstep", "must be true or false")
        for key in ("setpoint_timeout_s", "real_time_factor", "republish_period_s",
                    "start_delay_s"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                bad(key, "must be a finite number")
            if value < 0.0 or (value == 0.0 and key != "start_delay_s"):
                bad(key, "must be >= 0" if key == "start_delay_s" else "must be > 0")
        if self.timeout_policy not in TIMEOUT_POLICIES:
            bad("timeout_policy", f"must be one of {list(TIMEOUT_POLICIES)}")
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, int) \
                or self.max_steps < 0:
            bad("max_steps", "must be an integer >= 0")


class Phase(enum.Enum):
    """Where the stepper is."""

    STARTING = "starting"
    """Waiting out start_delay_s; nothing published yet."""
    WAITING = "waiting"
    """Lockstep: state k published, waiting for its setpoint."""
    RUNNING = "running"
    """Free-running: sim time advancing."""
    DONE = "done"
    """The final state is out; no more stepping."""


@dataclass(frozen=True)
class FlightStats:
    """Counters of a flight, for the summary and for tests."""

    steps: int = 0
    setpoints_applied: int = 0
    """Valid setpoints that answered their step."""
    timeouts: int = 0
    rejected: int = 0
    held: int = 0
    """Steps flown with a held (last valid) setpoint after a rejection or a timeout."""
    idle: int = 0
    """Steps flown with no battery power (no valid setpoint yet, or the battery_idle policy)."""
    ignored: int = 0
    """Setpoints for another step than the current one, for a step already answered, or for
    another flight."""
    mismatched: int = 0
    """Setpoints planned for another mission (architecture, sample interval, fingerprint)."""
    safe_default: int = 0
    """Steps whose held setpoint would have crossed E_low (or E_up): flown battery idle."""


@dataclass(frozen=True)
class PublishState:
    """Publish /clock at the state's sim time, then the state (stamped with that time)."""

    state: PlantState
    republished: bool = False
    """The state waited on, again (already published once)."""


@dataclass(frozen=True)
class PublishClock:
    """Publish /clock at this sim time (free-running, between states)."""

    time_s: float


@dataclass(frozen=True)
class Log:
    """Log a line."""

    text: str
    warning: bool = True
    """A warning; otherwise information."""
    error: bool = False
    """An error (a mismatched mission): logged as such whatever ``warning`` says."""


@dataclass(frozen=True)
class SetpointOrigin:
    """What a setpoint says about the mission it was planned for (PowerSplitSetpoint's fields)."""

    sample_interval_s: float
    scenario_fingerprint: int
    flight_id: int
    plan_id: str | None = None
    """The flight plan it was planned on (None or '': not given, not checked)."""
    plan_revision: int | None = None
    """The revision of that plan (None: not given, not checked)."""


Action = PublishState | PublishClock | Log


def setpoint_problem(setpoint: Setpoint, architecture: str) -> str | None:
    """Why a decoded setpoint cannot be flown by a plant of ``architecture``, or None."""
    if setpoint.architecture != architecture:
        return f"architecture={setpoint.architecture!r}: must be the plant's ({architecture!r})"
    return None


class PlantStepper:
    """The stepping policy (see the module docstring) around a plant; ``now`` in wall seconds."""

    def __init__(self, plant: Plant, settings: SteppingSettings, now: float,
                 flight_id: int | None = None) -> None:
        self.plant = plant
        self.identity = MissionIdentity.of(plant.mission)
        """What a setpoint must have been planned for."""
        self.flight_id = new_flight_id() if flight_id is None else flight_id
        """Marks this flight's states (a restarted plant starts a new flight with a new id)."""
        self.settings = settings
        """May be replaced while flying (the timeout, policy and re-publication period take
        effect at the next call; the other fields are read once, here)."""
        n = plant.mission.n_steps
        self.n_steps = settings.max_steps if 0 < settings.max_steps < n else n
        """Steps flown before the final state."""
        self.phase = Phase.STARTING
        self.stats = FlightStats()
        self.state: PlantState = plant.state
        """The state the current step started from (the last one published)."""
        self.states: list[PlantState] = []
        """Every state published once (not the re-publications), in order."""
        self._wall_per_step = plant.mission.delta / settings.real_time_factor
        self._pending_mission: Mission | None = None
        """An amended mission to fly from the next step boundary on."""
        self._last_valid: Setpoint | None = None
        self._answered = False
        """Free-running: the current step has its answer (``_answer``, None: idle)."""
        self._answer: Setpoint | None = None
        self._created_at = self._step_started_at = self._published_at = now
        self._flight_started_at = now
        self._throttle = Throttle(WARN_THROTTLE_S)

    # ------------------------------------------------------------------ inputs

    def tick(self, now: float) -> list[Action]:
        """Time has passed: start, re-publish, time out or fly a free-running step."""
        out: list[Action] = []
        cfg = self.settings
        if self.phase is Phase.STARTING:
            if now - self._created_at >= cfg.start_delay_s:
                self._flight_started_at = now
                self.phase = Phase.WAITING if cfg.lockstep else Phase.RUNNING
                self._begin_step(now, out)
        elif self.phase is Phase.WAITING:
            if now - self._step_started_at >= cfg.setpoint_timeout_s:
                self._count(timeouts=1)
                self._warn("timeout", f"no setpoint for step {self.state.step} within "
                           f"{cfg.setpoint_timeout_s:g} s: {cfg.timeout_policy}", now, out)
                self._fly(self._fallback(), now, out)
            elif now - self._published_at >= cfg.republish_period_s:
                self._published_at = now
                out.append(PublishState(self.state, republished=True))
        elif self.phase is Phase.RUNNING:
            self._run_free(now, out)
        return out

    def receive(self, step: int, setpoint: Setpoint | None, now: float,
                error: str | None = None, origin: SetpointOrigin | None = None
                ) -> list[Action]:
        """A setpoint for ``step`` arrived: decoded (``setpoint``), or refused by the decoder
        (``error`` says why; ``setpoint`` is then None). ``origin``: the mission it says it was
        planned for (None: not known, not checked; the plant_sim node always gives it)."""
        out: list[Action] = []
        if self.phase not in (Phase.WAITING, Phase.RUNNING):
            return out
        k = self.state.step
        if origin is not None and origin.flight_id != self.flight_id:
            self._count(ignored=1)
            self._warn("flight", f"setpoint for step {step} ignored: flight_id="
                       f"{origin.flight_id:#010x} is not this flight's ({self.flight_id:#010x})",
                       now, out)
            return out
        if step != k or self._answered:
            self._count(ignored=1)
            if step > k:
                self._warn("ahead", f"setpoint for step {step} ignored: the plant is at step "
                           f"{k}", now, out)
            return out  # an older step's (already flown), or this step is answered already
        if error is None and setpoint is not None:
            error = setpoint_problem(setpoint, self.identity.architecture)
        elif error is None:
            error = "no setpoint decoded"
        mismatch = None
        if error is None and origin is not None and setpoint is not None:
            mismatch = self.identity.setpoint_mismatch(
                setpoint.architecture, origin.sample_interval_s, origin.scenario_fingerprint,
                origin.plan_id, origin.plan_revision)
        if error is not None:
            self._count(rejected=1)
            self._warn("rejected:" + reason_key(error), f"setpoint for step {k} rejected "
                       f"({error}); holding the last valid setpoint", now, out)
            setpoint = self._held()
        elif mismatch is not None:
            self._count(mismatched=1, idle=1)
            self._warn("mismatch:" + reason_key(mismatch), f"setpoint for step {k} planned for "
                       f"another mission ({mismatch}); step flown battery idle", now, out,
                       error=True)
            setpoint = None
        else:
            self._last_valid = setpoint
            self._count(setpoints_applied=1)
        if self.phase is Phase.WAITING:
            self._fly(setpoint, now, out)
        else:
            self._answered, self._answer = True, setpoint
        return out

    # ------------------------------------------------------------------ results

    def summary(self) -> dict[str, Any]:
        """The flight so far: steps, fuel, battery energy (from the true state), counters."""
        true = self.plant.true_state
        initial = self.plant.mission.scenario.aircraft.initial_mass_kg
        s = self.stats
        return {
            "steps": s.steps, "time_s": true.time_s, "final": self.state.final,
            "fuel_burnt_kg": initial - true.mass_kg, "final_mass_kg": true.mass_kg,
            "final_energy_mj": true.energy_mj, "setpoints_applied": s.setpoints_applied,
            "timeouts": s.timeouts, "rejected": s.rejected, "held": s.held, "idle": s.idle,
            "ignored": s.ignored, "mismatched": s.mismatched, "safe_default": s.safe_default,
            "limited_steps": true.limited_steps, "excursion_steps": true.excursion_steps,
            "flight_id": self.flight_id,
        }

    # ------------------------------------------------------------------ policy

    def _run_free(self, now: float, out: list[Action]) -> None:
        """Sim time follows the wall clock; fly the step when its time is up."""
        per_step = self._wall_per_step
        elapsed = now - self._step_started_at
        if elapsed < per_step:
            out.append(PublishClock(self.state.time_s + self.plant.mission.delta
                                    * elapsed / per_step))
            return
        if self._answered:
            setpoint = self._answer
        else:
            self._count(timeouts=1)
            self._warn("timeout", f"no setpoint for step {self.state.step} by the end of the "
                       f"step: {self.settings.timeout_policy}", now, out)
            setpoint = self._fallback()
        # Keep to the schedule; if far behind (a slow machine), restart it from now.
        start = self._step_started_at + per_step
        self._fly(setpoint, start if now - start < per_step else now, out)

    def _held(self) -> Setpoint | None:
        """The last valid setpoint, counted as held (None: the battery idles); the safe default
        instead if it would take the battery energy across E_low (or E_up)."""
        held = self._last_valid
        if held is None:
            self._count(idle=1)
            return None
        if self._crosses_energy_bounds(held):
            self._count(safe_default=1, idle=1)
            return None
        self._count(held=1)
        return held

    def _crosses_energy_bounds(self, setpoint: Setpoint) -> bool:
        """Whether flying ``setpoint`` over the current step would take the (true) battery
        energy below E_low while discharging, or above E_up while charging."""
        mission = self.plant.mission
        true = self.plant.true_state
        pb = step_inputs(mission, true, replace(setpoint, step=true.step)).battery_power_mw
        after = true.energy_mj - mission.delta * pb
        lo, up = mission.scenario.battery.energy_bounds_mj
        return (pb > 0.0 and after < lo - TOL_MJ) or (pb < 0.0 and after > up + TOL_MJ)

    def _fallback(self) -> Setpoint | None:
        """What the timeout policy flies a step with."""
        if self.settings.timeout_policy == "hold_last":
            return self._held()
        self._count(idle=1)
        return None

    def switch_mission(self, mission: Mission) -> None:
        """Fly ``mission`` (an amended revision of the plan, same sample interval) from the
        next step boundary on: the current step, whose state went out on the old revision, is
        flown and answered on it; before the first state, at once (ValueError when the sample
        interval differs)."""
        if mission.delta != self.plant.mission.delta:
            raise ValueError(f"sample_interval_s={mission.delta!r}: must be the plant's "
                             f"({self.plant.mission.delta!r})")
        if self.phase is Phase.STARTING:
            self._switch(mission)
        else:
            self._pending_mission = mission

    def pending_plan(self) -> Any:
        """The flight plan flown from the next step boundary on (FlightPlan)."""
        mission = self._pending_mission or self.plant.mission
        return mission.scenario.flight_plan

    def _switch(self, mission: Mission) -> None:
        from .switching import switch_mission

        switch_mission(self.plant, mission)
        self.identity = MissionIdentity.of(mission)
        n, limit = mission.n_steps, self.settings.max_steps
        self.n_steps = limit if 0 < limit < n else n
        self._pending_mission = None

    def _fly(self, setpoint: Setpoint | None, now: float, out: list[Action]) -> None:
        """Fly the current step with ``setpoint`` and publish the next state."""
        if setpoint is not None:
            # The step flown is the plant's; a held setpoint keeps its powers only.
            setpoint = replace(setpoint, step=self.state.step)
        self.plant.advance(setpoint)
        if self._pending_mission is not None:
            self._switch(self._pending_mission)
        self._count(steps=1)
        self._begin_step(now, out)

    def _begin_step(self, now: float, out: list[Action]) -> None:
        """Publish the plant's current state as the start of a step (or the end of the flight)."""
        state = self.plant.state
        if state.step >= self.n_steps and not state.final:
            state = replace(state, final=True)
        self.state = state
        self.states.append(state)
        self._answered, self._answer = False, None
        self._step_started_at = self._published_at = now
        out.append(PublishState(state))
        if state.final:
            self.phase = Phase.DONE
            s = self.summary()
            out.append(Log(
                f"flight over after {s['steps']} steps ({s['time_s']:g} s sim, "
                f"{now - self._flight_started_at:.2f} s wall): fuel burnt "
                f"{s['fuel_burnt_kg']:.3f} kg, final mass {s['final_mass_kg']:.3f} kg, battery "
                f"{s['final_energy_mj']:.3f} MJ per system; setpoints {s['setpoints_applied']}, "
                f"timeouts {s['timeouts']}, rejected {s['rejected']}, held {s['held']}, idle "
                f"{s['idle']}, ignored {s['ignored']}, mismatched {s['mismatched']}, safe default "
                f"{s['safe_default']}; steps with a physical limit {s['limited_steps']}, beyond "
                f"the controller's bounds {s['excursion_steps']}", warning=False))

    def _count(self, **increments: int) -> None:
        self.stats = replace(self.stats, **{k: getattr(self.stats, k) + v
                                            for k, v in increments.items()})

    def _warn(self, kind: str, text: str, now: float, out: list[Action],
              error: bool = False) -> None:
        suffix = self._throttle.allow(kind, now)
        if suffix is not None:
            out.append(Log(text + suffix, error=error))
