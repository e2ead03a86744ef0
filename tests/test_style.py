"""House style as a test: ruff (the rules in RUFF_RULES at 99 columns, for the oldest Python the
project supports) on every package and mypy on the core. Skipped only where the tools are not
installed (make test installs both)."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PYTHON_TREES = ["src", "tests", "hybrid_em_node", "hybrid_em_ros", "hybrid_em_flight", "plant_sim"]
RUFF_RULES = ("E", "F", "W", "I", "B", "UP", "SIM")
"""pycodestyle, pyflakes, import sorting, bugbear, pyupgrade, simplify."""


def _target_version() -> str:
    """ruff's target from pyproject's requires-python (">=3.10" -> "py310")."""
    text = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    found = re.search(r'^requires-python\s*=\s*">=\s*3\.(\d+)', text, re.MULTILINE)
    assert found, "pyproject.toml: requires-python must read \">=3.N\""
    return f"py3{found.group(1)}"


def _tool(name: str) -> str:
    exe = Path(sys.executable).with_name(name)
    found = str(exe) if exe.exists() else shutil.which(name)
    if not found:
        pytest.skip(f"{name} is not installed")
    return found


def test_ruff_clean() -> None:
    proc = subprocess.run(
        [_tool("ruff"), "check", "--isolated", "--line-length", "99", "--target-version",
         _target_version(), "--select", ",".join(RUFF_RULES), "--no-cache", *PYTHON_TREES],
        cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_mypy_clean_core() -> None:
    proc = subprocess.run(
        [_tool("mypy"), "--ignore-missing-imports", "--no-incremental", "src/hybrid_em"],
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
