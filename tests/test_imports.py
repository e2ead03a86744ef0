"""The boundaries between the core and the ROS packages, read from the sources.

- the core (``src/hybrid_em``) imports no ROS, no ``subprocess`` or ``signal`` (it starts no
  processes) and no ROS package of this repository;
- the node packages (``hybrid_em_ros``, ``hybrid_em_node``, ``plant_sim``) import no launcher
  (``hybrid_em_flight``); ``hybrid_em_ros`` imports no node package and ``plant_sim`` only
  ``hybrid_em_ros`` (its imports and its package.xml);
- the launcher's ROS-free modules import no ROS, so they are tested without DDS;
- no import cycle in any of them;
- every topic, service and message type name is written once outside the tests
  (:mod:`hybrid_em.names`).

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
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
CORE = "hybrid_em"
LAUNCHER = "hybrid_em_flight"
NODE_PACKAGES = ("hybrid_em_ros", "hybrid_em_node", "plant_sim")
#: Top-level package -> the directory holding it.
TREES = {CORE: SRC, LAUNCHER: ROOT / LAUNCHER, **{p: ROOT / p for p in NODE_PACKAGES}}
#: The launcher's modules that need no ROS (its options, readiness rules, processes, faults,
#: summary, bag repair): tested without DDS.
LAUNCHER_ROS_FREE = ("faults", "readiness", "processes", "flight_setup", "summary",
                     "bag_repair")
ROS_TOP_LEVEL = ("rclpy", "rosidl", "rcl_interfaces", "builtin_interfaces",
                 "ament_index_python", "launch", "launch_ros", "rosbag2_py")
"""Top-level names of ROS packages, beside everything ending in ``_msgs`` (or ``_srvs``).
``rosbags`` and ``mcap`` are not among them: pure-Python libraries of the bag format (no ROS
runtime), which the core reads bags with and hybrid_em_ros writes and repairs them with."""
#: Standard-library modules that start or signal processes: the launcher's, never the core's.
PROCESS_MODULES = ("subprocess", "signal")
KNOWN_LAZY_EDGES: set[tuple[str, str]] = set()
"""Function-level imports that close a cycle and are left out of the graph until they go (none
now). The test fails once such an edge is gone from the sources, so that it is dropped from
here too."""


def _is_ros(name: str) -> bool:
    top = name.split(".")[0]
    return top in ROS_TOP_LEVEL or top.endswith(("_msgs", "_srvs"))


def _modules(top: str = CORE) -> dict[str, Path]:
    """Dotted name -> source file of every module of package ``top`` (a package by its
    __init__)."""
    base = TREES[top]
    out = {}
    for path in sorted((base / top).rglob("*.py")):
        parts = list(path.relative_to(base).with_suffix("").parts)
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


def _core_modules() -> dict[str, Path]:
    return _modules(CORE)


def _all_modules() -> dict[str, Path]:
    return {name: path for top in TREES for name, path in _modules(top).items()}


def _graph(modules: dict[str, Path] | None = None) -> dict[str, set[str]]:
    """Module -> the modules among ``modules`` (default: the core's) its imports run (their
    packages' __init__ included), KNOWN_LAZY_EDGES included."""
    modules = _core_modules() if modules is None else modules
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


def test_no_import_cycle() -> None:
    """Neither in the core nor across the core and the ROS packages."""
    graph = _graph(_all_modules())
    stale = sorted(edge for edge in KNOWN_LAZY_EDGES if edge[1] not in graph.get(edge[0], ()))
    assert not stale, f"no longer imported, remove from KNOWN_LAZY_EDGES: {stale}"
    for importer, imported in KNOWN_LAZY_EDGES:
        graph[importer].discard(imported)
    cycle = _find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def _imports_of(top: str, banned: Callable[[str], bool],
                only: Iterable[str] | None = None) -> list[str]:
    """``file:line: target`` of every import in package ``top`` (its modules ``only``, if
    given) that ``banned`` refuses."""
    wanted = None if only is None else {f"{top}.{m}" for m in only}
    return [f"{path.relative_to(ROOT)}:{line}: {target}"
            for name, path in _modules(top).items() if wanted is None or name in wanted
            for target, line in _imports(name, path) if banned(target)]


def _top(name: str) -> str:
    return name.split(".")[0]


def test_core_imports_no_ros() -> None:
    """In the sources, at any depth (a lazy import of ROS would still tie the core to it)."""
    found = _imports_of(CORE, _is_ros)
    assert not found, "the core imports ROS:\n" + "\n".join(found)


def test_core_starts_no_processes() -> None:
    """No subprocess, no signal: launching is the launcher's (multiprocessing pools for the
    campaigns are the core's own business)."""
    found = _imports_of(CORE, lambda t: _top(t) in PROCESS_MODULES)
    assert not found, "the core imports process modules:\n" + "\n".join(found)


def test_core_imports_no_ros_package_of_this_repository() -> None:
    found = _imports_of(CORE, lambda t: _top(t) in (LAUNCHER, *NODE_PACKAGES))
    assert not found, "the core imports a ROS package:\n" + "\n".join(found)


def test_node_packages_import_no_launcher() -> None:
    for top in NODE_PACKAGES:
        found = _imports_of(top, lambda t: _top(t) == LAUNCHER)
        assert not found, f"{top} imports the launcher:\n" + "\n".join(found)


def test_shared_ros_package_imports_no_node_package() -> None:
    found = _imports_of("hybrid_em_ros", lambda t: _top(t) in ("hybrid_em_node", "plant_sim"))
    assert not found, "hybrid_em_ros imports a node package:\n" + "\n".join(found)


def _exec_depends(package: str) -> set[str]:
    tree = ET.parse(ROOT / package / "package.xml")
    return {e.text.strip() for e in tree.getroot().iter("exec_depend") if e.text}


def test_plant_sim_depends_on_no_node_package() -> None:
    """plant_sim needs the shared package only: neither hybrid_em_node nor the launcher, in
    its package.xml or its imports."""
    ours = {p.parent.name for p in ROOT.glob("*/package.xml")}
    assert _exec_depends("plant_sim") & ours == {"hybrid_em_msgs", "hybrid_em_ros"}
    found = _imports_of("plant_sim", lambda t: _top(t) in ("hybrid_em_node", LAUNCHER))
    assert not found, "plant_sim imports another node package:\n" + "\n".join(found)
    assert "hybrid_em_ros" in _exec_depends("hybrid_em_node")
    assert not _exec_depends("hybrid_em_ros") & (ours - {"hybrid_em_msgs"})


def test_the_imports_checks_see_a_violation(tmp_path: Path) -> None:
    """The checks above fail on what they refuse (a reader that saw no import passes all)."""
    mod = tmp_path / "m.py"
    mod.write_text("import subprocess\ndef f():\n    from hybrid_em_flight import faults\n",
                   encoding="utf-8")
    found = [t for t, _ in _imports("pkg.m", mod)]
    assert "subprocess" in found and "hybrid_em_flight.faults" in found


def test_launcher_ros_free_modules_import_no_ros() -> None:
    modules = set(_modules(LAUNCHER))
    assert {f"{LAUNCHER}.{m}" for m in LAUNCHER_ROS_FREE} <= modules
    found = _imports_of(LAUNCHER, _is_ros, only=LAUNCHER_ROS_FREE)
    assert not found, "a ROS-free module of the launcher imports ROS:\n" + "\n".join(found)


def _strings(path: Path) -> list[tuple[str, int]]:
    """Every string literal of a source file, with its line (f-string parts included)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    return [(node.value, node.lineno) for node in ast.walk(tree)
            if isinstance(node, ast.Constant) and isinstance(node.value, str)]


def _graph_names() -> set[str]:
    """Every topic, service and message type name of hybrid_em.names, relative and absolute."""
    tree = ast.parse((SRC / CORE / "names.py").read_text(encoding="utf-8"))
    found = set()
    for node in tree.body:
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant):
            (target,) = node.targets
            if isinstance(target, ast.Name) and target.id.endswith(
                    ("_TOPIC", "_SERVICE", "_TYPE")):
                found.add(node.value.value)
    return found | {"/" + n for n in found if not n.startswith("/")}


def test_each_graph_name_is_written_once_outside_the_tests() -> None:
    """Topic, service and type names are hybrid_em.names' (the launch file's and scripts'
    sources included); any other module names them through it."""
    names = _graph_names()
    assert {"aircraft/state", "/aircraft/state", "flight_plan/get_guidance", "/clock",
            "hybrid_em_msgs/msg/AircraftState"} <= names
    sources = [p for top, base in TREES.items() for p in sorted((base / top).rglob("*.py"))]
    sources += sorted((ROOT / LAUNCHER / "launch").glob("*.py"))
    sources += sorted((ROOT / "studies").rglob("*.py"))
    seen: dict[str, list[str]] = {}
    for path in sources:
        for text, line in _strings(path):
            if text in names:
                seen.setdefault(text, []).append(f"{path.relative_to(ROOT)}:{line}")
    twice = {name: where for name, where in seen.items() if len(where) > 1}
    assert not twice, f"names written more than once: {twice}"
    elsewhere = {name: where for name, where in seen.items()
                 if not where[0].startswith("src/hybrid_em/names.py:")}
    assert not elsewhere, f"names written outside hybrid_em.names: {elsewhere}"


def _run_fresh(code: str) -> subprocess.CompletedProcess[str]:
    """``code`` in a fresh interpreter that imports the core from src/ and the ROS packages
    from their sources (behind any installed ones); it must succeed."""
    paths = [str(SRC), *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep)),
             *(str(ROOT / p) for p in (LAUNCHER, *NODE_PACKAGES))]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(paths))
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return proc


def test_importing_the_ros_free_modules_loads_no_ros() -> None:
    """At run time: in a fresh interpreter that could import rclpy (the ROS environment of
    `make test`), importing every core module, the launcher's ROS-free modules and the shared
    package's interfaces leaves no ROS module loaded."""
    names = sorted(_core_modules()) + [f"{LAUNCHER}.{m}" for m in LAUNCHER_ROS_FREE] + [
        "hybrid_em_ros", "hybrid_em_ros.interfaces", "hybrid_em_ros.recording"]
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
    assert not ros, f"importing the ROS-free modules loaded ROS modules: {ros}"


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
