"""The kernel compiled ahead of time: the compiled functions Python calls (:data:`ENTRY_POINTS`)
exported by numba's ``pycc`` into two extension modules, ``hybrid_em._kernels_start`` (the
warm start, the dual's search, the plan's figures) and ``hybrid_em._kernels_iterate`` (the
iterations, the closing bound, the program's tables and bounds: each part about half of a
build's compile), built at once, one per core (most of a build is numba's compile of a part's
functions). Both parts call the certificate's functions: the first part compiles them first
(``dual_search`` leads its entry points, compiled in this table's order), and the second finds
in numba's cache those the first has finished.

``python -m hybrid_em.aot_build`` builds them (``make`` does, and a fresh clone's first build is
the kernel's first compile) and writes beside them a stamp of the sources they were built from
(the fingerprint of :data:`hybrid_em.jit_startup.KERNEL_SOURCES`, the table of entry points, the
target CPU and numba's version).
:func:`export_of` answers a kernel's first call with its export only while the stamp matches the
sources (an edited kernel module runs through numba's jit until the modules are built again), so
a process whose kernels are all exported never imports numba.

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
"""The extension modules' names in the package: ``_kernels_<part>``."""
PARTS = ("start", "iterate")
"""The modules' parts, in the order :func:`hybrid_em.aot_build.build` builds them."""
STAMP = MODULE + ".sha256"
CHECKS_ENV = "HYBRID_EM_KERNEL_CHECKS"
JIT_ENV = "HYBRID_EM_KERNEL"
"""``HYBRID_EM_KERNEL=jit``: leave the module unused (every kernel through numba's jit)."""
CPU_ENV = "HYBRID_EM_KERNEL_CPU"
"""The CPU the modules are built for (LLVM's name: ``haswell``, ``x86-64-v3``; default
``host``, this machine's): another machine's, or one without AVX-512 for valgrind
(benchmarks/warm_step_instructions.py). Part of the stamp."""

# Argument kinds: arrays are C-contiguous (f8, b1, i8 elements); M is a model (its coefficient
# table and scalars, model.model_of).
ARG_TYPES = {"A2": "f8[:,::1]", "A1": "f8[::1]", "B1": "b1[::1]", "I1": "i8[::1]",
             "M": "Tuple((f8[:,::1], f8[::1]))", "f8": "f8", "i8": "i8"}

ENTRY_POINTS: tuple[tuple[str, str, str, str, tuple[str, ...]], ...] = (
    # (part, module in the package, function, numba return type, argument kinds)
    ("start", "solvers.admm.warm", "dual_search", "Tuple((b1, f8, f8, i8))",
     ("M", "A1", "A1", "A2", "A1", "f8", "A2", "i8", "f8")),
    ("start", "solvers.admm.warm", "begin",
     "Tuple((i8, i8, f8, f8, b1, f8, f8, f8, f8, i8))",
     ("A2", "i8", "A1", "A2", "A2", "A2", "A1") + ("f8",) * 10 + ("i8",)),
    ("start", "solvers.admm.warm", "certified_state", "void", ("M", "A2", "A1", "A2")),
    ("start", "solvers.admm.repair", "finish", "f8", ("M", "A2", "A2", "A1", "A1", "A2", "A1")),
    ("start", "solvers.plan_kernel", "energy_check", "Tuple((i8, i8))",
     ("A1", "A1", "f8", "f8", "f8", "f8", "f8")),
    ("start", "solvers.plan_kernel", "repair_plan", "void",
     ("A1", "A1", "A1", "f8", "f8", "f8", "f8", "A1")),
    ("iterate", "solvers.admm.iteration", "run", "i8",
     ("M", "A2", "A2", "A2", "A1", "A1", "I1", "A2", "A1", "A2", "i8")),
    ("iterate", "solvers.admm.certificate", "closing_bound", "void",
     ("M", "A1", "A1", "A2", "A2", "A1", "f8", "A1")),
    ("iterate", "solvers.admm.model", "_table", "f8[:,::1]",
     ("A1", "A1", "A1", "B1", "A1", "A1", "A1", "A1")),
    ("iterate", "program_kernel", "state_bounds", "Tuple((i8, f8))",
     ("A1",) * 9 + ("f8", "A1", "A1", "A1", "A1", "B1")),
)


def export_name(module: str, function: str) -> str:
    """The export's name in the extension module: ``solvers.admm.warm``, ``begin`` ->
    ``solvers_admm_warm__begin``."""
    return module.replace(".", "_") + "__" + function


def module_name(part: str) -> str:
    return f"{MODULE}_{part}"


def module_path(part: str, package: Path = PACKAGE) -> Path:
    return package / (module_name(part) + sysconfig.get_config_var("EXT_SUFFIX"))


def fingerprint() -> str:
    """What the module is built from: the kernel sources, the entry points' table, the build's
    recipe (aot_build), the target CPU, numba's version."""
    from .jit_startup import kernel_fingerprint

    digest = hashlib.sha256(kernel_fingerprint().encode())
    digest.update(repr((ENTRY_POINTS, ARG_TYPES)).encode())
    digest.update((PACKAGE / "aot_build.py").read_bytes())
    digest.update(target_cpu().encode())
    # numba's version file, found without importing numba or importlib.metadata (~0.1 s).
    spec = importlib.util.find_spec("numba")
    if spec is not None and spec.origin:
        with contextlib.suppress(OSError):
            digest.update((Path(spec.origin).parent / "_version.py").read_bytes())
    return digest.hexdigest()


def target_cpu() -> str:
    """The CPU the modules are (to be) built for: ``HYBRID_EM_KERNEL_CPU``, else ``host``."""
    return os.environ.get(CPU_ENV, "") or "host"


def is_current(package: Path = PACKAGE) -> bool:
    """Whether the extension modules in ``package`` are built from the current sources (and
    ``HYBRID_EM_KERNEL=jit`` is not set)."""
    if os.environ.get(JIT_ENV, "") == "jit" or not all(
            module_path(part, package).is_file() for part in PARTS):
        return False
    try:
        return (package / STAMP).read_text(encoding="ascii").strip() == fingerprint()
    except OSError:
        return False


_LOADED: dict[str, Any] = {}


def loaded() -> dict[str, Any] | None:
    """The extension modules by part when they are current, else None (decided once per
    process; a module is imported at the first call of one of its exports)."""
    if "modules" not in _LOADED:
        _LOADED["modules"] = {} if is_current() else None
    return _LOADED["modules"]


def _module(part: str) -> Any:
    modules = loaded()
    if modules is None:
        return None
    if part not in modules:
        modules[part] = importlib.import_module(f"{__package__}.{module_name(part)}")
    return modules[part]


def export_of(fn: Any) -> Any:
    """The current export of the kernel whose Python function is ``fn``, or None."""
    prefix = __package__ + "."
    if loaded() is None or not fn.__module__.startswith(prefix):
        return None
    entry = _ENTRIES.get((fn.__module__[len(prefix):], fn.__name__))
    if entry is None:
        return None
    part, module, function, _, kinds = entry
    name = export_name(module, function)
    target = getattr(_module(part), name, None)
    if target is None or os.environ.get(CHECKS_ENV, "") in ("", "0"):
        return target
    return _checked(target, name, fn, kinds)


_ENTRIES = {(e[1], e[2]): e for e in ENTRY_POINTS}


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
