"""One BLAS thread while solving small dense problems.

Our instances have a few hundred variables. For matrices that small a multi-threaded OpenBLAS
spends more time waking and synchronising its threads than computing, and on a busy machine the
waiting threads spin: SLSQP on the delta = 60 s NLP measured 0.7 s with one thread and up to
20 s with two on a loaded two-core machine. ``single_threaded()`` limits the OpenBLAS libraries
numpy and scipy loaded (found in /proc/self/maps, set through their exported
``*_set_num_threads`` functions, which is what threadpoolctl does) and restores them afterwards.
Where that is not possible (another BLAS, no /proc) it does nothing: correctness never depends
on it, only speed.
"""

from __future__ import annotations

import ctypes
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from functools import lru_cache
from pathlib import Path

_SUFFIXES = ("64_", "")
_lock = threading.Lock()


@lru_cache(maxsize=1)
def _controls() -> tuple[tuple[object, object], ...]:
    """(get, set) function pairs of every OpenBLAS loaded in this process."""
    try:
        maps = Path("/proc/self/maps").read_text(encoding="utf-8", errors="replace")
    except OSError:
        return ()
    paths = sorted({line.split()[-1] for line in maps.splitlines()
                    if "openblas" in line.rsplit("/", 1)[-1].lower() and "/" in line})
    found = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for prefix in ("scipy_openblas", "openblas"):
            for suffix in _SUFFIXES:
                get = getattr(lib, f"{prefix}_get_num_threads{suffix}", None)
                put = getattr(lib, f"{prefix}_set_num_threads{suffix}", None)
                if get is not None and put is not None:
                    get.restype = ctypes.c_int
                    put.argtypes = [ctypes.c_int]
                    found.append((get, put))
                    break
    return tuple(found)


@contextmanager
def single_threaded() -> Iterator[None]:
    """Run the body with one OpenBLAS thread; the previous counts are restored after."""
    with _lock:
        controls = _controls()
        before = [get() for get, _ in controls]  # type: ignore[operator]
        for _, put in controls:
            put(1)  # type: ignore[operator]
    try:
        yield
    finally:
        with _lock:
            for (_, put), n in zip(controls, before, strict=True):
                put(n)  # type: ignore[operator]
