"""The one way the core compiles its loops: :func:`kernel`.

A kernel is bound at its first call from Python: to its export in the ahead-of-time compiled
module (:mod:`hybrid_em.aot`) when that module was built from the current sources, else to
numba's njit of it, compiled or loaded from numba's on-disk cache. numba is imported (through
:func:`hybrid_em.jit_startup.start`) only when a kernel without a current export is called:
a process whose kernels are all exported (the energy manager's) never imports it, and skips
numba's import and run-time start-up (its typing and lowering registries, the linking of cached
code: most of a second of CPU).

Compiled code calls kernels as numba dispatchers: once numba is in use, a :class:`Kernel` is
typed as its dispatcher (``typeof`` registered for it) and offers the dispatcher's
``targetoptions`` and ``py_func``, which numba's inlining reads.
"""

from __future__ import annotations

import functools
import threading
from typing import Any

from . import aot

_KERNELS: list[Kernel] = []
_LOCK = threading.Lock()
_NUMBA: dict[str, Any] = {}
"""Filled by :func:`use_numba`: ``njit`` and ``blas_check_deferred``."""


class Kernel:
    """A compiled function of the core; see the module's docstring."""

    def __init__(self, fn: Any, inline: str) -> None:
        functools.update_wrapper(self, fn)
        self.py_func = fn
        self.inline = inline
        self.dispatcher: Any = None
        self._target: Any = self._bind

    def __call__(self, *args: Any) -> Any:
        return self._target(*args)

    @property
    def targetoptions(self) -> Any:
        return self.jitted().targetoptions

    def jitted(self) -> Any:
        """numba's dispatcher of this kernel (numba imported if it is not yet)."""
        if self.dispatcher is None:
            use_numba()
        return self.dispatcher

    def _bind(self, *args: Any) -> Any:
        target = aot.export_of(self.py_func)
        if target is None:
            target = self.jitted()
        self._target = target
        return target(*args)

    def __repr__(self) -> str:
        return f"<kernel {self.py_func.__module__}.{self.py_func.__qualname__}>"


def kernel(inline: str = "never"):  # type: ignore[no-untyped-def]
    """Make a function a :class:`Kernel`: numba's njit of it is cached on disk and has
    numpy's error model (a float division by zero gives inf/nan, which the callers check for,
    instead of a branch to raise ZeroDivisionError at every division, which kept the loops
    from being vectorised); ``inline`` is numba's option. ``"always"`` is for hot helpers that
    take arrays (whose reference counts a call would keep) or that LLVM does not inline; numba
    types an inlined copy at every site, so a helper of scalars and tuples is left to LLVM,
    which inlines the callees it links."""

    def make(fn: Any) -> Kernel:
        k = Kernel(fn, inline)
        with _LOCK:
            _KERNELS.append(k)
            njit = _NUMBA.get("njit")
            if njit is not None:
                k.dispatcher = _jit(njit, k)
        return k

    return make


def use_numba() -> bool:
    """Import numba (once, through :func:`hybrid_em.jit_startup.start`) and give every kernel
    its dispatcher; returns whether numba's BLAS check was answered without importing
    ``scipy.linalg``."""
    with _LOCK:
        if "njit" not in _NUMBA:
            from .jit_startup import start

            deferred = start()
            from numba import njit
            from numba.core import types
            from numba.extending import typeof_impl

            @typeof_impl.register(Kernel)
            def _typeof_kernel(val: Kernel, c: Any) -> Any:
                return types.Dispatcher(val.jitted())

            for k in _KERNELS:
                k.dispatcher = _jit(njit, k)
            _NUMBA.update(njit=njit, blas_check_deferred=deferred)
        return bool(_NUMBA["blas_check_deferred"])


def _jit(njit: Any, k: Kernel) -> Any:
    return njit(cache=True, error_model="numpy", inline=k.inline)(k.py_func)

