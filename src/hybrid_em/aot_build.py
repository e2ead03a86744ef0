"""Build the kernel compiled ahead of time (:mod:`hybrid_em.aot`): ``python -m
hybrid_em.aot_build`` (``make kernel``). Returns at once when the modules are current."""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import importlib
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

from . import aot
from .jit import use_numba


def build(out_dir: Path | None = None) -> float | None:
    """Compile :data:`hybrid_em.aot.ENTRY_POINTS` into the extension modules and stamp them;
    returns the seconds it took, None when the modules were current. With two cores or more
    the parts are built at once, the second by a child process (multiprocessing's spawn: a
    fresh interpreter, whose numba compiles only its part). Under a file lock: concurrent
    builds (two ``make`` runs) build once."""
    t0 = time.perf_counter()
    out_dir = out_dir or aot.PACKAGE
    stamp = aot.fingerprint()
    with open(out_dir / (aot.STAMP + ".lock"), "w", encoding="ascii") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        with contextlib.suppress(OSError):
            if (out_dir / aot.STAMP).read_text(encoding="ascii").strip() == stamp and all(
                    aot.module_path(part, out_dir).is_file() for part in aot.PARTS):
                return None
        (out_dir / aot.STAMP).unlink(missing_ok=True)
        first, *others = aot.PARTS
        children = {part: _spawn(part, out_dir) for part in others} if _cores() > 1 else {}
        try:
            _compile(first, out_dir)
            for part in others:
                child = children.get(part)
                if child is None:
                    _compile(part, out_dir)
                    continue
                child.join()
                if child.exitcode != 0:
                    raise RuntimeError(f"kernel part {part!r}: its build failed (exit status "
                                       f"{child.exitcode}; its output above)")
        finally:
            for child in children.values():  # this build failed: its children end with it
                if child.is_alive():
                    child.kill()
                    child.join()
        (out_dir / aot.STAMP).write_text(stamp + "\n", encoding="ascii")
    return time.perf_counter() - t0


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else \
        (os.cpu_count() or 1)


def _spawn(part: str, out_dir: Path) -> Any:
    """A process (a fresh interpreter, the same path) building one part."""
    import multiprocessing

    child = multiprocessing.get_context("spawn").Process(target=_compile, args=(part, out_dir),
                                                         name=f"kernel part {part}")
    child.start()
    return child


def _compile(part: str, out_dir: Path) -> None:
    use_numba()
    from numba.core.errors import NumbaPendingDeprecationWarning

    with warnings.catch_warnings():
        # pycc is deprecated in favour of a successor that numba does not ship yet.
        warnings.simplefilter("ignore", NumbaPendingDeprecationWarning)
        from numba.pycc import CC

        cc = CC(aot.module_name(part))
        cc.target_cpu = aot.target_cpu()
        cc.verbose = False
        # pycc's C helpers (gcc, ~3.4 s a module): without debug information (-g0, the same
        # code) and without numba's typed containers' helpers, which no kernel uses (an
        # unresolved symbol would fail the module's import, and the build's check).
        cc._mixin_sources = ["modulemixin.c"]
        cc._extra_cflags = {"posix": ["-g0"]}
        for own, module, function, returns, kinds in aot.ENTRY_POINTS:
            if own == part:
                k = getattr(importlib.import_module(f"{__package__}.{module}"), function)
                _export(cc, aot.export_name(module, function), k.jitted(), returns, kinds)
        with tempfile.TemporaryDirectory(dir=out_dir) as tmp:
            cc.output_dir = tmp
            cc.compile()
            built = aot.module_path(part, Path(tmp))
            os.replace(built, aot.module_path(part, out_dir))


def _export(cc: Any, name: str, dispatcher: Any, returns: str, kinds: tuple[str, ...]) -> None:
    """Export a trampoline that calls the dispatcher (typed, and cached, by numba's jit as
    the core's compiled callers see it; pycc's own typing of a function with a declared
    return type does not unify the integer literals its variables take)."""
    args = ", ".join(f"a{i}" for i in range(len(kinds)))
    namespace = {"target": dispatcher}
    exec(f"def {name}({args}):\n    return target({args})\n", namespace)  # noqa: S102
    signature = f"{returns}({', '.join(aot.ARG_TYPES[k] for k in kinds)})"
    cc.export(name, signature)(namespace[name])
    # Compiled now, in ENTRY_POINTS' order (pycc's own is by name): the functions both parts
    # call (the certificate's) come first in the first part, in numba's cache by the time
    # the second part reaches them.
    from numba.core import sigutils

    dispatcher.compile(sigutils.normalize_signature(signature)[0])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hybrid_em.aot_build",
                                     description="Build the kernel compiled ahead of time.")
    parser.parse_args(argv)
    seconds = build()
    names = ", ".join(aot.module_path(part).name for part in aot.PARTS)
    print(f"kernel compiled ahead of time: {names} " +
          ("current" if seconds is None else f"built in {seconds:.1f} s"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
