"""Parameter specifications of the hybrid-em nodes: one table per node, declared in one place.

A :class:`ParamSpec` carries the default, a description with units, a numeric range or a set of
string choices, and whether the parameter is structural (``read_only``: fixed once the node is
up). :func:`declare` turns a table into ``declare_parameter`` calls with ``ParameterDescriptor``s
(rclpy then enforces ranges and read-only itself), and :func:`check` is the shared part of an
on-set callback: it refuses unknown choices and out-of-range numbers with a reason naming the
parameter, so a bad value is refused whether it comes from a params file, ``-p`` or a
``set_parameters`` call.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

#: Values a node's parameter table maps onto (rclpy's Parameter values).
Value = bool | int | float | str


@dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter: default, description (with units), constraints."""

    name: str
    default: Value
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

    def __post_init__(self) -> None:
        if (self.low is None) != (self.high is None):
            raise ValueError(f"{self.name}: give both low and high, or neither")
        if self.low is not None and not isinstance(self.default, (int, float)):
            raise ValueError(f"{self.name}: a range needs a numeric default")
        if self.choices and not isinstance(self.default, str):
            raise ValueError(f"{self.name}: choices need a string default")

    def problem(self, value: Any) -> str | None:
        """Why ``value`` is not acceptable for this parameter, or None if it is."""
        expected = type(self.default)
        if expected is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if type(value) is not expected:
            return (f"{self.name}={value!r}: must be of type {expected.__name__}")
        if isinstance(value, float) and not math.isfinite(value):
            return f"{self.name}={value!r}: must be finite"
        if self.low is not None and self.high is not None and not (
                self.low <= value <= self.high):
            return f"{self.name}={value!r}: must be in [{self.low:g}, {self.high:g}]"
        if self.choices and value not in self.choices:
            allowed = ", ".join(repr(c) for c in self.choices)
            return f"{self.name}={value!r}: must be one of {allowed}"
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
        if isinstance(spec.default, bool):
            pass
        elif isinstance(spec.default, int):
            d.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high),
                                            step=0)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                         to_value=float(spec.high), step=0.0)]
    return d


def declare(node: Any, specs: Iterable[ParamSpec]) -> None:
    """Declare every parameter of a table on ``node`` (overrides are applied and checked)."""
    for spec in specs:
        node.declare_parameter(spec.name, spec.default, descriptor(spec))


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


def values(node: Any, specs: Iterable[ParamSpec],
           changed: Iterable[Any] = ()) -> dict[str, Value]:
    """Current values of a table's parameters, with ``changed`` (rclpy Parameters) on top.

    On-set callbacks run before the new values are stored: pass the proposed ones as
    ``changed`` to validate the whole resulting configuration.
    """
    out: dict[str, Value] = {s.name: node.get_parameter(s.name).value for s in specs}
    for p in changed:
        if p.name in out:
            out[p.name] = p.value
    return out


def on_set_result(node: Any, specs: Sequence[ParamSpec], parameters: Iterable[Any],
                  declared: bool, validate: Callable[[dict[str, Value]], object]) -> Any:
    """The SetParametersResult for an on-set callback: every value against its spec, then (once
    the node has declared its parameters) the whole resulting configuration through
    ``validate``, which raises ValueError to refuse it. A refusal is logged with its reason."""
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
