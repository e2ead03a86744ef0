"""The one way the core compiles its loops (numba): :func:`kernel`.

numba is imported through :func:`hybrid_em.jit_startup.start` (without what no kernel uses, and
with a cache whose compiled callees changed dropped first).
"""

from __future__ import annotations

from .jit_startup import start

BLAS_CHECK_DEFERRED = start()
"""Whether numba's BLAS check was answered without importing ``scipy.linalg``."""

from numba import njit  # noqa: E402  (after numba's start-up above)


def kernel(inline: str = "never"):  # type: ignore[no-untyped-def]
    """numba's njit as every compiled function of the core uses it: cached on disk, and with
    numpy's error model (a float division by zero gives inf/nan, which the callers check for,
    instead of a branch to raise ZeroDivisionError at every division, which kept the loops
    from being vectorised)."""
    return njit(cache=True, error_model="numpy", inline=inline)  # type: ignore[call-overload]
