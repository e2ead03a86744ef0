"""What a plant and an energy manager check to be flying the same mission.

- :func:`scenario_fingerprint`: a short hash of every number that defines a mission (the
  scenario without its name, the flight plan's id and amendments, hence its revision,
  included); both ends compute it, each setpoint carries the planner's and each state the
  plant's.
- :class:`MissionIdentity`: the facts a message is checked against (architecture, n_systems,
  delta, steps, fingerprint, the flight plan's id and revision);
  :meth:`~MissionIdentity.setpoint_mismatch` and :meth:`~MissionIdentity.state_mismatch` say
  what does not match, naming the field.
- ``flight_id``: a plant marks each flight it starts (:func:`new_flight_id`), so that a bag shows
  where a restarted plant began a new one.
- :func:`reason_key`: the kind of a rejection (the field it names), by which the warnings are
  throttled (:class:`hybrid_em.throttle.Throttle`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
import secrets
from dataclasses import dataclass

from ..mission import Mission
from ..params import Scenario

#: Relative tolerance on the sample interval and on a state's time.
TIME_RTOL = 1e-9


def scenario_fingerprint(scenario: Scenario) -> int:
    """A nonzero 32-bit hash of the scenario's defining numbers (all but its name, with the
    flight plan's id and revision): equal for two scenarios that define the same mission on the
    same revision of its plan, different (but for a 1 in 4e9 chance) else."""
    data = dataclasses.asdict(scenario)
    data.pop("name", None)
    text = json.dumps(data, sort_keys=True, default=repr)
    value = int.from_bytes(hashlib.sha256(text.encode()).digest()[:4], "big")
    return value or 1  # 0 means "not given" in a message


def new_flight_id() -> int:
    """A random nonzero 32-bit flight identifier."""
    return secrets.randbits(32) or 1


@dataclass(frozen=True)
class MissionIdentity:
    """The facts that make two nodes' missions the same one."""

    architecture: str
    n_systems: int
    sample_interval_s: float
    n_steps: int
    fingerprint: int
    plan_id: str = ""
    """The flight plan's id ('' not known)."""
    plan_revision: int = 0
    """The revision of the flight plan (0 as filed)."""

    @classmethod
    def of(cls, mission: Mission) -> MissionIdentity:
        s = mission.scenario
        return cls(s.architecture, s.aircraft.n_systems, s.sample_interval_s, mission.n_steps,
                   scenario_fingerprint(s), s.flight_plan.plan_id, s.flight_plan.revision)

    def revision_mismatch(self, plan_id: str | None, plan_revision: int | None) -> str | None:
        """Why a message's flight plan is not this one's (its id, then its revision), or None;
        a field given as None (an id as '') is not known and not checked."""
        if plan_id and self.plan_id and plan_id != self.plan_id:
            return f"plan_id={plan_id!r}: must be {self.plan_id!r}"
        if plan_revision is not None and plan_revision != self.plan_revision:
            older = "an older" if plan_revision < self.plan_revision else "a newer"
            return (f"plan_revision={plan_revision}: must be {self.plan_revision} "
                    f"(planned on {older} revision of flight plan {self.plan_id!r})")
        return None

    def setpoint_mismatch(self, architecture: str, sample_interval_s: float,
                          fingerprint: int, plan_id: str | None = None,
                          plan_revision: int | None = None) -> str | None:
        """Why a setpoint was not planned for this mission (the field and the rule), or None;
        ``plan_id``/``plan_revision`` are checked when given."""
        why = self.revision_mismatch(plan_id, plan_revision)
        if why is not None:
            return why
        if architecture != self.architecture:
            return f"architecture={architecture!r}: must be the plant's ({self.architecture!r})"
        if not _same_time(sample_interval_s, self.sample_interval_s):
            return (f"sample_interval={sample_interval_s!r} s: must be the plant's "
                    f"({self.sample_interval_s:g} s)")
        if fingerprint != self.fingerprint:
            return (f"scenario_fingerprint={fingerprint:#010x}: must be the plant's "
                    f"({self.fingerprint:#010x}): planned for another scenario")
        return None

    def state_mismatch(self, step: int, time_s: float | None = None,
                       architecture: str | None = None, n_systems: int | None = None,
                       fingerprint: int | None = None, plan_id: str | None = None,
                       plan_revision: int | None = None) -> str | None:
        """Why a state is not one of this mission (the field and the rule), or None; a field
        given as None (a fingerprint as 0, a plan id as '') is not known and not checked."""
        why = self.revision_mismatch(plan_id, plan_revision)
        if why is not None:
            return why
        if architecture is not None and architecture != self.architecture:
            return (f"architecture={architecture!r}: this energy manager plans for "
                    f"{self.architecture!r}")
        if n_systems is not None and n_systems != self.n_systems:
            return f"n_systems={n_systems!r}: this energy manager plans for {self.n_systems}"
        if not 0 <= step < self.n_steps:
            return f"step={step}: must be in [0, {self.n_steps - 1}]"
        if time_s is not None and not _same_time(time_s, step * self.sample_interval_s):
            return (f"time={time_s!r} s: step {step} is at {step * self.sample_interval_s:g} s "
                    f"with this energy manager's sample interval ({self.sample_interval_s:g} s)")
        if fingerprint and fingerprint != self.fingerprint:
            return (f"scenario_fingerprint={fingerprint:#010x}: this energy manager's is "
                    f"{self.fingerprint:#010x}: another scenario")
        return None


def _same_time(a: float, b: float) -> bool:
    return math.isfinite(a) and abs(a - b) <= TIME_RTOL * max(abs(a), abs(b), 1.0)


#: The field a rejection names: the text before its first '=' or ':' (e.g. 'mass_kg').
_KEY = re.compile(r"[A-Za-z_][\w.\[\]]*(?=[=:])")


def reason_key(text: str) -> str:
    """The kind of a rejection: the field its message names first ('' if none)."""
    match = _KEY.search(text)
    return match.group(0) if match else ""
