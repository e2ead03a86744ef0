"""hybrid_em_flight's launch/flight.launch.py, read with ``ast`` (launch and launch_ros need not
be installed): every package, executable, parameter file and parameter it names exists, the
four nodes are there, and the energy manager is driven through configure and activate."""

from __future__ import annotations

import ast
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / "hybrid_em_flight" / "launch" / "flight.launch.py"
NODES = {"plant_sim": ("plant_sim", "plant_sim/node.py"),
         "flight_plan": ("hybrid_em_node", "hybrid_em_node/flight_plan.py"),
         "energy_manager": ("hybrid_em_node", "hybrid_em_node/energy_manager.py"),
         "recorder": ("hybrid_em_node", "hybrid_em_node/recorder.py")}
"""Node name -> (package, its module in the package's directory)."""
#: Parameters every rclpy node declares itself.
RCLPY_PARAMETERS = {"use_sim_time"}


def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"), str(path))


def _keywords(call: ast.Call) -> dict[str, ast.expr]:
    return {k.arg: k.value for k in call.keywords if k.arg}


def _name(call: ast.Call) -> str:
    return call.func.id if isinstance(call.func, ast.Name) else \
        call.func.attr if isinstance(call.func, ast.Attribute) else ""


def _launched() -> dict[str, dict[str, ast.expr]]:
    """Node name -> the keywords of its Node(...) / LifecycleNode(...) action."""
    out = {}
    for call in ast.walk(_tree(LAUNCH)):
        if isinstance(call, ast.Call) and _name(call) in ("Node", "LifecycleNode"):
            kw = _keywords(call)
            out[ast.literal_eval(kw["name"])] = dict(kw, kind=ast.Constant(_name(call)))
    return out


def _entry_points(package: str) -> dict[str, str]:
    """console_scripts of a package's setup.py: executable -> 'module:function'."""
    for call in ast.walk(_tree(ROOT / package / "setup.py")):
        if isinstance(call, ast.Call) and _name(call) == "setup":
            scripts = _keywords(call)["entry_points"]
            assert isinstance(scripts, ast.Dict)
            (lines,) = scripts.values
            assert isinstance(lines, ast.List)
            out = {}
            for item in lines.elts:
                assert isinstance(item, ast.JoinedStr)  # f"name = {PACKAGE}.module:main"
                text = "".join(v.value if isinstance(v, ast.Constant) else package
                               for v in item.values)
                exe, _, target = (s.strip() for s in text.partition("="))
                out[exe] = target
            return out
    raise AssertionError(f"{package}/setup.py: no setup() call")


def _declared(package: str, module: str) -> set[str]:
    """The parameters a node declares: its module's ParamSpec names, and the shared scenario
    parameters when it uses parameters.scenario_specs or mission_source_specs."""
    def specs(tree: ast.AST) -> set[str]:
        return {ast.literal_eval(c.args[0]) for c in ast.walk(tree)
                if isinstance(c, ast.Call) and _name(c) == "ParamSpec"}

    tree = _tree(ROOT / package / module)
    found = specs(tree)
    shared = _tree(ROOT / "hybrid_em_ros" / "hybrid_em_ros" / "parameters.py")
    for helper in ("scenario_specs", "mission_source_specs"):
        if any(isinstance(c, ast.Call) and _name(c) == helper for c in ast.walk(tree)):
            (fn,) = [f for f in shared.body
                     if isinstance(f, ast.FunctionDef) and f.name == helper]
            found |= specs(fn)
    return found | RCLPY_PARAMETERS


def _params(node: dict[str, ast.expr]) -> tuple[list[tuple[str, str]], set[str]]:
    """A node's parameters: the files [(package, name)] it is given and the names it sets
    (dict literals, the launch file's ``scenario`` dict resolved)."""
    scenario = _scenario_keys()
    files, names = [], set()
    value = node["parameters"]
    assert isinstance(value, ast.List)
    for item in value.elts:
        if isinstance(item, ast.Call) and _name(item) == "_config":
            files.append(tuple(ast.literal_eval(a) for a in item.args))
        elif isinstance(item, ast.Dict):
            names |= {ast.literal_eval(k) for k in item.keys if k is not None}
        elif isinstance(item, ast.Name) and item.id == "scenario":
            names |= scenario
        else:
            raise AssertionError(f"parameters: cannot read {ast.dump(item)}")
    return files, names


def _scenario_keys() -> set[str]:
    for node in ast.walk(_tree(LAUNCH)):
        if isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Name) \
                and node.targets[0].id == "scenario":
            assert isinstance(node.value, ast.Dict)
            return {ast.literal_eval(k) for k in node.value.keys if k is not None}
    raise AssertionError("no scenario dict")


def test_the_four_nodes_are_launched_from_existing_executables() -> None:
    launched = _launched()
    assert set(launched) == set(NODES)
    for name, (package, module) in NODES.items():
        kw = launched[name]
        assert ast.literal_eval(kw["package"]) == package, name
        exe = ast.literal_eval(kw["executable"])
        scripts = _entry_points(package)
        assert exe in scripts, f"{package} has no executable {exe!r}: {sorted(scripts)}"
        target = scripts[exe].split(":")[0].replace(".", "/") + ".py"
        assert target == module and (ROOT / package / module).is_file(), (name, target)
    assert ast.literal_eval(launched["energy_manager"]["kind"]) == "LifecycleNode"


def test_parameter_files_and_names_exist() -> None:
    """Each file it names is installed from the package's config/ (setup.py's data_files
    glob), holds a section for that node, and every parameter set (in the file or the launch
    file) is one the node declares."""
    for name, node in _launched().items():
        package, module = NODES[name]
        declared = _declared(package, module)
        files, names = _params(node)
        assert not names - declared, f"{name}: undeclared {sorted(names - declared)}"
        for file_package, file_name in files:
            assert file_package == package, (name, file_package)
            path = ROOT / package / "config" / file_name
            assert path.is_file(), path
            data = yaml.safe_load(path.read_text(encoding="utf-8"))
            in_file = set(data[name]["ros__parameters"])
            assert not in_file - declared, f"{path}: undeclared {sorted(in_file - declared)}"
            assert 'glob("config/*' in (ROOT / package / "setup.py").read_text()


def test_launch_arguments_are_declared_and_used() -> None:
    tree = _tree(LAUNCH)
    (arguments,) = [n.value for n in tree.body if isinstance(n, ast.Assign)
                    and isinstance(n.targets[0], ast.Name) and n.targets[0].id == "ARGUMENTS"]
    declared = set(ast.literal_eval(arguments))
    used = {ast.literal_eval(s.slice) for s in ast.walk(tree) if isinstance(s, ast.Subscript)
            and isinstance(s.value, ast.Name) and s.value.id == "arg"}
    assert used == declared


def test_the_energy_manager_is_configured_then_activated() -> None:
    """A configure event at launch, an activate on reaching inactive (launch_ros lifecycle)."""
    tree = _tree(LAUNCH)
    transitions = [ast.unparse(c.args[0]) for c in ast.walk(tree)
                   if isinstance(c, ast.Call) and _name(c) == "transition"]
    assert sorted(transitions) == ["Transition.TRANSITION_ACTIVATE",
                                   "Transition.TRANSITION_CONFIGURE"]
    (handler,) = [c for c in ast.walk(tree) if isinstance(c, ast.Call)
                  and _name(c) == "OnStateTransition"]
    kw = _keywords(handler)
    assert ast.literal_eval(kw["goal_state"]) == "inactive"
    assert "TRANSITION_ACTIVATE" in ast.unparse(kw["entities"])
    energy = _launched()["energy_manager"]
    assert any(isinstance(d, ast.Dict) and {"autostart": False}.items() <= {
        ast.literal_eval(k): ast.literal_eval(v) for k, v in zip(d.keys, d.values, strict=True)
        if isinstance(v, ast.Constant)}.items() for d in energy["parameters"].elts)


def test_the_launch_file_is_installed() -> None:
    setup_py = (ROOT / "hybrid_em_flight" / "setup.py").read_text(encoding="utf-8")
    assert '(f"share/{PACKAGE}/launch", glob("launch/*.launch.py"))' in setup_py
