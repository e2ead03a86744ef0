"""hybrid_em.jit_startup: numba imported without what no kernel uses, a stale cache dropped."""

from __future__ import annotations

import ast
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

from hybrid_em import jit_startup as jit

PACKAGE = Path(jit.__file__).resolve().parent
SRC = PACKAGE.parent


def _package_imports(rel: str) -> set[str]:
    """The package's modules (paths in it) that module ``rel`` imports at its top level."""
    tree = ast.parse((PACKAGE / rel).read_text(encoding="utf-8"))
    here = Path(rel).parent
    found: set[str] = set()
    for node in tree.body:
        if not isinstance(node, ast.ImportFrom) or not node.level:
            continue
        base = here
        for _ in range(node.level - 1):
            base = base.parent
        stem = base.joinpath(*node.module.split(".")) if node.module else base
        for name in [str(stem) + ".py"] + [str(stem / (a.name + ".py")) for a in node.names]:
            name = os.path.normpath(name)
            if (PACKAGE / name).is_file():
                found.add(name)
    return found


def test_kernel_sources_cover_every_compiled_module_and_what_it_imports() -> None:
    compiled = {str(p.relative_to(PACKAGE)) for p in PACKAGE.rglob("*.py")
                if "jit import kernel" in p.read_text(encoding="utf-8")}
    assert compiled, "no module compiles anything"
    listed = set(jit.KERNEL_SOURCES)
    assert compiled <= listed, f"compiled modules missing from KERNEL_SOURCES: {compiled - listed}"
    for rel in sorted(listed):
        assert (PACKAGE / rel).is_file(), rel
        missing = _package_imports(rel) - listed - {"program.py", "jit_startup.py", "aot.py"}
        assert not missing, f"{rel} imports {missing}, not in KERNEL_SOURCES"


def _fake_cache(cache: Path) -> list[Path]:
    """numba-named index and data files of kernel modules under ``cache``, one of another
    module and one under a directory of another package."""
    ours = cache / "hybrid_em" / "solvers" / "admm"
    other = cache / "elsewhere"
    ours.mkdir(parents=True)
    other.mkdir()
    files = [ours / "iteration.run-480.py311.nbi", ours / "iteration.run-480.py311.1.nbc",
             ours / "model.fphi-60.py311.nbi", ours / "driver.x-1.py311.nbi",
             other / "iteration.run-480.py311.nbi"]
    for f in files:
        f.write_bytes(b"cached")
    return files


def test_stale_cache_is_dropped_once_and_only_its_kernels(tmp_path: Path) -> None:
    files = _fake_cache(tmp_path)
    deleted = jit.drop_stale_cache(tmp_path)  # no fingerprint yet: the cache's origin unknown
    assert sorted(deleted) == sorted(files[:3])
    assert [f.exists() for f in files] == [False, False, False, True, True]
    stamp = tmp_path / "hybrid_em-kernels.sha256"
    assert stamp.read_text(encoding="ascii").strip() == jit.kernel_fingerprint()
    files = _fake_cache(tmp_path / "again")
    for f in files[:3]:  # the same sources, code cached since: kept
        target = tmp_path / f.relative_to(tmp_path / "again")
        f.rename(target)
    assert jit.drop_stale_cache(tmp_path) == []
    assert (tmp_path / "hybrid_em" / "solvers" / "admm" / "model.fphi-60.py311.nbi").exists()
    stamp.write_text("0" * 64 + "\n", encoding="ascii")  # sources changed since
    assert len(jit.drop_stale_cache(tmp_path)) == 3
    assert stamp.read_text(encoding="ascii").strip() == jit.kernel_fingerprint()


def test_fingerprint_follows_the_sources() -> None:
    assert jit.kernel_fingerprint() == jit.kernel_fingerprint()
    assert len(jit.kernel_fingerprint()) == 64


@pytest.mark.timeout(600)
def test_kernel_loads_without_scipy_linalg_or_coverage() -> None:
    """In a fresh interpreter the ADMM kernel loads (or compiles) and solves without
    ``scipy.linalg``, ``coverage`` or ``cffi`` imported; each stays importable, and a compiled
    np.dot still uses numba's BLAS path (importing ``scipy.linalg`` then)."""
    code = (
        "import sys\n"
        "from hybrid_em.jit import use_numba\n"
        "from hybrid_em.solvers.admm import compile_kernel\n"
        "compile_kernel()\n"
        "print(use_numba(), 'scipy.linalg' in sys.modules, 'coverage' in sys.modules,\n"
        "      'cffi' in sys.modules)\n"
        "import numba, numpy as np\n"
        "dot = numba.njit(lambda a, b: np.dot(a, b))\n"
        "a = np.arange(6.0).reshape(2, 3)\n"
        "print(float(np.abs(dot(a, a.T) - a @ a.T).max()), 'scipy.linalg' in sys.modules)\n"
        "import importlib\n"
        "print(*[importlib.import_module(m).__name__ for m in ('coverage', 'cffi')\n"
        "        if importlib.util.find_spec(m) is not None])\n"
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith("COV_CORE")}
    env["PYTHONPATH"] = os.pathsep.join([str(SRC), env.get("PYTHONPATH", "")])
    env["HYBRID_EM_KERNEL"] = "jit"  # numba's jit, not the module compiled ahead of time
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=600, check=False)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.split("\n")
    assert lines[0] == "True False False False", out.stdout
    assert lines[1] == "0.0 True", out.stdout
    installed = [m for m in ("coverage", "cffi") if importlib.util.find_spec(m) is not None]
    assert lines[2] == " ".join(installed), out.stdout
