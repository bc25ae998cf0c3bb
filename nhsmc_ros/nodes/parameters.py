"""ROS parameters from the core's specs: declared once with type, range and description,
read and updated, and a warning for any given but not declared."""

from __future__ import annotations

import sys
from typing import Any, Iterable, Mapping

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.lifecycle import LifecycleNode
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..core.param_table import renamed_message
from ..core.specs import ParamSpec, check_value
from ..core.qos_overrides import PREFIX as QOS_PREFIX


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """A ParameterDescriptor with the spec's description, choices, range and read-only flag."""
    desc = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
    if spec.choices:
        desc.additional_constraints = "one of: " + ", ".join(spec.choices)
    if spec.min_value is not None or spec.max_value is not None:
        lo = spec.min_value if spec.min_value is not None else -sys.float_info.max
        hi = spec.max_value if spec.max_value is not None else sys.float_info.max
        if isinstance(spec.default, int) and not isinstance(spec.default, bool):
            desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(min(hi, 2**62)),
                                               step=1)]
        elif isinstance(spec.default, float):
            desc.floating_point_range = [FloatingPointRange(from_value=float(lo),
                                                            to_value=float(hi), step=0.0)]
        desc.additional_constraints = (desc.additional_constraints + " " if
                                       desc.additional_constraints else "") + (
            f"range [{spec.min_value}, {spec.max_value if spec.max_value is not None else 'inf'}]")
    return desc


def declare_specs(node: Node, specs: Iterable[ParamSpec]) -> dict[str, Any]:
    """Declare ROS parameters from core specs; return their checked values (ValueError naming
    the parameter if one is bad)."""
    return {spec.name: read_value(spec, declare_spec(node, spec).value) for spec in specs}


def declare_spec(node: Node, spec: ParamSpec) -> Parameter:
    """One ROS parameter from a core spec. An empty list is declared with its value and
    dynamic typing (the core checks the items): rclpy cannot type an empty list, and a typed
    parameter without a value fails every get_parameters request that names it, so that
    `ros2 param dump` of the node gave nothing."""
    desc = descriptor(spec)
    if spec.default == []:
        desc.dynamic_typing = True
    else:
        _as_float(node, spec)
    return node.declare_parameter(spec.name, spec.default, desc)


def _as_float(node: Node, spec: ParamSpec) -> None:
    """A float parameter (or list of floats) given integers in a file or by -p (`k: [10,
    10]`) takes them as floats: it keeps its type, so that a later `ros2 param set` of
    integers is refused rather than turning it into an integer array."""
    given = getattr(node, "_parameter_overrides", {}).get(spec.name)
    value = given.value if given is not None else None
    if isinstance(spec.default, float) and isinstance(value, int) and \
            not isinstance(value, bool):
        node._parameter_overrides[spec.name] = Parameter(
            spec.name, Parameter.Type.DOUBLE, float(value))
    elif isinstance(spec.default, list) and spec.item is float and \
            isinstance(value, (list, tuple)) and value and \
            all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        node._parameter_overrides[spec.name] = Parameter(
            spec.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in value])


def read_value(spec: ParamSpec, value: Any) -> Any:
    """A declared parameter's value, checked (None: unset, the default)."""
    return spec.default if value is None else check_value(spec, _plain(value))


def _plain(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return list(value)
    return value


def parameter_updates(params: list[Parameter], specs: Mapping[str, ParamSpec]) -> dict[str, Any]:
    """Checked values of changed parameters among `specs` (ValueError naming the bad one)."""
    out: dict[str, Any] = {}
    for p in params:
        if p.name in specs:
            out[p.name] = check_value(specs[p.name], _plain(p.value))
    return out


def accept(reason: str = "") -> SetParametersResult:
    return SetParametersResult(successful=True, reason=reason)


def reject(reason: str) -> SetParametersResult:
    return SetParametersResult(successful=False, reason=reason)


def renamed_given(node: Node) -> str | None:
    """What to say of parameters given to `node` by a former name (None: none): a node
    started with them refuses to run rather than run on the defaults."""
    return renamed_message(getattr(node, "_parameter_overrides", {}))


def warn_undeclared(node: Node, qos: bool = False) -> None:
    """A warning for every parameter given to `node` (parameter file, -p) that it does not
    declare: rclpy ignores those silently, and a typo in a gain must never pass unnoticed.
    QoS overrides (`qos_overrides.*`) are declared with their entities: `qos` checks only
    those (a managed node, once configured), else all others (and those too in a node that
    is not managed)."""
    given = getattr(node, "_parameter_overrides", {})  # rclpy keeps no public list of these
    if qos or isinstance(node, LifecycleNode):
        given = [n for n in given if n.startswith(QOS_PREFIX) == qos]
    for name in sorted(n for n in given if not node.has_parameter(n)):
        node.get_logger().warning(f"parameter {name!r} is not a parameter of "
                                  f"{node.get_name()}: ignored (a typo?)")
