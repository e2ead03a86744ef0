"""Log throttling by kind: one warning per kind (e.g. the field a rejection names) per period,
so that a second kind is logged even while the first repeats. Used by the plant's stepping
policy and the energy manager's node alike (rclpy's ``throttle_duration_sec`` throttles per
call site, not per kind)."""

from __future__ import annotations

import math


class Throttle:
    """At most one line per kind per ``period_s`` (wall seconds, any origin); the lines held
    back are counted and reported with the next one of their kind."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self._last: dict[str, float] = {}
        self._held: dict[str, int] = {}

    def allow(self, kind: str, now: float) -> str | None:
        """None to hold the line back; else the suffix to append ('' or the count held)."""
        if now - self._last.get(kind, -math.inf) < self.period_s:
            self._held[kind] = self._held.get(kind, 0) + 1
            return None
        self._last[kind] = now
        held = self._held.pop(kind, 0)
        return f" ({held} more of this kind held back)" if held else ""
