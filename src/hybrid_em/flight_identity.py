"""Which states belong to the flight a consumer follows (its ``flight_id`` and fingerprint).

Every consumer of the plant's states that acts on them (the recorder's stop-on-final, the
launcher's step watch) follows one flight: :class:`FlightFollower` adopts the first plausible
state's ``flight_id`` and scenario fingerprint (or the fingerprint it is given), and from then
on takes a state as the flight's only when both match and its values are finite. A plant that
restarts starts a new flight at step 0 with a new ``flight_id`` and the same fingerprint: that
flight is followed from then on. The fingerprint covers the flight plan's revision: a state of
the flight followed on a later revision (its plan amended in flight) is the flight's, and its
fingerprint is followed from then on. Anything else (another flight_id mid-mission, another
scenario's fingerprint, a NaN mass) is foreign: counted, never acted on. The energy manager
refuses states of another flight_id mid-mission by the same rule (:func:`foreign_flight`): in a
graph of many aircraft each follows its own.

A recorder announces how far it has recorded the flight it follows (:func:`progress_value`),
and a lockstep plant that requires it keeps within a bounded number of steps of it
(:class:`RecorderGate`): a killed recorder's restart then finds the flight waiting for it, and
gets the steps so far from the publishers' history.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

ACCOUNT_PREFIX = "flight account: "
"""Start of the plant's log line with its own account of the flight (its stepper's summary as
JSON, logged once with the final state), which the launcher reads when the bag lacks states."""

__all__ = ["FlightFollower", "RecorderGate", "StateIdentity", "foreign_flight", "progress_of",
           "progress_value", "state_identity"]


@dataclass(frozen=True)
class StateIdentity:
    """What a consumer needs of an AircraftState to place it (SI units, as in the message)."""

    flight_id: int
    fingerprint: int
    step: int
    final: bool
    values: tuple[float, ...] = ()
    """The physical quantities that must be finite (mass, fuel mass, battery energy, ...)."""
    plan_revision: int = 0
    """The revision of the flight plan the state's step is flown on."""


def state_identity(msg: Any) -> StateIdentity:
    """An AircraftState message (any object with its fields) as a :class:`StateIdentity`."""
    return StateIdentity(int(msg.flight_id), int(msg.scenario_fingerprint), int(msg.step),
                         bool(msg.final), (float(msg.time), float(msg.mass),
                                           float(msg.fuel_mass), float(msg.battery_energy)),
                         int(getattr(msg, "plan_revision", 0)))


def foreign_flight(followed: int | None, flight_id: int, step: int) -> str:
    """Why a state of ``flight_id`` at ``step`` is not of the flight ``followed`` ('' if it is,
    or when none is followed yet): another flight_id is a new flight only at step 0 (a plant
    restarts its flight from the start); mid-mission it is another aircraft's."""
    if followed is not None and flight_id != followed and step != 0:
        return (f"flight_id={flight_id} at step {step}, the flight followed is {followed} "
                "(a new flight starts at step 0)")
    return ""


class FlightFollower:
    """Follows one flight of the plant; :meth:`follows` says whether a state is the flight's."""

    def __init__(self, fingerprint: int = 0) -> None:
        self.fingerprint = int(fingerprint)
        """The scenario's fingerprint (0: adopted from the first plausible state)."""
        self.flight_id: int | None = None
        """The flight followed (None: none yet)."""
        self.foreign = 0
        """States refused so far."""
        self.last_refusal = ""
        """Why the last foreign state was refused."""
        self.plan_revision = 0
        """The plan revision of the flight's latest state followed."""

    def _amended(self, s: StateIdentity) -> bool:
        """Whether ``s`` is the followed flight's on a later revision of its plan."""
        return self.flight_id is not None and s.flight_id == self.flight_id \
            and s.plan_revision > self.plan_revision

    def why_foreign(self, s: StateIdentity) -> str:
        """Why ``s`` is not the followed flight's ('' if it is); changes nothing."""
        if not all(math.isfinite(v) for v in s.values):
            return "a non-finite value"
        if self.fingerprint and s.fingerprint != self.fingerprint and not self._amended(s):
            return (f"scenario_fingerprint={s.fingerprint}, this flight's is "
                    f"{self.fingerprint}")
        return foreign_flight(self.flight_id, s.flight_id, s.step)

    def follows(self, s: StateIdentity) -> bool:
        """Whether ``s`` is the followed flight's; adopts its flight (a first plausible state,
        or a new flight of the same scenario at step 0)."""
        why = self.why_foreign(s)
        if why:
            self.foreign += 1
            self.last_refusal = why
            return False
        if not self.fingerprint or self._amended(s):
            self.fingerprint = s.fingerprint
        if s.flight_id != self.flight_id or s.plan_revision > self.plan_revision:
            self.plan_revision = s.plan_revision
        self.flight_id = s.flight_id
        return True


# ---------------------------------------------------------------------------- recorder progress

#: A recorder's progress as one unsigned 64-bit value: the flight_id in the upper 32 bits, the
#: last step recorded in the lower 32.
_STEP_BITS = 32


def progress_value(flight_id: int, step: int) -> int:
    """The progress ``(flight_id, step)`` as one value (std_msgs/UInt64's ``data``)."""
    if not (0 <= flight_id < 2**32 and 0 <= step < 2**_STEP_BITS):
        raise ValueError(f"progress ({flight_id}, {step}): flight_id and step must be "
                         "unsigned 32-bit integers")
    return (int(flight_id) << _STEP_BITS) | int(step)


def progress_of(value: int) -> tuple[int, int]:
    """``(flight_id, step)`` of a progress value."""
    return int(value) >> _STEP_BITS, int(value) & (2**_STEP_BITS - 1)


class RecorderGate:
    """A lockstep plant's bound on how far it runs ahead of a required recorder: state k+1 may
    go out only once the recorder has recorded state ``k + 1 - lead`` of this flight (its
    progress). ``lead`` 0: no recorder required, never closed."""

    def __init__(self, flight_id: int, lead: int) -> None:
        if isinstance(lead, bool) or not isinstance(lead, int) or lead < 0:
            raise ValueError(f"recorder_lead={lead!r}: must be an integer >= 0")
        self.flight_id = int(flight_id)
        self.lead = lead
        self.recorded = -1
        """The last step of this flight the recorder has recorded (-1: none yet)."""

    def acknowledge(self, value: int) -> bool:
        """A progress value; whether it is this flight's (another flight's is ignored)."""
        flight_id, step = progress_of(value)
        if flight_id != self.flight_id:
            return False
        self.recorded = max(self.recorded, step)
        return True

    def allows(self, next_step: int) -> bool:
        """Whether state ``next_step`` may go out."""
        return self.lead == 0 or self.recorded >= next_step - self.lead
