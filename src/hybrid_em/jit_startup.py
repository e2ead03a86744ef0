"""numba's start-up as the core uses it: :func:`start` (which :func:`hybrid_em.jit.use_numba`
calls when a kernel first runs through numba's jit).

It imports numba without three things of its start-up that no compiled function of the core
uses (the energy manager's start-up decides when a flight starts):

- ``coverage``: numba imports it, when it is installed, to report the lines of compiled
  functions to a running coverage measurement (~0.1-0.2 s). When ``coverage`` is not imported
  yet, no measurement is running (pytest-cov and ``coverage run`` import it first), so numba is
  imported seeing none; ``coverage`` stays importable afterwards.
- ``cffi``: numba's typing of cffi functions builds a ``cffi.FFI`` (its C parser) at the first
  compile or cache load (~0.05 s); no kernel calls cffi, so numba's typing of it is imported
  seeing no ``cffi`` (unless ``cffi`` is imported already), which stays importable.
- SciPy's ``linalg``: the first compile or cache load in a process imports
  ``numba.np.arraymath``, whose import checks for BLAS by importing ``scipy.linalg`` (0.4-0.8 s
  of ``scipy.linalg``'s own imports). No kernel calls BLAS (``np.dot``, ``np.linalg``), so that
  check is answered by whether SciPy is installed (which is what it finds out) without
  importing it; numba's BLAS functions still import ``scipy.linalg`` when a function using them
  is compiled. :func:`_defer_blas_check` does it; numba is pinned (requirements.txt), and the
  check is skipped, numba left as it is, when its modules are not as expected.

numba's on-disk cache checks a compiled function against its own file only, not against the
compiled callees it took from other files: after an edit to ``model.py`` the cached
``iteration.run`` would still run the old ``model`` code. :func:`drop_stale_cache` (called by
:func:`start`) keeps a fingerprint of the sources of :data:`KERNEL_SOURCES` (the modules with
compiled functions and the modules they import from) beside the cache and, when it changed,
deletes the cached code of all of them, so that each is compiled again from the current
sources.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import importlib
import importlib.util
import os
import sys
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent
KERNEL_SOURCES = (
    "jit.py", "units.py", "battery.py", "powertrain.py", "fuel_rate.py", "propulsor.py",
    "program_kernel.py", "plant/point_mass_kernel.py", "solvers/plan_kernel.py",
    "solvers/admm/layout.py", "solvers/admm/model.py", "solvers/admm/repair.py",
    "solvers/admm/certificate.py", "solvers/admm/iteration.py", "solvers/admm/warm.py",
)
"""The modules (paths in the package) whose compiled code numba caches, with every module of
the package they import from, transitively (but ``program.py``, imported for the type of a
Python argument only, and this module and ``aot.py``, which compile nothing); tests/test_jit.py
checks the list."""
_STAMP = "hybrid_em-kernels.sha256"


def kernel_fingerprint() -> str:
    """SHA-256 of the sources of :data:`KERNEL_SOURCES`, in their order."""
    digest = hashlib.sha256()
    for name in KERNEL_SOURCES:
        digest.update(name.encode())
        digest.update((_PACKAGE / name).read_bytes())
    return digest.hexdigest()


def _cache_files(cache_dir: Path | None) -> list[Path]:
    """The numba cache files (index and data) of the functions of :data:`KERNEL_SOURCES`."""
    stems = {Path(name).stem for name in KERNEL_SOURCES}
    if cache_dir is None:  # beside the sources, in each directory's __pycache__
        dirs = sorted({(_PACKAGE / name).parent / "__pycache__" for name in KERNEL_SOURCES})
        files = [f for d in dirs if d.is_dir() for f in d.iterdir()]
    else:  # numba's tree under NUMBA_CACHE_DIR names the source directories
        files = [f for f in cache_dir.rglob("*.nb[ic]") if _PACKAGE.name in str(f.parent)]
    return sorted(f for f in files if f.suffix in (".nbi", ".nbc")
                  and f.name.split(".", 1)[0] in stems)


def drop_stale_cache(cache_dir: Path | None = None) -> list[Path]:
    """Delete the cached code of :data:`KERNEL_SOURCES` when their sources changed since the
    fingerprint beside the cache was written (or there is none and code is cached); returns
    the files deleted. ``cache_dir``: numba's ``NUMBA_CACHE_DIR`` when it is set, else the
    package's own ``__pycache__``. A cache that cannot be written is left as it is."""
    if cache_dir is None and os.environ.get("NUMBA_CACHE_DIR"):
        cache_dir = Path(os.environ["NUMBA_CACHE_DIR"])
    home = cache_dir if cache_dir is not None else _PACKAGE / "__pycache__"
    fingerprint = kernel_fingerprint()
    stamp = home / _STAMP
    with contextlib.suppress(OSError):
        if stamp.read_text(encoding="ascii").strip() == fingerprint:
            return []
    try:
        home.mkdir(parents=True, exist_ok=True)
        with open(home / (_STAMP + ".lock"), "w", encoding="ascii") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # one process at a time deletes and stamps
            with contextlib.suppress(OSError):
                if stamp.read_text(encoding="ascii").strip() == fingerprint:
                    return []
            deleted = _cache_files(cache_dir)
            for f in deleted:
                f.unlink(missing_ok=True)
            stamp.write_text(fingerprint + "\n", encoding="ascii")
    except OSError:
        return []
    return deleted


def _import_without(module: str, absent: str) -> None:
    """Import ``module`` with ``absent`` looking not installed to it, unless either is imported
    already; ``absent`` stays importable afterwards."""
    if absent in sys.modules or module in sys.modules:
        importlib.import_module(module)
        return
    sys.modules[absent] = None  # type: ignore[assignment]  # an import of it: ImportError
    try:
        importlib.import_module(module)
    finally:
        if sys.modules.get(absent, 0) is None:
            del sys.modules[absent]


def _defer_blas_check() -> bool:
    """Import ``numba.np.arraymath`` with its BLAS check answered by SciPy's presence instead of
    an import of ``scipy.linalg``; True when done (False: already imported, or numba's modules
    are not as expected, and nothing was changed)."""
    if "numba.np.arraymath" in sys.modules:
        return False
    linalg = importlib.import_module("numba.np.linalg")
    ensure_blas = getattr(linalg, "ensure_blas", None)
    if ensure_blas is None:
        return False
    have_scipy = importlib.util.find_spec("scipy") is not None

    def presence_only() -> None:
        if not have_scipy:
            raise ImportError("scipy 0.16+ is required for linear algebra")

    setattr(linalg, "ensure_blas", presence_only)  # noqa: B010  (numba's module, untyped)
    try:
        arraymath = importlib.import_module("numba.np.arraymath")
    finally:
        setattr(linalg, "ensure_blas", ensure_blas)  # noqa: B010
    if getattr(arraymath, "ensure_blas", None) is presence_only:
        setattr(arraymath, "ensure_blas", ensure_blas)  # noqa: B010
    return True


def start() -> bool:
    """Drop a stale cache, then import numba without ``coverage``, its typing of cffi without
    ``cffi`` and ``numba.np.arraymath`` without ``scipy.linalg``; True when the BLAS check was
    answered without importing ``scipy.linalg`` (:func:`_defer_blas_check`)."""
    drop_stale_cache()
    _import_without("numba", "coverage")
    _import_without("numba.core.typing.cffi_utils", "cffi")
    return _defer_blas_check()
