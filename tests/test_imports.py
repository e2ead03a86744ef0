"""The core's import graph: no cycle among its modules, and no ROS anywhere in it.

The graph is read from the sources with ``ast`` (every ``import`` and ``from ... import``, at
module level and inside functions alike, relative ones resolved), so a cycle that a lazy import
hides at run time still shows. Importing a module also runs the ``__init__`` of each package
above it, so those count as edges too, except the importer's own packages (already running).
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
CORE = "hybrid_em"
ROS_TOP_LEVEL = ("rclpy", "rosidl", "rcl_interfaces", "builtin_interfaces",
                 "ament_index_python", "launch", "launch_ros", "rosbag2_py")
"""Top-level names of ROS packages, beside everything ending in ``_msgs`` (or ``_srvs``).
``rosbags`` and ``mcap`` are not among them: pure-Python libraries of the bag format (no ROS
runtime), which the core uses lazily to write, repair and read bags."""
KNOWN_LAZY_EDGES: set[tuple[str, str]] = set()
"""Function-level imports that close a cycle and are left out of the graph until they go (none
now). The test fails once such an edge is gone from the sources, so that it is dropped from
here too."""


def _is_ros(name: str) -> bool:
    top = name.split(".")[0]
    return top in ROS_TOP_LEVEL or top.endswith(("_msgs", "_srvs"))


def _core_modules() -> dict[str, Path]:
    """Dotted name -> source file of every module of the core (a package by its __init__)."""
    out = {}
    for path in sorted((SRC / CORE).rglob("*.py")):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _imports(name: str, path: Path) -> list[tuple[str, int]]:
    """Every module ``name`` imports (absolute dotted names, with the line), at any depth."""
    is_package = path.name == "__init__.py"
    package = name if is_package else name.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                keep = len(parts) - (node.level - 1)
                assert keep > 0, f"{path}:{node.lineno}: relative import beyond the top package"
                base = ".".join(parts[:keep] + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            found.append((base, node.lineno))
            # `from pkg import mod` imports the submodule pkg.mod when there is one.
            found += [(f"{base}.{alias.name}", node.lineno) for alias in node.names]
    return found


def _ancestors(name: str) -> list[str]:
    parts = name.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts))]


def _graph() -> dict[str, set[str]]:
    """Core module -> the core modules its imports run (their packages' __init__ included),
    KNOWN_LAZY_EDGES included."""
    modules = _core_modules()
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        own = set(_ancestors(name))
        for target, _ in _imports(name, path):
            if target not in modules:
                continue
            graph[name].add(target)
            graph[name].update(a for a in _ancestors(target) if a not in own)
        graph[name].discard(name)
    return graph


def _find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle as [a, b, ..., a], or None: depth-first search with an explicit stack."""
    state: dict[str, int] = {}  # 1 on the current path, 2 done
    for start in sorted(graph):
        if start in state:
            continue
        path = [start]
        todo = [iter(sorted(graph[start]))]
        state[start] = 1
        while todo:
            nxt = next(todo[-1], None)
            if nxt is None:
                state[path.pop()] = 2
                todo.pop()
            elif state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            elif nxt not in state:
                state[nxt] = 1
                path.append(nxt)
                todo.append(iter(sorted(graph[nxt])))
    return None


def test_the_graph_sees_every_module_and_its_imports() -> None:
    """The reader itself: relative imports resolve, function-level ones count."""
    graph = _graph()
    assert {"hybrid_em", "hybrid_em.params", "hybrid_em.solvers.admm", "hybrid_em.plant",
            "hybrid_em.studies.table2", "hybrid_em.cli"} <= set(graph)
    assert "hybrid_em.params" in graph["hybrid_em.mission"]  # from .params import ...
    assert "hybrid_em.solvers.admm.driver" in graph["hybrid_em.solvers.admm"]
    # instances.oracle_feasible imports the oracle inside the function.
    assert "hybrid_em.solvers.oracle" in graph["hybrid_em.studies.instances"]
    assert "hybrid_em.solvers" in graph["hybrid_em.studies.instances"]  # the package's __init__
    assert "hybrid_em.studies" not in graph["hybrid_em.studies.instances"]  # its own package


def test_find_cycle_reports_the_loop() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set()}
    assert _find_cycle(graph) == ["a", "b", "c", "a"]
    assert _find_cycle({"a": {"b"}, "b": {"d"}, "c": {"d"}, "d": set()}) is None


def test_core_has_no_import_cycle() -> None:
    graph = _graph()
    stale = sorted(edge for edge in KNOWN_LAZY_EDGES if edge[1] not in graph.get(edge[0], ()))
    assert not stale, f"no longer imported, remove from KNOWN_LAZY_EDGES: {stale}"
    for importer, imported in KNOWN_LAZY_EDGES:
        graph[importer].discard(imported)
    cycle = _find_cycle(graph)
    assert cycle is None, "import cycle in the core: " + " -> ".join(cycle or [])


def test_core_imports_no_ros() -> None:
    """In the sources, at any depth (a lazy import of ROS would still tie the core to it)."""
    found = [f"{path.relative_to(ROOT)}:{line}: {target}"
             for name, path in _core_modules().items()
             for target, line in _imports(name, path) if _is_ros(target)]
    assert not found, "the core imports ROS:\n" + "\n".join(found)


def _run_fresh(code: str) -> subprocess.CompletedProcess[str]:
    """``code`` in a fresh interpreter that imports the core from src/; it must succeed."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(SRC), *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))]))
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return proc


def test_importing_every_core_module_loads_no_ros() -> None:
    """At run time: in a fresh interpreter that could import rclpy (the ROS environment of
    `make test`), importing every core module leaves no ROS module loaded."""
    names = sorted(_core_modules())
    code = (
        "import importlib, json, sys\n"
        f"for name in {names!r}:\n"
        "    importlib.import_module(name)\n"
        "print(json.dumps(sorted(sys.modules)))\n"
    )
    proc = _run_fresh(code)
    loaded = json.loads(proc.stdout.strip().splitlines()[-1])
    assert set(names) <= set(loaded)
    ros = [m for m in loaded if _is_ros(m)]
    assert not ros, f"importing the core loaded ROS modules: {ros}"


#: Upper bound of the ROS side's Python lines against the core's (issue 7: the nodes convert
#: messages; every decision, and its code, is the core's).
ROS_SHARE_MAX = 0.25


def _lines(*trees: str) -> int:
    """Lines of every .py file under ``trees`` (setup.py included), as ``wc -l`` counts them."""
    return sum(path.read_bytes().count(b"\n")
               for tree in trees for path in sorted((ROOT / tree).rglob("*.py")))


def test_the_ros_side_is_thin_against_the_core() -> None:
    ros, core = _lines("hybrid_em_node", "plant_sim"), _lines("src/hybrid_em")
    assert core > 0 and ros > 0
    share = ros / core
    assert share <= ROS_SHARE_MAX, (
        f"ROS-side Python is {ros} lines, {100 * share:.1f} % of the core's {core} (at most "
        f"{100 * ROS_SHARE_MAX:.0f} %): move decisions and bookkeeping that need no ROS into "
        "the core")


def test_the_plant_flies_without_loading_numba() -> None:
    """The plant's process loads no numba (its import and cache load, ~0.5 s, would sit on
    make flight's start-up): its steps, with their limits and excursion checks, are NumPy."""
    code = (
        "import sys\n"
        "from hybrid_em.mission import Mission\n"
        "from hybrid_em.params import load_scenario\n"
        "from hybrid_em.plant.point_mass import PointMassPlant\n"
        "from hybrid_em.plant.prediction import PredictionModelPlant\n"
        "mission = Mission(load_scenario('paper', sample_interval_s=600.0))\n"
        "for plant in (PredictionModelPlant(mission), PointMassPlant(mission)):\n"
        "    state = plant.reset()\n"
        "    for _ in range(3):\n"
        "        state = plant.advance(None)\n"
        "    assert state.step == 3, state\n"
        "print('numba' in sys.modules)\n"
    )
    proc = _run_fresh(code)
    assert proc.stdout.strip().splitlines()[-1] == "False", "the plant loaded numba"
