"""Build the kernel compiled ahead of time (:mod:`hybrid_em.aot`): ``python -m
hybrid_em.aot_build`` (``make kernel``). Returns at once when the module is current."""

from __future__ import annotations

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
    """Compile :data:`hybrid_em.aot.ENTRY_POINTS` into the extension module and stamp it;
    returns the seconds it took, None when the module was current. Under a file lock:
    concurrent builds (two ``make`` runs) build once."""
    t0 = time.perf_counter()
    out_dir = out_dir or aot.PACKAGE
    stamp = aot.fingerprint()
    with open(out_dir / (aot.STAMP + ".lock"), "w", encoding="ascii") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        with contextlib.suppress(OSError):
            if (out_dir / aot.STAMP).read_text(encoding="ascii").strip() == stamp and \
                    (out_dir / aot.module_path().name).is_file():
                return None
        (out_dir / aot.STAMP).unlink(missing_ok=True)
        _compile(out_dir)
        (out_dir / aot.STAMP).write_text(stamp + "\n", encoding="ascii")
    return time.perf_counter() - t0


def _compile(out_dir: Path) -> None:
    use_numba()
    from numba.core.errors import NumbaPendingDeprecationWarning

    with warnings.catch_warnings():
        # pycc is deprecated in favour of a successor that numba does not ship yet.
        warnings.simplefilter("ignore", NumbaPendingDeprecationWarning)
        from numba.pycc import CC

        cc = CC(aot.MODULE)
        cc.target_cpu = "host"
        cc.verbose = False
        for module, function, returns, kinds in aot.ENTRY_POINTS:
            k = getattr(importlib.import_module(f"{__package__}.{module}"), function)
            _export(cc, aot.export_name(module, function), k.jitted(), returns, kinds)
        with tempfile.TemporaryDirectory(dir=out_dir) as tmp:
            cc.output_dir = tmp
            cc.compile()
            built = Path(tmp) / aot.module_path().name
            os.replace(built, out_dir / built.name)


def _export(cc: Any, name: str, dispatcher: Any, returns: str, kinds: tuple[str, ...]) -> None:
    """Export a trampoline that calls the dispatcher (typed, and cached, by numba's jit as
    the core's compiled callers see it; pycc's own typing of a function with a declared
    return type does not unify the integer literals its variables take)."""
    args = ", ".join(f"a{i}" for i in range(len(kinds)))
    namespace = {"target": dispatcher}
    exec(f"def {name}({args}):\n    return target({args})\n", namespace)  # noqa: S102
    signature = f"{returns}({', '.join(aot.ARG_TYPES[k] for k in kinds)})"
    cc.export(name, signature)(namespace[name])


def main(argv: list[str] | None = None) -> int:
    seconds = build()
    name = aot.module_path().name
    print(f"kernel compiled ahead of time: {name} " +
          ("current" if seconds is None else f"built in {seconds:.1f} s"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
