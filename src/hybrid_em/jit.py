"""The one way the core compiles its loops (numba): :func:`kernel`."""

from __future__ import annotations

from numba import njit


def kernel(inline: str = "never"):  # type: ignore[no-untyped-def]
    """numba's njit as every compiled function of the core uses it: cached on disk, and with
    numpy's error model (a float division by zero gives inf/nan, which the callers check for,
    instead of a branch to raise ZeroDivisionError at every division, which kept the loops
    from being vectorised)."""
    return njit(cache=True, error_model="numpy", inline=inline)  # type: ignore[call-overload]
