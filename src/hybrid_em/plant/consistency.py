"""What a plant and an energy manager check to be flying the same mission.

- :func:`scenario_fingerprint`: a short hash of every number that defines a mission (the
  scenario without its name); both ends compute it, each setpoint carries the planner's and each
  state the plant's.
- :class:`MissionIdentity`: the facts a message is checked against (architecture, n_systems,
  delta, steps, fingerprint); :meth:`~MissionIdentity.setpoint_mismatch` and
  :meth:`~MissionIdentity.state_mismatch` say what does not match, naming the field.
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
    """A nonzero 32-bit hash of the scenario's defining numbers (all but its name): equal for
    two scenarios that define the same mission, different (but for a 1 in 4e9 chance) else."""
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

    @classmethod
    def of(cls, mission: Mission) -> MissionIdentity:
        s = mission.scenario
        return cls(s.architecture, s.aircraft.n_systems, s.sample_interval_s, mission.n_steps,
                   scenario_fingerprint(s))

    def setpoint_mismatch(self, architecture: str, sample_interval_s: float,
                          fingerprint: int) -> str | None:
        """Why a setpoint was not planned for this mission (the field and the rule), or None."""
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
                       fingerprint: int | None = None) -> str | None:
        """Why a state is not one of this mission (the field and the rule), or None; a field
        given as None (a fingerprint as 0) is not known and not checked."""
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
