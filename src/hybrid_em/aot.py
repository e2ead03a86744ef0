"""The kernel compiled ahead of time: the compiled functions Python calls (:data:`ENTRY_POINTS`)
exported by numba's ``pycc`` into one extension module, ``hybrid_em._kernels``.

``python -m hybrid_em.aot_build`` builds it (``make`` does, and a fresh clone's first build is
the kernel's first compile) and writes beside it a stamp of the sources it was built from (the
fingerprint of :data:`hybrid_em.jit_startup.KERNEL_SOURCES`, the table of entry points and
numba's version).
:func:`export_of` answers a kernel's first call with its export only while the stamp matches the
sources (an edited kernel module runs through numba's jit until the module is built again), so a
process whose kernels are all exported never imports numba.

An export takes exactly the types of its signature, unchecked (numba's dispatcher checks every
argument's type on each call; an export trusts its caller): the core's callers pass arrays they
built (C-contiguous float64). With ``HYBRID_EM_KERNEL_CHECKS=1`` (the test suite sets it) every
call of an export checks its arguments first and raises TypeError naming the argument;
``HYBRID_EM_KERNEL=jit`` leaves the module unused.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import importlib.util
import inspect
import os
import sysconfig
from pathlib import Path
from typing import Any

PACKAGE = Path(__file__).resolve().parent
MODULE = "_kernels"
"""The extension module's name in the package."""
STAMP = MODULE + ".sha256"
CHECKS_ENV = "HYBRID_EM_KERNEL_CHECKS"
JIT_ENV = "HYBRID_EM_KERNEL"
"""``HYBRID_EM_KERNEL=jit``: leave the module unused (every kernel through numba's jit)."""

# Argument kinds: arrays are C-contiguous (f8, b1, i8 elements); M is a model (its coefficient
# table and scalars, model.model_of).
ARG_TYPES = {"A2": "f8[:,::1]", "A1": "f8[::1]", "B1": "b1[::1]", "I1": "i8[::1]",
             "M": "Tuple((f8[:,::1], f8[::1]))", "f8": "f8", "i8": "i8"}

ENTRY_POINTS: tuple[tuple[str, str, str, tuple[str, ...]], ...] = (
    # (module in the package, function, numba return type, argument kinds)
    ("solvers.admm.warm", "begin", "Tuple((i8, i8, f8, f8, b1, f8, f8, f8, f8, i8))",
     ("A2", "A1", "A2", "A2", "A1", "A2", "A1")),
    ("solvers.admm.warm", "dual_search", "Tuple((b1, f8, f8, i8))",
     ("M", "A1", "A1", "A2", "A1", "f8", "A2", "i8", "f8")),
    ("solvers.admm.warm", "certified_state", "void", ("M", "A2", "A1", "A2")),
    ("solvers.admm.iteration", "run", "i8",
     ("M", "A2", "A2", "A2", "A1", "A1", "I1", "A2", "A1", "A2", "i8")),
    ("solvers.admm.certificate", "closing_bound", "void",
     ("M", "A1", "A1", "A2", "A2", "A1", "f8", "A1")),
    ("solvers.admm.repair", "finish", "f8", ("M", "A2", "A2", "A1", "A1", "A2", "A1")),
    ("solvers.admm.model", "_table", "f8[:,::1]",
     ("A1", "A1", "A1", "B1", "A1", "A1", "A1", "A1")),
    ("program_kernel", "state_bounds", "Tuple((i8, f8))",
     ("A1",) * 9 + ("f8", "A1", "A1", "A1", "A1", "B1")),
    ("solvers.plan_kernel", "energy_check", "Tuple((i8, i8))",
     ("A1", "A1", "f8", "f8", "f8", "f8", "f8")),
    ("solvers.plan_kernel", "repair_plan", "void",
     ("A1", "A1", "A1", "f8", "f8", "f8", "f8", "A1")),
)


def export_name(module: str, function: str) -> str:
    """The export's name in the extension module: ``solvers.admm.warm``, ``begin`` ->
    ``solvers_admm_warm__begin``."""
    return module.replace(".", "_") + "__" + function


def module_path() -> Path:
    return PACKAGE / (MODULE + sysconfig.get_config_var("EXT_SUFFIX"))


def fingerprint() -> str:
    """What the module is built from: the kernel sources, the entry points' table, numba's
    version."""
    from .jit_startup import kernel_fingerprint

    digest = hashlib.sha256(kernel_fingerprint().encode())
    digest.update(repr((ENTRY_POINTS, ARG_TYPES)).encode())
    # numba's version file, found without importing numba or importlib.metadata (~0.1 s).
    spec = importlib.util.find_spec("numba")
    if spec is not None and spec.origin:
        with contextlib.suppress(OSError):
            digest.update((Path(spec.origin).parent / "_version.py").read_bytes())
    return digest.hexdigest()


def is_current(package: Path = PACKAGE) -> bool:
    """Whether the extension module in ``package`` is built from the current sources (and
    ``HYBRID_EM_KERNEL=jit`` is not set)."""
    if os.environ.get(JIT_ENV, "") == "jit" or not (package / module_path().name).is_file():
        return False
    try:
        return (package / STAMP).read_text(encoding="ascii").strip() == fingerprint()
    except OSError:
        return False


_LOADED: dict[str, Any] = {}


def loaded() -> Any:
    """The extension module when it is current, else None (decided once per process)."""
    if "module" not in _LOADED:
        _LOADED["module"] = importlib.import_module(f"{__package__}.{MODULE}") \
            if is_current() else None
    return _LOADED["module"]


def export_of(fn: Any) -> Any:
    """The current export of the kernel whose Python function is ``fn``, or None."""
    module = loaded()
    if module is None:
        return None
    prefix = __package__ + "."
    if not fn.__module__.startswith(prefix):
        return None
    name = export_name(fn.__module__[len(prefix):], fn.__name__)
    target = getattr(module, name, None)
    if target is None or os.environ.get(CHECKS_ENV, "") in ("", "0"):
        return target
    kinds = next(e[3] for e in ENTRY_POINTS if export_name(e[0], e[1]) == name)
    return _checked(target, name, fn, kinds)


def _checked(target: Any, name: str, fn: Any, kinds: tuple[str, ...]) -> Any:
    import numpy as np

    params = list(inspect.signature(fn).parameters)
    dtypes = {"A": np.dtype(np.float64), "B": np.dtype(np.bool_), "I": np.dtype(np.int64)}

    def fits(value: Any, kind: str) -> bool:
        if kind == "M":
            return (isinstance(value, tuple) and len(value) == 2 and fits(value[0], "A2")
                    and fits(value[1], "A1"))
        if kind in ("f8", "i8"):
            return isinstance(value, (int, float, np.integer, np.floating)) and \
                not isinstance(value, bool)
        return (type(value) is np.ndarray and value.dtype == dtypes[kind[0]]
                and value.ndim == int(kind[1]) and bool(value.flags.c_contiguous))

    def call(*args: Any) -> Any:
        if len(args) != len(kinds):
            raise TypeError(f"{name}: {len(args)} arguments, expected {len(kinds)}")
        for param, value, kind in zip(params, args, kinds, strict=True):
            if not fits(value, kind):
                what = getattr(value, "dtype", type(value).__name__)
                shape = getattr(value, "shape", "")
                raise TypeError(f"{name}: argument {param}={what}{shape}: must be "
                                f"{ARG_TYPES[kind]} (C-contiguous arrays)")
        return target(*args)

    return call
