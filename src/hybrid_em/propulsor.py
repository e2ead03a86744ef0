"""The drive power a propulsor can use over a step at a mass the aircraft can reach: the
propulsor bound of :class:`hybrid_em.program.HorizonProgram` (``battery_upper_bound:
propulsor``). Pure Python without calls, so that program_kernel compiles the very same
operations the NumPy program runs."""

from __future__ import annotations

import math


def usable_drive_power_mw(e2: float, e1: float, e0: float, f2: float, f1: float, f0: float,
                          m_lo: float, m_hi: float) -> float:
    """max over m in [m_lo, m_hi] of min(P(m), Q(m)), P = (e2 m + e1) m + e0 the drive power
    at the step's start and Q (f) at its end: the most drive power a step can take throughout
    at a reachable mass. Each is convex in m, so the maximum lies at an end of the interval or
    where the two cross. Pure Python without calls (program_kernel compiles it as it is)."""
    best = -math.inf
    a, b, c = f2 - e2, f1 - e1, f0 - e0
    cross1 = cross2 = m_lo
    if a == 0.0:
        if b != 0.0:
            cross1 = cross2 = -c / b
    else:
        disc = b * b - 4.0 * a * c
        if disc >= 0.0:
            root = math.sqrt(disc)
            cross1, cross2 = (-b - root) / (2.0 * a), (-b + root) / (2.0 * a)
    for m in (m_lo, m_hi, cross1, cross2):
        if m_lo <= m <= m_hi:
            best = max(best, min((e2 * m + e1) * m + e0, (f2 * m + f1) * m + f0))
    return best
