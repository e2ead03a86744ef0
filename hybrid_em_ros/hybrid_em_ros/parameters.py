"""Parameter specifications of the hybrid-em nodes: one table per node, declared in one place.

A :class:`ParamSpec` carries the default (or none: the parameter is then declared with its type
only and stays unset until given), a description with units, a numeric range or a set of string
choices, and whether the parameter is structural (``read_only``: fixed once the node is up).
:func:`declare` turns a table into ``declare_parameter`` calls with ``ParameterDescriptor``s.

rclpy (Jazzy) enforces the descriptors itself, for a params file and ``-p`` at declaration
(InvalidParameterValueException / InvalidParameterTypeException) and for ``set_parameters``
(a refusal with a reason naming the parameter), before any on-set callback runs: numeric ranges
(NaN and infinities included: they are out of every range), the type (no integer for a float,
no float for an integer), and read-only. What it does not check is left here: string choices
(:meth:`ParamSpec.problem`, checked by :func:`declare` and :func:`check`) and whether the whole
configuration makes sense (the node's ``validate`` in :func:`on_set_result`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: Values a node's parameter table maps onto (rclpy's Parameter values).
Value = bool | int | float | str


@dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter: default, description (with units), constraints."""

    name: str
    default: Value | None
    """None: declared with ``value_type`` only, and unset until a value is given."""
    description: str
    read_only: bool = False
    """Structural: only settable at start-up (params file, ``-p``, parameter_overrides)."""
    low: float | None = None
    """Inclusive lower bound of a numeric parameter."""
    high: float | None = None
    """Inclusive upper bound of a numeric parameter."""
    choices: tuple[str, ...] = ()
    """Allowed values of a string parameter (empty: any string)."""
    constraints: str = ""
    """Extra rule in words, shown in the descriptor (e.g. 'or a path to a YAML file')."""
    value_type: type | None = None
    """The type of a parameter without a default (bool, int, float or str)."""

    def __post_init__(self) -> None:
        if (self.low is None) != (self.high is None):
            raise ValueError(f"{self.name}: give both low and high, or neither")
        if (self.default is None) == (self.value_type is None):
            raise ValueError(f"{self.name}: give a default or a value_type, not both")
        if self.low is not None and self.kind not in (int, float):
            raise ValueError(f"{self.name}: a range needs a numeric parameter")
        if self.choices and self.kind is not str:
            raise ValueError(f"{self.name}: choices need a string parameter")

    @property
    def kind(self) -> type:
        """The parameter's type."""
        return self.value_type if self.value_type is not None else type(self.default)

    def problem(self, value: Any) -> str | None:
        """Why ``value`` is not acceptable for this parameter, or None if it is: the rules
        rclpy's descriptors do not make (see the module's docstring)."""
        if self.choices and value not in self.choices:
            allowed = ", ".join(repr(c) for c in self.choices)
            return f"{self.name}={value!r}: must be one of {allowed}"
        if isinstance(value, float) and self.low is None and not math.isfinite(value):
            return f"{self.name}={value!r}: must be finite"  # no range to refuse it
        return None


def descriptor(spec: ParamSpec) -> Any:
    """The rcl_interfaces ParameterDescriptor of a spec (ranges as rclpy enforces them)."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    rules = []
    if spec.choices:
        rules.append("one of: " + ", ".join(spec.choices))
    if spec.constraints:
        rules.append(spec.constraints)
    d = ParameterDescriptor(description=spec.description, read_only=spec.read_only,
                            additional_constraints="; ".join(rules))
    if spec.low is not None and spec.high is not None:
        if spec.kind is int:
            d.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high),
                                            step=0)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                         to_value=float(spec.high), step=0.0)]
    return d


def declare(node: Any, specs: Iterable[ParamSpec]) -> None:
    """Declare every parameter of a table on ``node``: overrides (params file, ``-p``) are
    applied and checked, by rclpy's descriptors and then by :meth:`ParamSpec.problem`; a bad
    one raises rclpy's InvalidParameterValueException naming the parameter."""
    from rclpy.exceptions import InvalidParameterValueException
    from rclpy.parameter import Parameter

    types = {bool: Parameter.Type.BOOL, int: Parameter.Type.INTEGER,
             float: Parameter.Type.DOUBLE, str: Parameter.Type.STRING}
    for spec in specs:
        initial = types[spec.kind] if spec.default is None else spec.default
        value = node.declare_parameter(spec.name, initial, descriptor(spec)).value
        why = None if value is None else spec.problem(value)
        if why is not None:
            raise InvalidParameterValueException(spec.name, value, why)


def check(specs: Sequence[ParamSpec], parameters: Iterable[Any]) -> str | None:
    """The first problem among rclpy Parameters being set, or None: for on-set callbacks.

    Parameters not in the table (``use_sim_time`` and the like) are left to rclpy.
    """
    by_name = {s.name: s for s in specs}
    for p in parameters:
        spec = by_name.get(p.name)
        if spec is None:
            continue
        why = spec.problem(p.value)
        if why is not None:
            return why
    return None


def _value(node: Any, name: str) -> Value | None:
    from rclpy.exceptions import ParameterUninitializedException

    try:
        return node.get_parameter(name).value
    except ParameterUninitializedException:
        return None


def values(node: Any, specs: Iterable[ParamSpec],
           changed: Iterable[Any] = ()) -> dict[str, Value | None]:
    """Current values of a table's parameters, with ``changed`` (rclpy Parameters) on top.

    On-set callbacks run before the new values are stored: pass the proposed ones as
    ``changed`` to validate the whole resulting configuration. An unset parameter is None.
    """
    out: dict[str, Value | None] = {s.name: _value(node, s.name) for s in specs}
    for p in changed:
        if p.name in out:
            out[p.name] = p.value
    return out


def on_set_result(node: Any, specs: Sequence[ParamSpec], parameters: Iterable[Any],
                  declared: bool, validate: Callable[[dict[str, Value | None]], object]) -> Any:
    """The SetParametersResult for an on-set callback: every value against its spec, then (once
    the node has declared its parameters: ``declared``; a node that adds its callbacks after
    declaring passes True) the whole resulting configuration through ``validate``, which raises
    ValueError to refuse it. A refusal is logged with its reason."""
    from rcl_interfaces.msg import SetParametersResult

    parameters = list(parameters)
    why = check(specs, parameters)
    if why is None and declared:
        try:
            validate(values(node, specs, parameters))
        except ValueError as exc:
            why = str(exc)
    if why is not None:
        node.get_logger().warning(f"parameter refused: {why}")
    return SetParametersResult(successful=why is None, reason=why or "")


def scenario_specs(peer: str) -> tuple[ParamSpec, ...]:
    """The structural parameters every node flying the same mission shares (read-only);
    ``peer`` names the node whose values they must match, for the descriptions."""
    from hybrid_em.params import PARAMETER_SETS

    return (
        ParamSpec("params_set", "paper",
                  "Scenario: a parameter set of hybrid_em (" + ", ".join(PARAMETER_SETS) +
                  ") or the path of a scenario YAML (1)",
                  read_only=True, constraints="a set name or an existing YAML path"),
        ParamSpec("architecture", "parallel",
                  f"Propulsion architecture; must match the {peer}'s (1)",
                  read_only=True, choices=("parallel", "series")),
        ParamSpec("sample_interval", 60.0,
                  f"Decision interval delta, the plant's step; must match the {peer}'s (s)",
                  read_only=True, low=0.1, high=3600.0),
    )


#: Where a node's flight plan comes from (the ``mission_source`` parameter).
MISSION_SOURCES = ("file", "profile")


def mission_source_specs() -> tuple[ParamSpec, ...]:
    """The parameters choosing a node's flight plan (read-only): the flight_plan node's served
    profile, or a file for standalone use; with 'profile' the file is not read."""
    return (
        ParamSpec("mission_source", "file",
                  "Where the flight plan comes from: 'profile' the flight_plan node's served "
                  "profile (its waypoints and revisions; flight_plan_file is then not read), "
                  "'file' flight_plan_file, or the parameter set's plan when that is empty (1)",
                  read_only=True, choices=MISSION_SOURCES),
        ParamSpec("profile_timeout", 10.0,
                  "mission_source 'profile': wall time to wait for the served profile (s)",
                  read_only=True, low=0.001, high=3600.0),
    )


def check_yaml_file(key: str, value: str, allow_names: Iterable[str] = ()) -> None:
    """A parameter naming a YAML file (or one of ``allow_names``): ConfigError naming the key
    unless it is an existing regular file."""
    from hybrid_em.params import ConfigError

    if value in set(allow_names):
        return
    path = Path(value)
    if path.is_dir():
        raise ConfigError(f"{key}={value!r}: a directory, must be a YAML file")
    if not path.is_file():
        names = ", ".join(repr(n) for n in allow_names)
        raise ConfigError(f"{key}={value!r}: file not found" + (f" (nor one of {names})"
                                                              if names else ""))


def load_params_set(params_set: str, architecture: str, sample_interval_s: float) -> Any:
    """The Scenario of a node's ``params_set`` parameter (a set's name or a YAML file), its
    ``architecture`` and ``sample_interval``: ConfigError naming ``params_set`` and the rule."""
    from hybrid_em.params import PARAMETER_SETS, ConfigError, load_scenario

    check_yaml_file("params_set", params_set, allow_names=PARAMETER_SETS)
    try:
        return load_scenario(params_set, architecture=architecture,
                             sample_interval_s=sample_interval_s)
    except ConfigError as exc:
        raise ConfigError(f"params_set={params_set!r}: {exc}") from None


def params_files(argv: list[str]) -> list[str]:
    """The ``--params-file`` paths among ROS arguments."""
    return [argv[i + 1] for i, a in enumerate(argv[:-1]) if a == "--params-file"]


def params_file_sections(path: str) -> dict[str, Any]:
    """The node sections of a ROS params file (node name -> its ``ros__parameters``);
    ValueError naming the file and the rule if it is missing, a directory, not YAML, empty or
    not a mapping of sections."""
    import yaml

    p = Path(path)
    if p.is_dir():
        raise ValueError(f"--params-file {path}: a directory, must be a YAML file")
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"--params-file {path}: no such file") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ValueError(f"--params-file {path}: not a readable YAML file "
                         f"({' '.join(str(exc).split())})") from None
    if data is None:
        raise ValueError(f"--params-file {path}: empty, must hold a section per node "
                         "(node_name: {ros__parameters: ...})")
    if not isinstance(data, dict) or not all(isinstance(v, dict) and "ros__parameters" in v
                                             for v in data.values()):
        raise ValueError(f"--params-file {path}: must map node names to "
                         "{ros__parameters: ...}")
    return {str(k): v["ros__parameters"] or {} for k, v in data.items()}


def given_parameters(argv: list[str], node_name: str, full_name: str,
                     sections: dict[str, dict[str, Any]]) -> set[str]:
    """The parameter names given to a node: its params files' sections for it (a wildcard
    section counts) and ``-p [node:]name:=value`` among the ROS arguments."""
    def dotted(values: dict[str, Any], prefix: str = "") -> set[str]:
        out = set()
        for key, value in values.items():
            out |= dotted(value, f"{prefix}{key}.") if isinstance(value, dict) else {prefix + key}
        return out

    mine = (node_name, full_name, full_name.lstrip("/"))
    found = {n for file in sections.values() for key, values in file.items()
             if key in mine or "*" in key for n in dotted(values)}
    for flag, arg in zip(argv, argv[1:], strict=False):
        if flag in ("-p", "--param") and ":=" in arg:
            target, _, param = arg.partition(":=")[0].rpartition(":")
            if not target or target in mine:
                found.add(param)
    return found
