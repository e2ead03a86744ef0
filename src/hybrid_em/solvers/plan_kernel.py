"""Compiled operations on a battery plan that every solver's result uses: the necessary
feasibility conditions of (30) with Section V's shortcut (:func:`energy_check`) and the O(N)
repair of a plan (:func:`repair_plan`); the ADMM's checks call them too."""

from __future__ import annotations

from enum import IntEnum

from ..jit import kernel


class EnergyCheck(IntEnum):
    """What :func:`energy_check` finds (its codes, the same integers in compiled code)."""

    OPEN = 0
    """Neither infeasible nor trivial: the ADMM iterates."""
    BELOW_LOW = 1
    """E falls below E_low at some step even with P_b at its lower bound."""
    ABOVE_UP = 2
    """E rises above E_up at some step even with P_b at its upper bound."""
    TRIVIAL = 3
    """P_b at its upper bound throughout keeps E within its bounds (Section V's shortcut)."""


CHECK_OPEN = int(EnergyCheck.OPEN)
CHECK_BELOW_LOW = int(EnergyCheck.BELOW_LOW)
CHECK_ABOVE_UP = int(EnergyCheck.ABOVE_UP)
CHECK_TRIVIAL = int(EnergyCheck.TRIVIAL)
"""EnergyCheck as plain integers (the compiled code's globals)."""


@kernel()
def repair_plan(pb_in, pb_lo, pb_up, e0, e_lo, e_up, delta, pb):  # type: ignore[no-untyped-def]
    """O(N) repair into pb: clip P_b to its bounds, then lower (raise) it wherever the energy
    would cross E_low (E_up), walking forward so every later state sees the corrected energy."""
    e = e0
    for i in range(pb_in.shape[0]):
        p = pb_in[i]
        p = pb_lo[i] if p < pb_lo[i] else (pb_up[i] if p > pb_up[i] else p)
        nxt = e - delta * p
        if nxt < e_lo:
            p = max((e - e_lo) / delta, pb_lo[i])
        elif nxt > e_up:
            p = min((e - e_up) / delta, pb_up[i])
        e -= delta * p
        pb[i] = p


@kernel()
def energy_check(pb_lo, pb_up, e0, e_lo, e_up, delta, tol):  # type: ignore[no-untyped-def]
    """Necessary feasibility conditions and Section V's shortcut in one pass: (code, step),
    the code an EnergyCheck (CHECK_BELOW_LOW, CHECK_ABOVE_UP: the first step where the
    bound is crossed by more than tol; CHECK_TRIVIAL; CHECK_OPEN) and the step (-1: none)."""
    n = pb_lo.shape[0]
    low = 0.0
    high = 0.0
    trivial = True
    for i in range(n):
        low += pb_lo[i]
        high += pb_up[i]
        if e0 - delta * low < e_lo - tol:
            return CHECK_BELOW_LOW, i
        e = e0 - delta * high
        if e > e_up + tol:
            return CHECK_ABOVE_UP, i
        if e < e_lo - 1e-12 or e > e_up + 1e-12:
            trivial = False
    return (CHECK_TRIVIAL, -1) if trivial else (CHECK_OPEN, -1)
